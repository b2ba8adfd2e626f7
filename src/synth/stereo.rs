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

/// How a world's missing readings are laid out besides the occlusion band (`grasplab synth --holes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Holes {
    /// Pixel-independent dropouts (dark and steep surfaces, speckle) and a few small blobs: the
    /// scenes the shipped models were trained on.
    Speckle,
    /// Those, and holes with the spatial structure real stereo sensors show: dark surfaces
    /// dropping out in coherent patches rather than pixel by pixel, bands of 1–2 px lost along
    /// depth edges (on the near side, the far side or both), and more and larger blobs.
    #[default]
    Structured,
}

impl Holes {
    /// Every choice, by its `--holes` name.
    pub const ALL: [(&'static str, Holes); 2] = [("speckle", Holes::Speckle), ("structured", Holes::Structured)];
}

/// Depth steps (metres) beyond which a pixel lies on an edge for [`StructuredHoles`].
const EDGE_STEP: f64 = 0.006;

/// An elliptic hole: its centre, and its two radii and turn (pixels, radians).
type Blob = ((f64, f64), (f64, f64, f64));

/// [`Holes::Structured`]'s missing readings for one scene, drawn by [`StructuredHoles::sample`].
#[derive(Debug, Clone)]
pub(super) struct StructuredHoles {
    /// Seed of the value noise that shapes the dark surfaces' patches.
    dark_seed: u64,
    /// Size of those patches, pixels.
    dark_scale: f64,
    /// Share of a black surface lost (less as the albedo nears [`DARK`]).
    dark_rate: f64,
    /// Share of edge pixels lost, in runs along the edge (0: none).
    edge_drop: f64,
    /// Width of the band lost along an edge, pixels.
    band: usize,
    /// Whether the nearer side of a depth edge loses its band.
    near_side: bool,
    /// Whether the farther side does.
    far_side: bool,
    /// Seed of the value noise that makes the edge runs.
    edge_seed: u64,
    /// Elliptic blobs.
    blobs: Vec<Blob>,
}

impl StructuredHoles {
    /// Parameters for a `w`×`h` scene, from a stream of their own, so that the rest of the
    /// scene stays what [`Holes::Speckle`] renders.
    pub(super) fn sample(rng: &mut Xoshiro256, w: usize, h: usize) -> Self {
        let dark_seed = rng.next_u64();
        let dark_scale = rng.range(2.0, 25.0);
        let dark_rate = rng.range(0.0, 0.9);
        let edge_drop = if rng.chance(0.75) { rng.range(0.3, 1.0) } else { 0.0 };
        let band = rng.int(1, 2);
        let (near_side, far_side) = match rng.int(0, 2) {
            0 => (true, false),
            1 => (false, true),
            _ => (true, true),
        };
        let edge_seed = rng.next_u64();
        let blobs = (0..rng.int(0, 12))
            .map(|_| {
                let centre = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
                (centre, (rng.range(2.0, 14.0), rng.range(1.0, 8.0), rng.range(0.0, PI)))
            })
            .collect();
        Self { dark_seed, dark_scale, dark_rate, edge_drop, band, near_side, far_side, edge_seed, blobs }
    }

    /// Clears (sets to 0, no reading) the pixels of `units` these holes cover, from the
    /// noise-free raster and each pixel's IR albedo.
    pub(super) fn apply(&self, r: &Raster, albedo: &[f64], units: &mut [u16]) {
        let (w, h) = (r.w, r.h);
        let z = &r.z;
        let lost: Vec<bool> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                let darkness = (1.0 - albedo[i] / DARK).clamp(0.0, 1.0);
                let patch = value_noise(self.dark_seed, x / self.dark_scale, y / self.dark_scale);
                if darkness > 0.0 && patch < self.dark_rate * darkness {
                    return true;
                }
                self.edge_drop > 0.0
                    && self.on_edge(z, w, h, i)
                    && value_noise(self.edge_seed, x / 3.0, y / 3.0) < self.edge_drop
            })
            .collect();
        for (u, l) in units.iter_mut().zip(lost) {
            if l {
                *u = 0;
            }
        }
        for &(centre, shape) in &self.blobs {
            let reach = shape.0.max(shape.1).ceil() as i64 + 1;
            clear_ellipse(units, w, centre, shape, reach, |_, _, d| d < 1.0);
        }
    }

