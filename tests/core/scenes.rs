//! Depth maps built for tests: floors, ridges, holes.

use grasplab::imaging::DepthImage;

/// A flat floor at `z` metres.
pub fn flat(w: u32, h: u32, z: f64, scale: f64) -> DepthImage {
    let u = (z / scale).round() as u16;
    DepthImage::new(w, h, vec![u; (w * h) as usize], scale)
}

/// Sets a rectangle `[x0, x1) × [y0, y1)` to depth `z` metres (0 = no reading).
pub fn fill(d: &mut DepthImage, x0: u32, y0: u32, x1: u32, y1: u32, z: f64) {
    let u = (z / d.scale).round() as u16;
    for y in y0..y1.min(d.height) {
        for x in x0..x1.min(d.width) {
            d.units[(y * d.width + x) as usize] = u;
        }
    }
}

/// A vertical ridge of `width` columns at depth `top` on a floor at `floor`.
pub fn ridge(w: u32, h: u32, x0: u32, width: u32, top: f64, floor: f64, scale: f64) -> DepthImage {
    let mut d = flat(w, h, floor, scale);
    fill(&mut d, x0, 0, x0 + width, h, top);
    d
}
