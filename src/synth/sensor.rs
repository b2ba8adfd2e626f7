//! The depth sensor's noise model: a structured-light-like camera's noise, wobble, mixed
//! pixels, projector shadows and dropouts, applied to the noise-free raster.

use std::f64::consts::PI;

use rayon::prelude::*;

use super::SynthParams;
use super::geom::dot3;
use super::noise::value_noise;
use super::raster::{Raster, to_units};
use super::tote::PART0;
use crate::rng::Xoshiro256;

/// The sensor model: returns the noisy depth units and the projector-shadow mask.
pub(super) fn sensor_depth(r: &Raster, p: &SynthParams, rng: &mut Xoshiro256) -> (Vec<u16>, Vec<bool>) {
    let (w, h) = (r.w, r.h);
    let wobble_seed = rng.next_u64();
    let wobble_amp = rng.range(0.0002, 0.0006);
    let wobble_scale = rng.range(60.0, 140.0);
    // The projector sits to the camera's right (baseline B), so a raised edge hides the lower
    // surface on its left from it: a band of fx·B·(1/z_top − 1/z) pixels gets no reading.
    let baseline = rng.range(0.04, 0.06);
    let jitter_seed = rng.next_u64();
    let noise_seed = rng.next_u64();
    let mut units = vec![0u16; w * h];
    let mut shadow = vec![false; w * h];
    units.par_chunks_mut(w).zip(shadow.par_chunks_mut(w)).enumerate().for_each(|(y, (urow, srow))| {
        let mut rng = Xoshiro256::stream(noise_seed, y);
        for x in 0..w {
            let i = y * w + x;
            let z = r.z[i];
            let sigma = 1.25e-3 * (z / 0.7) * (z / 0.7);
            let wob =
                (value_noise(wobble_seed, x as f64 / wobble_scale, y as f64 / wobble_scale) - 0.5) * 2.0 * wobble_amp;
            let mut zn = z + wob + sigma * rng.normal();
            // Mixed pixels: at a discontinuity the sensor often reports a depth in between.
            if x > 0 && y > 0 && x + 1 < w && y + 1 < h {
                let far = [i - 1, i + 1, i - w, i + w].into_iter().map(|j| r.z[j]).fold(z, f64::max);
                if far - z > 0.006 && rng.chance(0.2) {
                    zn = z + (far - z) * rng.range(0.2, 0.8);
                }
            }
            let jitter = 1.5 * value_noise(jitter_seed, x as f64 / 3.0, y as f64 / 2.0);
            let shadowed = (1..=8usize).take_while(|k| x + k < w).any(|k| {
                let zo = r.z[i + k];
                zo < z - 0.004 && (k as f64) <= p.fx * baseline * (1.0 / zo - 1.0 / z) + jitter
            });
            // Steep faces (seen at a grazing angle) return little light; elsewhere sparse
            // random dropouts.
            let view = r.view(i);
            let cos = dot3(r.normal[i], view);
            let p_drop = 0.005 + 0.3 * ((0.25 - cos) / 0.25).clamp(0.0, 1.0);
            let dropped = rng.chance(p_drop);
            srow[x] = shadowed;
            urow[x] = if shadowed || dropped { 0 } else { to_units(zn, p.depth_scale) };
        }
    });
    // A few blobs: dark or shiny spots, mostly on parts.
    let part_px: Vec<usize> = (0..w * h).filter(|&i| r.surf[i] >= PART0).collect();
    for _ in 0..rng.int(1, 5) {
        let centre = if !part_px.is_empty() && rng.chance(0.7) {
            part_px[rng.int(0, part_px.len() - 1)]
        } else {
            rng.int(0, w * h - 1)
        };
        let (cx, cy) = ((centre % w) as f64, (centre / w) as f64);
        let (ra, rb) = (rng.range(1.5, 6.0), rng.range(1.5, 6.0));
        let rot = rng.range(0.0, PI);
        let blob_seed = rng.next_u64();
        let reach = ra.max(rb).ceil() as i64 + 2;
        clear_ellipse(&mut units, w, (cx, cy), (ra, rb, rot), reach, |x, y, d| {
            d < 0.7 + 0.6 * value_noise(blob_seed, x as f64 / 2.0, y as f64 / 2.0)
        });
    }
    (units, shadow)
}

/// Sets to 0 (no reading) the pixels of `units` (rows of `w`) within `reach` px of `centre` whose
/// squared elliptical distance `d` (semi-axes `ra`, `rb`, turned by `rot`) passes `inside(x, y, d)`.
pub(super) fn clear_ellipse(
    units: &mut [u16],
    w: usize,
    (cx, cy): (f64, f64),
    (ra, rb, rot): (f64, f64, f64),
    reach: i64,
    inside: impl Fn(i64, i64, f64) -> bool,
) {
    let h = units.len() / w.max(1);
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let (x, y) = (cx as i64 + dx, cy as i64 + dy);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                continue;
            }
            let (fx, fy) = (dx as f64, dy as f64);
            let (u, v) = (fx * rot.cos() + fy * rot.sin(), -fx * rot.sin() + fy * rot.cos());
            if inside(x, y, (u / ra).powi(2) + (v / rb).powi(2)) {
                units[y as usize * w + x as usize] = 0;
            }
        }
    }
}