    /// Whether pixel `i` lies within the band of a depth step of more than [`EDGE_STEP`], on a
    /// side that loses it.
    fn on_edge(&self, z: &[f64], w: usize, h: usize, i: usize) -> bool {
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        (1..=self.band as i64).any(|k| {
            [(k, 0), (-k, 0), (0, k), (0, -k)].into_iter().any(|(dx, dy)| {
                let (xo, yo) = (x + dx, y + dy);
                if xo < 0 || yo < 0 || xo >= w as i64 || yo >= h as i64 {
                    return false;
                }
                let step = z[yo as usize * w + xo as usize] - z[i];
                (self.near_side && step > EDGE_STEP) || (self.far_side && -step > EDGE_STEP)
            })
        })
    }
}

/// How depth edges look in a world's sensor depth (`grasplab synth --edges`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Edges {
    /// Each pixel reads its own surface (with the flying pixels above): the scenes rendered
    /// before edges were modelled.
    Sharp,
    /// As a block matcher reports them: a pixel whose matching window straddles a depth step
    /// reads the surface that gives the window most texture, so the brighter or larger side
    /// spreads over the other by up to the window's radius ([`WindowEdges`]).
    #[default]
    Window,
}

impl Edges {
    /// Every choice, by its `--edges` name.
    pub const ALL: [(&'static str, Edges); 2] = [("sharp", Edges::Sharp), ("window", Edges::Window)];
}

/// At most this many surfaces are told apart in one matching window; further depths join the
/// nearest.
const WINDOW_SURFACES: usize = 4;

/// One surface in a matching window, for [`WindowEdges::apply`].
#[derive(Debug, Clone, Copy)]
struct Surface {
    /// The depth of its first pixel, which the others lie within a step of (metres).
    depth: f64,
    /// The texture it gives the window.
    texture: f64,
    /// Its pixel nearest to the window's centre: the squared distance and the depth.
    nearest_d2: i64,
    nearest_z: f64,
}

/// [`Edges::Window`] for one scene, drawn by [`WindowEdges::sample`].
#[derive(Debug, Clone, Copy)]
pub(super) struct WindowEdges {
    /// The matching window's radius, pixels ((2r+1)² windows; 0: sharp edges).
    pub(super) radius: usize,
    /// The least texture a surface gives, however dark (a share of a white surface's).
    pub(super) floor: f64,
    /// How much more the window's nearest surface counts: its texture times `1 + near_bonus`
    /// (the intensity step at an occluding contour moves with the nearer surface, so matchers
    /// fatten it).
    pub(super) near_bonus: f64,
}

impl WindowEdges {
    /// A matcher's window, drawn per scene: radius 1–4 px (0 in one scene in seven), the
    /// nearer surface counting 1 to 7 times.
    pub(super) fn sample(rng: &mut Xoshiro256) -> Self {
        let radius = if rng.chance(1.0 / 7.0) { 0 } else { rng.int(1, 4) };
        Self { radius, floor: rng.range(0.02, 0.15), near_bonus: rng.range(0.0, 6.0) }
    }

    /// Moves each reading of `units` (units of `scale`) whose window holds more than one surface
    /// of the noise-free raster to the surface with the largest texture in it, the sum of its
    /// pixels' IR albedos (the nearest surface's times `1 + near_bonus`): the depth of that
    /// surface's pixel nearest to it, plus the reading's own noise. Surfaces are told apart by
    /// depth steps of more than [`EDGE_STEP`] plus 1 mm per pixel of radius (a sloped face stays
    /// one surface). Holes stay holes.
    pub(super) fn apply(&self, r: &Raster, albedo: &[f64], scale: f64, units: &mut [u16]) {
        if self.radius == 0 {
            return;
        }
        let (w, h, rad) = (r.w, r.h, self.radius as i64);
        let tol = EDGE_STEP + 0.001 * self.radius as f64;
        let moved: Vec<Option<u16>> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                if units[i] == 0 {
                    return None;
                }
                let (x, y, zi) = ((i % w) as i64, (i / w) as i64, r.z[i]);
                // The own surface first.
                let own = Surface { depth: zi, texture: 0.0, nearest_d2: 0, nearest_z: zi };
                let mut surfaces = [own; WINDOW_SURFACES];
                let mut n = 1;
                for yo in (y - rad).max(0)..=(y + rad).min(h as i64 - 1) {
                    for xo in (x - rad).max(0)..=(x + rad).min(w as i64 - 1) {
                        let j = yo as usize * w + xo as usize;
                        let z = r.z[j];
                        let k = match surfaces[..n].iter().position(|s| (z - s.depth).abs() <= tol) {
                            Some(k) => k,
                            None if n < WINDOW_SURFACES => {
                                surfaces[n] = Surface { depth: z, texture: 0.0, nearest_d2: i64::MAX, nearest_z: z };
                                n += 1;
                                n - 1
                            }
                            None => (0..n)
                                .min_by(|&a, &b| {
                                    (z - surfaces[a].depth).abs().total_cmp(&(z - surfaces[b].depth).abs())
                                })
                                .unwrap_or(0),
                        };
                        let s = &mut surfaces[k];
                        s.texture += albedo[j].max(self.floor);
                        let d2 = (xo - x).pow(2) + (yo - y).pow(2);
                        if d2 < s.nearest_d2 {
                            (s.nearest_d2, s.nearest_z) = (d2, z);
                        }
                    }
                }
                let surfaces = &mut surfaces[..n];
                if let Some(near) = (0..n).min_by(|&a, &b| surfaces[a].depth.total_cmp(&surfaces[b].depth)) {
                    surfaces[near].texture *= 1.0 + self.near_bonus;
                }
                let best = (0..n).max_by(|&a, &b| surfaces[a].texture.total_cmp(&surfaces[b].texture)).unwrap_or(0);
                if best == 0 || surfaces[best].texture <= surfaces[0].texture {
                    return None;
                }
                let shift = to_units(surfaces[best].nearest_z, scale) as i64 - to_units(zi, scale) as i64;
                Some((units[i] as i64 + shift).clamp(1, u16::MAX as i64) as u16)
            })
            .collect();
        for (u, m) in units.iter_mut().zip(moved) {
            if let Some(v) = m {
                *u = v;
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

    #[test]
    fn window_edges_spread_a_bright_or_nearer_block_over_the_floor_within_the_radius() {
        let (r, _) = block_on_floor();
        let scale = 0.0001;
        let clean: Vec<u16> = r.z.iter().map(|&z| to_units(z, scale)).collect();
        // Readings 2 units off the truth (their noise), and a hole beside the block's left side.
        let noisy: Vec<u16> = clean.iter().map(|&u| u + 2).collect();
        let hole = 30 * r.w + 39;
        // Chessboard distance to the block (columns 40..60, rows 20..40).
        let off = |i: usize| {
            let (x, y) = (i % r.w, i / r.w);
            let d = |v: usize, lo: usize, hi: usize| if v < lo { lo - v } else { v.saturating_sub(hi - 1) };
            (d(x, 40, 60), d(y, 20, 40))
        };
        let white_block: Vec<f64> = r.z.iter().map(|&z| if z < 0.68 { 0.9 } else { 0.05 }).collect();
        for radius in 1..=4 {
            let mut units = noisy.clone();
            units[hole] = 0;
            WindowEdges { radius, floor: 0.02, near_bonus: 0.0 }.apply(&r, &white_block, scale, &mut units);
            for (i, &u) in units.iter().enumerate() {
                let (dx, dy) = off(i);
                let block = clean[20 * r.w + 50] + 2;
                if i == hole {
                    assert_eq!(u, 0, "holes stay holes");
                } else if dx.max(dy) == 0 || dx.max(dy) > radius {
                    assert_eq!(u, noisy[i], "r {radius}: ({}, {}) keeps its reading", i % r.w, i / r.w);
                } else if dy == 0 || dx == 0 {
                    // Beside a straight side the block has more texture in the window than the floor.
                    assert_eq!(u, block, "r {radius}: ({}, {}) reads the block, its noise kept", i % r.w, i / r.w);
                }
            }
        }
        // Equally bright, each pixel's own surface fills most of its window beside a straight side:
        // only the block's corners round off.
        let mut units = noisy.clone();
        WindowEdges { radius: 3, floor: 0.02, near_bonus: 0.0 }.apply(&r, &vec![0.5; r.w * r.h], scale, &mut units);
        let corners = [(40, 20), (59, 20), (40, 39), (59, 39)];
        let moved: Vec<usize> = (0..units.len()).filter(|&i| units[i] != noisy[i]).collect();
        assert!(!moved.is_empty());
        for i in moved {
            let (x, y) = ((i % r.w) as i64, (i / r.w) as i64);
            assert!(corners.iter().any(|&(cx, cy)| (x - cx).abs().max((y - cy).abs()) <= 3), "({x}, {y}) moved");
        }
        // Equally bright with the nearer surface counting 4 times: the block spreads over the floor
        // beside its sides where 4·(r − k + 1) block columns outweigh r + k floor columns (k ≤ 3 at
        // r = 4), and the block itself keeps its depth.
        let mut units = noisy.clone();
        WindowEdges { radius: 4, floor: 0.02, near_bonus: 3.0 }.apply(&r, &vec![0.5; r.w * r.h], scale, &mut units);
        for (i, &u) in units.iter().enumerate() {
            let (dx, dy) = off(i);
            let block = clean[20 * r.w + 50] + 2;
            if dx.max(dy) == 0 || dx.max(dy) > 3 {
                assert_eq!(u, noisy[i], "({}, {}) keeps its reading", i % r.w, i / r.w);
            } else if (dy == 0 && (24..36).contains(&(i / r.w))) || (dx == 0 && (44..56).contains(&(i % r.w))) {
                // (beside a side, the window's run along it all block)
                assert_eq!(u, block, "({}, {}) reads the block", i % r.w, i / r.w);
            }
        }
        // Radius 0 is a sharp sensor.
        let mut units = noisy.clone();
        WindowEdges { radius: 0, floor: 0.02, near_bonus: 3.0 }.apply(&r, &white_block, scale, &mut units);
        assert!(units == noisy);
    }

    /// Structured holes with nothing but the edge band (or nothing but the dark patches).
    fn holes(edge: Option<(bool, bool)>, dark_rate: f64) -> StructuredHoles {
        let (near_side, far_side) = edge.unwrap_or((false, false));
        StructuredHoles {
            dark_seed: 3,
            dark_scale: 6.0,
            dark_rate,
            edge_drop: if edge.is_some() { 1.0 } else { 0.0 },
            band: 1,
            near_side,
            far_side,
            edge_seed: 4,
            blobs: Vec::new(),
        }
    }

    #[test]
    fn structured_holes_lose_the_chosen_side_of_depth_edges() {
        let (r, _) = block_on_floor();
        let bright = vec![0.8; r.w * r.h];
        let lost = |h: &StructuredHoles| {
            let mut units = vec![1u16; r.w * r.h];
            h.apply(&r, &bright, &mut units);
            units.iter().map(|&u| u == 0).collect::<Vec<_>>()
        };
        let inside = |x: usize, y: usize| (40..60).contains(&x) && (20..40).contains(&y);
        // The block's own border pixels (the near side), the floor's ring around it (the far
        // side), both, and with no edge drop nothing at all.
        let border = |x: usize, y: usize| inside(x, y) && (!(41..59).contains(&x) || !(21..39).contains(&y));
        let ring = |x: usize, y: usize| {
            !inside(x, y)
                && ((39..61).contains(&x) && (20..40).contains(&y) || (40..60).contains(&x) && (19..41).contains(&y))
        };
        for (edge, expect) in [
            (Some((true, false)), &border as &dyn Fn(usize, usize) -> bool),
            (Some((false, true)), &ring),
            (None, &|_, _| false),
        ] {
            for (i, l) in lost(&holes(edge, 0.0)).into_iter().enumerate() {
                let (x, y) = (i % r.w, i / r.w);
                assert_eq!(l, expect(x, y), "{edge:?}: ({x}, {y})");
            }
        }
        let both = lost(&holes(Some((true, true)), 0.0));
        assert!(both.iter().enumerate().all(|(i, &l)| l == (border(i % r.w, i / r.w) || ring(i % r.w, i / r.w))));
    }

    #[test]
    fn structured_holes_take_coherent_patches_of_dark_surfaces_only() {
        let (r, _) = block_on_floor();
        // The left half is black, the right half white.
        let albedo: Vec<f64> = (0..r.w * r.h).map(|i| if i % r.w < 50 { 0.0 } else { 0.8 }).collect();
        let mut units = vec![1u16; r.w * r.h];
        holes(None, 0.6).apply(&r, &albedo, &mut units);
        let gone = |i: usize| units[i] == 0;
        let dark: Vec<usize> = (0..units.len()).filter(|&i| i % r.w < 50).collect();
        let lost = dark.iter().filter(|&&i| gone(i)).count();
        assert!((0..units.len()).filter(|&i| i % r.w >= 50).all(|i| !gone(i)), "white is never lost");
        assert!(lost > dark.len() / 5 && lost < dark.len() * 9 / 10, "lost {lost} of {}", dark.len());
        // In patches, not pixel by pixel: a lost pixel's right neighbour is mostly lost too,
        // where independent dropouts at the same rate would give about the rate itself.
        let pairs: Vec<usize> = dark.iter().copied().filter(|&i| i % r.w < 49 && gone(i)).collect();
        let together = pairs.iter().filter(|&&i| gone(i + 1)).count();
        assert!(together * 10 > pairs.len() * 8, "{together} of {} neighbours lost", pairs.len());
    }
}
