//! An active-stereo depth sensor (RealSense D400-like) for the randomised worlds: depth from
//! the disparity between two imagers, so noise grows with z² and a surface seen by the
//! reference imager but hidden from the second one by a raised edge gets no reading (the
//! occlusion band on the side away from the second imager); dropouts on dark surfaces (too
//! little of the projector's pattern comes back) and on steep faces; flying pixels at edges;
//! random speckle holes and blobs; quantisation to the depth unit. The IR image is the
//! reference imager's, with or without the projector's dots.

use std::f64::consts::PI;

use rayon::prelude::*;

use super::camera::Camera;
use super::geom::dot3;
use super::noise::value_noise;
use super::raster::{Raster, to_units};
use super::sensor::clear_ellipse;
use crate::imaging::IrImage;
use crate::rng::Xoshiro256;

/// The IR albedo below which a surface returns too little of the pattern and starts to drop out.
pub(super) const DARK: f64 = 0.15;

/// The sensor's parameters, drawn per scene.
#[derive(Debug, Clone, Copy)]
pub(super) struct Stereo {
    /// Distance between the imagers, metres.
    pub(super) baseline: f64,
    /// +1 if the second imager sits at +x of the reference one (a D400 mounted upright), −1
    /// if mirrored: the occlusion band falls on the opposite side of raised edges.
    pub(super) side: f64,
    /// Disparity noise, pixels (σ_z = z²·σ_d / (fx·B)).
    pub(super) sigma_disparity: f64,
    /// Amplitude of the low-frequency depth wobble, metres.
    pub(super) wobble: f64,
    /// Chance that a pixel at a depth step reports a depth in between.
    pub(super) flying: f64,
    /// Chance of a random missing pixel anywhere.
    pub(super) speckle: f64,
    /// Dropout chance on a black surface (falling to 0 at IR albedo [`DARK`]).
    pub(super) dark_drop: f64,
    /// Dropout chance on a face seen edge-on.
    pub(super) steep_drop: f64,
    /// Whether the IR image shows the projector's dots.
    pub(super) dots: bool,
}

impl Stereo {
    /// A sensor like one of the D400 family, drawn at random.
    pub(super) fn sample(rng: &mut Xoshiro256) -> Self {
        Self {
            baseline: rng.range(0.035, 0.095),
            side: if rng.chance(0.75) { 1.0 } else { -1.0 },
            sigma_disparity: rng.range(0.04, 0.14),
            wobble: rng.range(0.0, 0.0008),
            flying: rng.range(0.1, 0.5),
            speckle: rng.range(0.0005, 0.008),
            dark_drop: rng.range(0.3, 0.9),
            steep_drop: rng.range(0.2, 0.6),
            dots: rng.chance(0.6),
        }
    }

    /// The depth in units of `scale` (0 = no reading) and the occlusion mask, given each
    /// pixel's IR albedo.
    pub(super) fn depth(
        &self,
        r: &Raster,
        cam: &Camera,
        albedo: &[f64],
        scale: f64,
        rng: &mut Xoshiro256,
    ) -> (Vec<u16>, Vec<bool>) {
        let (w, h) = (r.w, r.h);
        let wobble_seed = rng.next_u64();
        let wobble_scale = rng.range(50.0, 150.0);
        let noise_seed = rng.next_u64();
        let shadow = occlusion(r, cam.fx, self.baseline, self.side);
        let mut units = vec![0u16; w * h];
        units.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let mut rng = Xoshiro256::stream(noise_seed, y);
            for (x, out) in row.iter_mut().enumerate() {
                let i = y * w + x;
                let z = r.z[i];
                let sigma = z * z * self.sigma_disparity / (cam.fx * self.baseline);
                let wob = (value_noise(wobble_seed, x as f64 / wobble_scale, y as f64 / wobble_scale) - 0.5)
                    * 2.0
                    * self.wobble;
                let mut zn = z + wob + sigma * rng.normal();
                if x > 0 && y > 0 && x + 1 < w && y + 1 < h {
                    let far = [i - 1, i + 1, i - w, i + w].into_iter().map(|j| r.z[j]).fold(z, f64::max);
                    if far - z > 0.006 && rng.chance(self.flying) {
                        zn = z + (far - z) * rng.range(0.15, 0.85);
                    }
                }
                let cos = dot3(r.normal[i], r.view(i));
                let p_drop = self.speckle
                    + self.steep_drop * ((0.3 - cos) / 0.3).clamp(0.0, 1.0)
                    + self.dark_drop * (1.0 - albedo[i] / DARK).clamp(0.0, 1.0);
                let dropped = rng.chance(p_drop);
                *out = if shadow[i] || dropped { 0 } else { to_units(zn, scale) };
            }
        });
        // Holes: a few blobs where the pattern does not match (glints, fine texture).
        for _ in 0..rng.int(0, 6) {
            let (cx, cy) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
            let (ra, rb, rot) = (rng.range(1.0, 7.0), rng.range(1.0, 5.0), rng.range(0.0, PI));
            let reach = ra.max(rb).ceil() as i64 + 1;
            clear_ellipse(&mut units, w, (cx, cy), (ra, rb, rot), reach, |_, _, d| d < 1.0);
        }
        (units, shadow)
    }

    /// Adds the projector's dot pattern to the IR image when the emitter is on: small bright
    /// dots whose brightness follows the surface's albedo and falls with distance.
    pub(super) fn add_dots(&self, ir: &mut IrImage, r: &Raster, albedo: &[f64], rng: &mut Xoshiro256) {
        if !self.dots {
            return;
        }
        let seed = rng.next_u64();
        let density = rng.range(0.04, 0.12);
        let strength = rng.range(25.0, 70.0);
        let z_ref = r.z.iter().copied().fold(0.0, f64::max).max(1e-3);
        for (i, v) in ir.data.iter_mut().enumerate() {
            let (x, y) = ((i % r.w) as f64, (i / r.w) as f64);
            if value_noise(seed, x * 0.9, y * 0.9) > 1.0 - density {
                let add = strength * albedo[i] * (z_ref / r.z[i]).powi(2);
                *v = (*v as f64 + add).round().clamp(0.0, 255.0) as u16;
            }
        }
    }
}

