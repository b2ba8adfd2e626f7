//! Procedural value noise: the sensor's wobble, jitter and blobs and the surfaces' texture
//! and dirt. A hash of the lattice point (not a random stream), so any pixel can be
//! evaluated in any order and rows render in parallel.

use crate::rng::splitmix64;

/// Smooth value noise in `[0, 1)` on a unit lattice.
pub(super) fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let hash = |ix: i64, iy: i64| {
        let mut s =
            seed ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        (splitmix64(&mut s) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    };
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    let top = hash(ix, iy) * (1.0 - tx) + hash(ix + 1, iy) * tx;
    let bottom = hash(ix, iy + 1) * (1.0 - tx) + hash(ix + 1, iy + 1) * tx;
    top * (1.0 - ty) + bottom * ty
}

/// Two octaves of value noise, roughly in `[0, 1)`.
pub(super) fn fbm(seed: u64, x: f64, y: f64) -> f64 {
    (2.0 * value_noise(seed, x, y) + value_noise(seed ^ 0xA5A5, 2.1 * x, 2.1 * y)) / 3.0
}
