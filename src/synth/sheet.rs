//! A contact sheet of the worlds: one scene per family, its IR, depth and colour images side
//! by side at half size, a row per family in [`Family::ALL`]'s order — what the README shows
//! and what `grasplab synth --contact-sheet` writes.

use image::{GrayImage, RgbImage, imageops};

use super::{Family, SynthParams, render, scene_seed};

/// The sheet for `seed`: row `k` is scene `k` of family `Family::ALL[k]` rendered with
/// `params`, shown as IR | depth (near bright, no reading black) | RGB at half size.
pub fn contact_sheet(seed: u64, params: &SynthParams) -> RgbImage {
    let (tw, th) = (params.width / 2, params.height / 2);
    let mut sheet = RgbImage::new(3 * tw, Family::ALL.len() as u32 * th);
    for (row, family) in Family::ALL.into_iter().enumerate() {
        let s = render(scene_seed(seed, row), &SynthParams { family: Some(family), ..*params });
        let grey = |w, h, data: Vec<u8>| {
            let g = GrayImage::from_raw(w, h, data).expect("w·h bytes");
            imageops::resize(&image::DynamicImage::ImageLuma8(g).to_rgb8(), tw, th, imageops::FilterType::Triangle)
        };
        let tiles = [
            grey(s.ir.width, s.ir.height, s.ir.to_gray8()),
            grey(s.depth.width, s.depth.height, s.depth.to_gray8()),
            imageops::resize(&s.rgb, tw, th, imageops::FilterType::Triangle),
        ];
        for (col, tile) in tiles.iter().enumerate() {
            imageops::replace(&mut sheet, tile, (col as u32 * tw) as i64, (row as u32 * th) as i64);
        }
    }
    sheet
}