/// The occlusion band: pixel `x` sees a surface at depth `z` that the second imager, `side`·B
/// along x, cannot see because a nearer surface at `z_o` lies within `fx·B·(1/z_o − 1/z)`
/// pixels of it on the imager's side.
pub(super) fn occlusion(r: &Raster, fx: f64, baseline: f64, side: f64) -> Vec<bool> {
    let (w, h) = (r.w, r.h);
    let mut out = vec![false; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let z = r.z[y * w + x];
            for k in 1..=32usize {
                let xo = if side > 0.0 { x + k } else { x.wrapping_sub(k) };
                if xo >= w {
                    break;
                }
                let zo = r.z[y * w + xo];
                if zo < z - 0.003 && (k as f64) <= fx * baseline * (1.0 / zo - 1.0 / z) {
                    *o = true;
                    break;
                }
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 100×60 floor 0.7 m away, straight down, with a block 5 cm high over columns 40..60,
    /// rows 20..40.
    fn block_on_floor() -> (Raster, Camera) {
        let cam = Camera { w: 100, h: 60, fx: 500.0, tilt: None };
        let (w, h) = (cam.w, cam.h);
        let rays: Vec<_> = (0..w * h).map(|i| cam.ray(i % w, i / w)).collect();
        let raised = |i: usize| (40..60).contains(&(i % w)) && (20..40).contains(&(i / w));
        let r = Raster {
            w,
            h,
            z: (0..w * h).map(|i| if raised(i) { 0.65 } else { 0.7 }).collect(),
            surf: vec![0; w * h],
            normal: vec![[0.0, 0.0, 1.0]; w * h],
            a: rays.iter().map(|r| r.a).collect(),
            b: rays.iter().map(|r| r.b).collect(),
        };
        (r, cam)
    }

    #[test]
    fn shadows_fall_beside_raised_edges_away_from_the_second_imager() {
        let (r, cam) = block_on_floor();
        // fx·B·(1/0.65 − 1/0.7) = 2.75 px for a 5 cm baseline: the two columns beside the edge.
        for (side, band) in [(1.0, 38..40), (-1.0, 60..62)] {
            let shadow = occlusion(&r, cam.fx, 0.05, side);
            for (i, &s) in shadow.iter().enumerate() {
                let (x, y) = (i % r.w, i / r.w);
                assert_eq!(s, band.contains(&x) && (20..40).contains(&y), "side {side}: ({x}, {y})");
            }
        }
    }

    #[test]
    fn dark_surfaces_drop_out_more_than_bright_ones() {
        let (r, cam) = block_on_floor();
        let sensor = Stereo {
            baseline: 0.05,
            side: 1.0,
            sigma_disparity: 0.08,
            wobble: 0.0,
            flying: 0.0,
            speckle: 0.0,
            dark_drop: 0.6,
            steep_drop: 0.0,
            dots: false,
        };
        // The left half is black rubber, the right half white plastic.
        let albedo: Vec<f64> = (0..r.w * r.h).map(|i| if i % r.w < 50 { 0.03 } else { 0.8 }).collect();
        let mut rng = Xoshiro256::new(5);
        let (units, _) = sensor.depth(&r, &cam, &albedo, 0.0001, &mut rng);
        let missing = |dark: bool| {
            (0..units.len()).filter(|&i| (i % r.w < 50) == dark && (i % r.w) % 50 < 30 && units[i] == 0).count()
        };
        let (dark, bright) = (missing(true), missing(false));
        // Blobs may punch a few holes anywhere; the dark half loses about half its pixels.
        assert!(dark > 600 && dark > 4 * bright, "dark {dark}, bright {bright}");
        // Readings are quantised to the unit and near the truth (σ ≈ 0.16 mm at 0.7 m).
        let i = 10 * r.w + 80;
        assert!(units[i] == 0 || (units[i] as f64 * 0.0001 - 0.7).abs() < 0.002);
    }
}
