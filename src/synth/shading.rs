//! Rasterising the images a camera records besides depth: the IR intensity (lit by the
//! emitter at the camera) and the colour image (lit by a ceiling light).

use rayon::prelude::*;

use super::geom::{dot3, norm3};
use super::layout::{Layout, Material};
use super::noise::{fbm, value_noise};
use super::raster::Raster;
use super::tote::PART0;
use crate::imaging::IrImage;
use crate::rng::Xoshiro256;

/// Box mean of `v` over a `(2r+1)²` window (clamped at the borders), by an integral image.
fn box_mean(v: &[f64], w: usize, h: usize, r: usize) -> Vec<f64> {
    let mut sat = vec![0.0; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for x in 0..w {
            row += v[y * w + x];
            sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            let (xa, xb) = (x.saturating_sub(r), (x + r + 1).min(w));
            let s = sat[yb * (w + 1) + xb] - sat[ya * (w + 1) + xb] - sat[yb * (w + 1) + xa] + sat[ya * (w + 1) + xa];
            out[y * w + x] = s / ((yb - ya) * (xb - xa)) as f64;
        }
    }
    out
}

/// Ambient occlusion: pixels lower than their neighbourhood are darker.
pub(super) fn ambient_occlusion(r: &Raster) -> Vec<f64> {
    let mean = box_mean(&r.z, r.w, r.h, 5);
    r.z.iter().zip(&mean).map(|(&z, &m)| 1.0 - 0.45 * ((z - m) / 0.012).clamp(0.0, 1.0)).collect()
}

/// Lens falloff: 1 at the centre, `1 − strength` at the corners.
fn vignette(x: usize, y: usize, w: usize, h: usize, strength: f64) -> f64 {
    let dx = (x as f64 - (w as f64 - 1.0) / 2.0) / (w as f64 / 2.0);
    let dy = (y as f64 - (h as f64 - 1.0) / 2.0) / (h as f64 / 2.0);
    1.0 - strength * (dx * dx + dy * dy) / 2.0
}

/// The surface's texture factor around 1 (per-surface noise, so parts differ).
fn texture(layout: &Layout, surf: u16, m: &Material, x: usize, y: usize) -> f64 {
    let n = fbm(layout.texture_seed ^ (surf as u64) << 8, x as f64 / 23.0, y as f64 / 23.0);
    1.0 + m.texture * (2.0 * n - 1.0)
}

/// The 8-bit IR image: albedo × cos / z² from the emitter at the camera, specular glints,
/// ambient occlusion, vignetting, projector shadows, speckle and read noise.
pub(super) fn render_ir(layout: &Layout, r: &Raster, shadow: &[bool], ao: &[f64], rng: &mut Xoshiro256) -> IrImage {
    let (w, h) = (r.w, r.h);
    let gain = rng.range(0.95, 1.15);
    let z_ref = layout.bin.z_floor;
    let noise_seed = rng.next_u64();
    let mut data = vec![0u16; w * h];
    data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let mut rng = Xoshiro256::stream(noise_seed, y);
        for (x, out) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let falloff = (z_ref / r.z[i]).powi(2);
            let mut v = 235.0 * gain * ir_shade(layout, r, i);
            v *= falloff * ao[i] * vignette(x, y, w, h, 0.35);
            if shadow[i] {
                v *= 0.55;
            }
            v *= 1.0 + 0.04 * rng.normal();
            v += 2.0 * rng.normal();
            *out = v.round().clamp(0.0, 255.0) as u16;
        }
    });
    IrImage { width: w as u32, height: h as u32, data, bits: 8 }
}

/// Each pixel's shaded IR reflectance, about 0..1 (more on glints): what the IR image shows
/// before the emitter's fall-off with distance, vignetting, shadows and noise. The matching
/// sensor forms its own images from it.
pub(super) fn reflectance(layout: &Layout, r: &Raster, ao: &[f64]) -> Vec<f64> {
    (0..r.w * r.h).into_par_iter().map(|i| ir_shade(layout, r, i) * ao[i]).collect()
}

/// Pixel `i`'s IR shading by the emitter at the camera: albedo × (a little ambient + cos),
/// textured, plus a specular glint.
fn ir_shade(layout: &Layout, r: &Raster, i: usize) -> f64 {
    let m = layout.material(r.surf[i]);
    let cos = dot3(r.normal[i], r.view(i)).max(0.0);
    let spec = m.spec * 0.6 * cos.powi(40);
    m.ir * (0.12 + 0.88 * cos) * texture(layout, r.surf[i], &m, i % r.w, i / r.w) + spec
}

/// The colour image under a ceiling key light and the room's hemisphere light, with
/// texture, dirt on the tote, highlights and noise.
pub(super) fn render_rgb(layout: &Layout, r: &Raster, ao: &[f64], rng: &mut Xoshiro256) -> image::RgbImage {
    let (w, h) = (r.w, r.h);
    let light = norm3([rng.range(-0.4, 0.4), rng.range(-0.5, 0.2), 1.0]);
    let exposure = rng.range(0.9, 1.1);
    let tint = [rng.range(0.96, 1.04), 1.0, rng.range(0.94, 1.04)];
    let dirt_seed = rng.next_u64();
    let noise_seed = rng.next_u64();
    let mut buf = vec![0u8; w * h * 3];
    buf.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        let mut rng = Xoshiro256::stream(noise_seed, y);
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let i = y * w + x;
            let surf = r.surf[i];
            let m = layout.material(surf);
            let n = r.normal[i];
            let view = r.view(i);
            // A key light plus light from the whole room above (hemisphere), so that the
            // near-vertical tote walls are dimmer than the floor but not black.
            let key = dot3(n, light).max(0.0);
            let sky = 0.5 + 0.5 * n[2];
            let half = norm3([light[0] + view[0], light[1] + view[1], light[2] + view[2]]);
            let spec = 0.35 * m.spec * dot3(n, half).max(0.0).powi(60);
            let mut tex = texture(layout, surf, &m, x, y);
            if surf < PART0 && value_noise(dirt_seed, x as f64 / 4.0, y as f64 / 4.0) > 0.93 {
                tex *= 0.8; // scuffs and dirt on the tote
            }
            let shade = (0.28 + 0.45 * key + 0.35 * sky) * ao[i] * vignette(x, y, w, h, 0.2) * exposure * tex;
            for (c, out) in px.iter_mut().enumerate() {
                let v = 255.0 * (m.rgb[c] * shade * tint[c] + spec) + 3.0 * rng.normal();
                *out = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    });
    image::RgbImage::from_raw(w as u32, h as u32, buf).expect("buffer of w·h·3 bytes")
}
