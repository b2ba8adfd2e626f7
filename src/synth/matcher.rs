//! A stereo depth sensor that matches (`grasplab synth --sensor matched`): instead of writing
//! down where a stereo camera loses its readings (`stereo`'s rules), it forms the two IR images
//! such a camera sees and finds depth from them the way it does, so holes and edge errors fall
//! wherever matching fails (docs/spec.md §9, "a sensor that matches, in synth").
//!
//! The images: `I = 255·gain·g·(ambient + projector·P·(0.5 m / z)²)` plus shot-like noise and a
//! read floor, clipped and quantised to 8 bits, with `g` the surface's shaded reflectance
//! (glints included, so they saturate) and `P` a random dot pattern thrown from the first
//! imager. The second imager sits `baseline` along the image rows (the side the world's sensor
//! draws); it sees a first-imager pixel's point at `u − fx·B/z`, found by warping each row of
//! the noise-free raster into it with a depth test. What the first imager (and so the
//! projector) cannot see, the second sees unlit: ambient light only, no dots.
//!
//! Matching scores square windows (5–9 px) over integer disparities, per scene by one of two
//! costs: census (a 5×5 or 7×7 census transform, Hamming distance plus a little absolute
//! difference, as in the D400 family's matcher) or ZNCC (zero-mean normalised cross-correlation,
//! which fattens foregrounds more: a window across an edge is ruled by the edge's contrast).
//! The sub-pixel part comes from a parabola or an equiangular fit, quantised to 1/8–1/32 px (the
//! parabola locks onto whole pixels more: terraces on sloped faces); then the checks a D400
//! exposes: texture (the first image's window deviation), score (the winner's cost per pixel),
//! uniqueness (against the best match more than a pixel away), left-right consistency within
//! one pixel, and the search range's ends. Everything is drawn per scene.

use rayon::prelude::*;

use super::raster::{Raster, to_units};
use crate::rng::Xoshiro256;

/// The most disparities searched in one scene (a bound on the cost volume: this many images
/// of `f32`); a scene needing more loses its nearest readings as out of range.
const MAX_DISPARITIES: usize = 192;

/// The cost a window pays per pixel that falls outside the second image (a census mismatch
/// on every bit, and the largest absolute difference).
const AD_CAP: f32 = 40.0;

/// The depth at which the projector's dots are as bright as its `projector` factor says.
const DOT_REFERENCE_Z: f64 = 0.5;

/// Which depth sensor the randomised worlds are seen through (`grasplab synth --sensor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sensor {
    /// `stereo`'s rules: the occlusion band, dropouts, flying pixels, then `--holes` and
    /// `--edges`.
    #[default]
    Rules,
    /// A sensor that matches: depth from census block matching of the two IR images an
    /// active stereo camera would see (docs/spec.md §9); `--holes` and `--edges` do not apply.
    Matched,
    /// One or the other, drawn per scene (half each).
    Both,
}

impl Sensor {
    /// Every choice, by its `--sensor` name.
    pub const ALL: [(&'static str, Sensor); 3] =
        [("rules", Sensor::Rules), ("matched", Sensor::Matched), ("both", Sensor::Both)];
}

/// How the matcher scores a window's match.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cost {
    /// The census transform (radius 2: 5×5, 24 bits; 3: 7×7, 48 bits), Hamming distance plus
    /// `ad_weight` × the absolute difference (grey levels, capped at [`AD_CAP`]).
    Census { radius: usize, ad_weight: f64 },
    /// Zero-mean normalised cross-correlation: 1 − ZNCC. Normalised, so a window across an
    /// edge is ruled by the edge's contrast, which moves with the nearer surface: it fattens
    /// foregrounds more than census does.
    Zncc,
}

/// One scene's matching sensor: how the images are formed and how they are matched.
#[derive(Debug, Clone, Copy)]
pub(super) struct Matcher {
    /// Dots per pixel of the first imager.
    density: f64,
    /// A dot's Gaussian radius, pixels.
    dot_sigma: f64,
    /// Ambient IR light, as a share of a white surface's full response.
    ambient: f64,
    /// The projector's strength at [`DOT_REFERENCE_Z`].
    projector: f64,
    /// The imagers' gain.
    gain: f64,
    /// Read noise, grey levels.
    read_noise: f64,
    /// Shot noise: variance per grey level of signal.
    shot: f64,
    /// How a window's match is scored.
    cost: Cost,
    /// Aggregation window radius ((2r+1)² pixels).
    window: usize,
    /// The least standard deviation of the first image's window, grey levels.
    texture: f64,
    /// The largest cost of the winner per pixel: its mean Hamming distance as a share of the
    /// census bits, or 1 − its ZNCC.
    score: f64,
    /// The winner's cost must stay below this share of the best one more than a pixel away.
    uniqueness: f64,
    /// Sub-pixel steps per pixel of disparity.
    subpixel: f64,
    /// Whether the sub-pixel part comes from an equiangular (V) fit rather than a parabola.
    equiangular: bool,
}

impl Matcher {
    /// A matching sensor drawn at random.
    pub(super) fn sample(rng: &mut Xoshiro256) -> Self {
        let sigma = rng.range(0.6, 1.3);
        let (cost, score) = if rng.chance(0.5) {
            let radius = if rng.chance(0.5) { 2 } else { 3 };
            (Cost::Census { radius, ad_weight: rng.range(0.0, 0.4) }, rng.range(0.38, 0.48))
        } else {
            (Cost::Zncc, rng.range(0.4, 0.6))
        };
        Self {
            // Larger dots, fewer of them, so that they cover about as much.
            density: rng.range(0.15, 0.4) / (1.0 + 4.0 * sigma * sigma),
            dot_sigma: sigma,
            ambient: rng.range(0.05, 0.4),
            projector: rng.range(0.6, 1.4),
            gain: rng.range(0.8, 1.2),
            read_noise: rng.range(1.0, 2.5),
            shot: rng.range(0.02, 0.08),
            cost,
            window: rng.int(2, 4),
            texture: rng.range(1.5, 3.5),
            score,
            uniqueness: rng.range(0.8, 0.95),
            subpixel: [8.0, 16.0, 32.0][rng.int(0, 2)],
            equiangular: rng.chance(0.5),
        }
    }

    /// The depth in units of `scale` (0 = no reading) and the first imager's 8-bit IR image it
    /// was matched from (dots and all), given each pixel's shaded reflectance `grey` (0..1,
    /// more where glints are), the focal length, and the second imager `side`·`baseline`
    /// metres along +x of the first.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn depth(
        &self,
        r: &Raster,
        grey: &[f64],
        fx: f64,
        baseline: f64,
        side: f64,
        scale: f64,
        rng: &mut Xoshiro256,
    ) -> (Vec<u16>, Vec<u16>) {
        let (w, h) = (r.w, r.h);
        // Mirrored when the second imager sits at −x, so that it always sits at +x below.
        let mirror = |v: &[f64]| if side > 0.0 { v.to_vec() } else { mirror_rows(v, w) };
        let (z, grey) = (mirror(&r.z), mirror(grey));
        let (left, right) = self.ir_pair(&z, &grey, w, h, fx * baseline, rng);
        let seen = z.iter().copied().filter(|&v| v > 0.0);
        let (z_lo, z_hi) = seen.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        let d_min = ((fx * baseline / z_hi).floor() as i64 - 4).max(1) as usize;
        let d_max = ((fx * baseline / z_lo).ceil() as usize + 4).min(d_min + MAX_DISPARITIES - 1).min(w - 1);
        let disparity = self.match_pair(&left, &right, w, h, d_min, d_max);
        let units: Vec<u16> =
            disparity.iter().map(|&d| if d > 0.0 { to_units(fx * baseline / d, scale) } else { 0 }).collect();
        let ir: Vec<u16> = left.iter().map(|&v| v as u16).collect();
        let unmirror = |v: Vec<u16>| if side > 0.0 { v } else { mirror_rows(&v, w) };
        (unmirror(units), unmirror(ir))
    }

    /// The two 8-bit IR images (as `f32`), from each pixel's camera depth `z` and reflectance
    /// `grey`, the second imager `fb`/z pixels to the left along each row (`fb` = fx·B).
    fn ir_pair(
        &self,
        z: &[f64],
        grey: &[f64],
        w: usize,
        h: usize,
        fb: f64,
        rng: &mut Xoshiro256,
    ) -> (Vec<f32>, Vec<f32>) {
        let pattern = DotPattern::new(rng.next_u64(), w, h, self.density, self.dot_sigma);
        let noise_seed = rng.next_u64();
        let form = |g: f64, z: f64, lit: f64, rng: &mut Xoshiro256| -> f32 {
            let fall = (DOT_REFERENCE_Z / z.max(0.1)).powi(2);
            let signal = 255.0 * self.gain * g * (self.ambient + self.projector * lit * fall);
            let noisy = signal + rng.normal() * (self.read_noise.powi(2) + self.shot * signal.max(0.0)).sqrt();
            noisy.round().clamp(0.0, 255.0) as f32
        };
        let mut left = vec![0f32; w * h];
        let mut right = vec![0f32; w * h];
        left.par_chunks_mut(w).zip(right.par_chunks_mut(w)).enumerate().for_each(|(y, (lrow, rrow))| {
            let mut rng = Xoshiro256::stream(noise_seed, y);
            let zr = &z[y * w..(y + 1) * w];
            let gr = &grey[y * w..(y + 1) * w];
            for (x, out) in lrow.iter_mut().enumerate() {
                *out = form(gr[x], zr[x], pattern.at(x as f64, y as f64), &mut rng);
            }
            let view = warp_row(zr, fb);
            for (q, out) in rrow.iter_mut().enumerate() {
                *out = match view[q] {
                    Seen::Lit { src, z } => {
                        let x0 = (src.floor() as usize).min(w - 1);
                        let x1 = (x0 + 1).min(w - 1);
                        let t = src - x0 as f64;
                        let g = gr[x0] * (1.0 - t) + gr[x1] * t;
                        form(g, z, pattern.at(src, y as f64), &mut rng)
                    }
                    Seen::Unlit { src, z } => form(gr[src], z, 0.0, &mut rng),
                };
            }
        });
        (left, right)
    }

    /// Disparity (pixels, 0 = no reading) of each first-image pixel, searched over
    /// `d_min..=d_max`, after the checks (the module docs).
    fn match_pair(&self, left: &[f32], right: &[f32], w: usize, h: usize, d_min: usize, d_max: usize) -> Vec<f64> {
        let rad = self.window;
        let count = |x: usize, y: usize| window_pixels(x, y, w, h, rad);
        let (cost, per_pixel) = match self.cost {
            Cost::Census { radius, ad_weight } => {
                let bits = ((2 * radius + 1) * (2 * radius + 1) - 1) as f32;
                (census_volume(left, right, w, h, (d_min, d_max), radius, ad_weight as f32, rad), bits)
            }
            Cost::Zncc => (zncc_volume(left, right, w, h, (d_min, d_max), rad), 0.0),
        };
        // The winner's cost per pixel on the `score` scale (mean Hamming distance per census bit,
        // or 1 − ZNCC, which the volume holds already).
        let normalised = |c: f32, x: usize, y: usize| {
            if per_pixel > 0.0 { (c / count(x, y) / per_pixel) as f64 } else { c as f64 }
        };
        let n = cost.len();
        let (mean, sq) =
            (box_sum(left, w, h, rad), box_sum(&left.iter().map(|v| v * v).collect::<Vec<_>>(), w, h, rad));
        let mut out = vec![0.0; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            // The second image's own best disparity for each of its pixels, for left-right.
            let mut back = vec![(f32::INFINITY, usize::MAX); w];
            for (k, c) in cost.iter().enumerate() {
                let d = d_min + k;
                for q in 0..w.saturating_sub(d) {
                    let v = c[y * w + q + d];
                    if v < back[q].0 {
                        back[q] = (v, k);
                    }
                }
            }
            for (x, o) in row.iter_mut().enumerate() {
                let i = y * w + x;
                let (mut best, mut c0) = (0, f32::INFINITY);
                for (k, c) in cost.iter().enumerate() {
                    if c[i] < c0 {
                        (best, c0) = (k, c[i]);
                    }
                }
                let second = cost
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| k.abs_diff(best) > 1)
                    .map(|(_, c)| c[i])
                    .fold(f32::INFINITY, f32::min);
                let m = mean[i] / count(x, y);
                let sd = (sq[i] / count(x, y) - m * m).max(0.0).sqrt();
                let d = d_min + best;
                let lr = x >= d && back[x - d].1 != usize::MAX && back[x - d].1.abs_diff(best) <= 1;
                let ok = best > 0
                    && best + 1 < n
                    && sd as f64 >= self.texture
                    && normalised(c0, x, y) <= self.score
                    && (c0 as f64) <= self.uniqueness * second as f64
                    && lr;
                if !ok {
                    continue;
                }
                let (cm, cp) = (cost[best - 1][i] as f64, cost[best + 1][i] as f64);
                // The minimum between integers: a parabola through the three costs, or two lines
                // of equal and opposite slope (census costs rise more like a V).
                let rise = if self.equiangular { cm.max(cp) - c0 as f64 } else { 0.5 * (cm - 2.0 * c0 as f64 + cp) };
                let sub = if rise > 1e-9 { (0.5 * (cm - cp) / rise).clamp(-0.5, 0.5) } else { 0.0 };
                *o = ((d as f64 + sub) * self.subpixel).round() / self.subpixel;
            }
        });
        out
    }
}

/// The census cost volume: `cost[k][i]`, the Hamming distance between the census transforms
/// (radius `rc`) of first-image pixel `i` and second-image pixel `i − d` (d = `range.0 + k`),
/// plus `ad` × their absolute difference (capped), summed over the (2·`rad` + 1)² window; a
/// pixel whose partner lies outside the second image costs the most.
#[allow(clippy::too_many_arguments)]
fn census_volume(
    left: &[f32],
    right: &[f32],
    w: usize,
    h: usize,
    range: (usize, usize),
    rc: usize,
    ad: f32,
    rad: usize,
) -> Vec<Vec<f32>> {
    let bits = ((2 * rc + 1) * (2 * rc + 1) - 1) as f32;
    let (cl, cr) = (census(left, w, h, rc), census(right, w, h, rc));
    let worst = bits + ad * AD_CAP;
    (range.0..=range.1)
        .into_par_iter()
        .map(|d| {
            let mut raw = vec![worst; w * h];
            for y in 0..h {
                for x in d..w {
                    let (i, j) = (y * w + x, y * w + x - d);
                    let ham = (cl[i] ^ cr[j]).count_ones() as f32;
                    raw[i] = ham + ad * (left[i] - right[j]).abs().min(AD_CAP);
                }
            }
            box_sum(&raw, w, h, rad)
        })
        .collect()
}

/// The ZNCC cost volume: `cost[k][i]` = 1 − the zero-mean normalised cross-correlation of the
/// (2·`rad` + 1)² windows around first-image pixel `i` and second-image pixel `i − d`
/// (d = `range.0 + k`); 2 where the second window leaves the image or either is flat.
fn zncc_volume(left: &[f32], right: &[f32], w: usize, h: usize, range: (usize, usize), rad: usize) -> Vec<Vec<f32>> {
    let (sl, sll) = (box_sum(left, w, h, rad), box_sum(&left.iter().map(|v| v * v).collect::<Vec<_>>(), w, h, rad));
    (range.0..=range.1)
        .into_par_iter()
        .map(|d| {
            // The second image shifted by d under the first, so that one window covers both.
            let mut shifted = vec![0f32; w * h];
            let mut prod = vec![0f32; w * h];
            for y in 0..h {
                for x in d..w {
                    let i = y * w + x;
                    shifted[i] = right[i - d];
                    prod[i] = left[i] * shifted[i];
                }
            }
            let sr = box_sum(&shifted, w, h, rad);
            let srr = box_sum(&shifted.iter().map(|v| v * v).collect::<Vec<_>>(), w, h, rad);
            let slr = box_sum(&prod, w, h, rad);
            (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    if x < d + rad {
                        return 2.0;
                    }
                    let n = window_pixels(x, y, w, h, rad);
                    let (ml, mr) = (sl[i] / n, sr[i] / n);
                    let (vl, vr) = (sll[i] / n - ml * ml, srr[i] / n - mr * mr);
                    if vl <= 1e-6 || vr <= 1e-6 {
                        return 2.0;
                    }
                    1.0 - (slr[i] / n - ml * mr) / (vl * vr).sqrt()
                })
                .collect()
        })
        .collect()
}

/// What the second imager sees at one pixel of a row.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seen {
    /// The point the first imager sees at (sub-pixel) column `src`, at depth `z`: lit by the
    /// projector.
    Lit { src: f64, z: f64 },
    /// A surface the first imager cannot see (so neither can the projector): the farther of the
    /// nearest seen neighbours stands in for it, first-imager column `src`.
    Unlit { src: usize, z: f64 },
}

/// One row as the second imager sees it: each first-imager pixel `u` at depth `z[u]` lands at
/// `u − fb/z[u]`; neighbours on one surface (depths within 3 mm + 1 %) are joined and the span
/// between them filled by interpolation, the nearest point winning each pixel; a span that
/// folds over (the surface turned away from the second imager) shows nothing.
fn warp_row(z: &[f64], fb: f64) -> Vec<Seen> {
    let w = z.len();
    let mut zbuf = vec![f64::INFINITY; w];
    let mut src = vec![f64::NAN; w];
    let mut put = |q: i64, zz: f64, s: f64| {
        if q >= 0 && (q as usize) < w && zz < zbuf[q as usize] {
            zbuf[q as usize] = zz;
            src[q as usize] = s;
        }
    };
    let joined = |u: usize| (z[u + 1] - z[u]).abs() < 0.003 + 0.01 * z[u];
    for u in 0..w {
        let p0 = u as f64 - fb / z[u];
        if u + 1 < w && joined(u) {
            let p1 = (u + 1) as f64 - fb / z[u + 1];
            if p1 > p0 {
                for q in p0.ceil() as i64..=p1.floor() as i64 {
                    let t = (q as f64 - p0) / (p1 - p0);
                    put(q, z[u] + t * (z[u + 1] - z[u]), u as f64 + t);
                }
            }
        } else if u == 0 || !joined(u - 1) {
            // A pixel on no span (a surface one pixel wide) lands where it rounds to.
            put(p0.round() as i64, z[u], u as f64);
        }
    }
    // Pixels nothing landed on: the farther of the nearest filled ones on either side.
    let mut out = Vec::with_capacity(w);
    let prev: Vec<Option<usize>> = (0..w)
        .scan(None, |last, q| {
            if zbuf[q].is_finite() {
                *last = Some(q);
            }
            Some(*last)
        })
        .collect();
    let mut next = vec![None; w];
    let mut last = None;
    for q in (0..w).rev() {
        if zbuf[q].is_finite() {
            last = Some(q);
        }
        next[q] = last;
    }
    for q in 0..w {
        if zbuf[q].is_finite() {
            out.push(Seen::Lit { src: src[q], z: zbuf[q] });
            continue;
        }
        let far = match (prev[q], next[q]) {
            (Some(a), Some(b)) => Some(if zbuf[a] >= zbuf[b] { a } else { b }),
            (a, b) => a.or(b),
        };
        out.push(match far {
            Some(f) => Seen::Unlit { src: (src[f].round() as usize).min(w - 1), z: zbuf[f] },
            None => Seen::Unlit { src: q, z: z[q] },
        });
    }
    out
}

/// The projector's random dots on the first imager's pixel grid at twice its resolution, a
/// dot about a pixel across and softened, integrated over a pixel's footprint and sampled
/// bilinearly at sub-pixel positions.
struct DotPattern {
    /// The pattern, `(2w + 4)` × `(2h + 4)`.
    hi: Vec<f32>,
    /// Its width.
    hw: usize,
    /// Its height.
    hh: usize,
}

impl DotPattern {
    fn new(seed: u64, w: usize, h: usize, density: f64, sigma: f64) -> Self {
        let (hw, hh) = (2 * w + 4, 2 * h + 4);
        let mut rng = Xoshiro256::new(seed);
        let raw: Vec<f32> = (0..hw * hh).map(|_| if rng.chance(density / 4.0) { 1.0 } else { 0.0 }).collect();
        // Each dot a Gaussian of `sigma` pixels (2·sigma cells), widened by the pixel's own
        // footprint (a 2×2 cells box, about σ 0.3 px): a pixel half a pixel off sees what lies
        // between, not another set of dots, so the matching cost has a rounded minimum that a
        // parabola can place between integers.
        let s = (4.0 * sigma * sigma + 0.33).sqrt();
        let reach = (3.0 * s).ceil() as usize;
        let kernel: Vec<f32> =
            (0..=2 * reach).map(|k| (-((k as f64 - reach as f64).powi(2)) / (2.0 * s * s)).exp() as f32).collect();
        let conv = |v: &[f32], step: usize, len: usize, at: fn(usize, usize) -> usize| -> Vec<f32> {
            (0..hw * hh)
                .map(|i| {
                    let pos = at(i, hw);
                    kernel
                        .iter()
                        .enumerate()
                        .map(|(k, &g)| {
                            let p = (pos + k).saturating_sub(reach).min(len - 1);
                            g * v[i - pos * step + p * step]
                        })
                        .sum()
                })
                .collect()
        };
        let across = conv(&raw, 1, hw, |i, hw| i % hw);
        let down = conv(&across, hw, hh, |i, hw| i / hw);
        // A lone dot peaks at 1 (the kernel's centre); where dots overlap they saturate.
        let hi = down.iter().map(|&v| v.min(1.0)).collect();
        Self { hi, hw, hh }
    }

    /// The pattern at first-imager pixel `(u, v)`; 0 outside it.
    fn at(&self, u: f64, v: f64) -> f64 {
        let (x, y) = (2.0 * u + 2.0, 2.0 * v + 2.0);
        if !(x >= 0.0 && y >= 0.0 && x < (self.hw - 1) as f64 && y < (self.hh - 1) as f64) {
            return 0.0;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (tx, ty) = (x - x0 as f64, y - y0 as f64);
        let p = |xx: usize, yy: usize| self.hi[yy * self.hw + xx] as f64;
        p(x0, y0) * (1.0 - tx) * (1.0 - ty)
            + p(x0 + 1, y0) * tx * (1.0 - ty)
            + p(x0, y0 + 1) * (1.0 - tx) * ty
            + p(x0 + 1, y0 + 1) * tx * ty
    }
}

/// The census transform: per pixel, one bit per other pixel of its `(2r+1)²` window, set where
/// that pixel is darker than the centre (coordinates clamped at the borders).
fn census(img: &[f32], w: usize, h: usize, r: usize) -> Vec<u64> {
    let r = r as i64;
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            let c = img[i];
            let mut bits = 0u64;
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let xx = (x + dx).clamp(0, w as i64 - 1) as usize;
                    let yy = (y + dy).clamp(0, h as i64 - 1) as usize;
                    bits = (bits << 1) | u64::from(img[yy * w + xx] < c);
                }
            }
            bits
        })
        .collect()
}

/// `v` (rows of `w`) with each row reversed.
fn mirror_rows<T: Copy>(v: &[T], w: usize) -> Vec<T> {
    v.chunks(w).flat_map(|row| row.iter().rev().copied()).collect()
}

/// How many pixels the `(2r+1)²` window around `(x, y)` holds inside a `w`×`h` image.
fn window_pixels(x: usize, y: usize, w: usize, h: usize, r: usize) -> f32 {
    (((y + r).min(h - 1) - y.saturating_sub(r) + 1) * ((x + r).min(w - 1) - x.saturating_sub(r) + 1)) as f32
}

/// The sum of `v` over each pixel's `(2r+1)²` window, clipped at the borders (separable
/// prefix sums in `f64`, so long rows lose nothing).
fn box_sum(v: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mut rows = vec![0f64; w * h];
    let mut prefix = vec![0f64; w.max(h) + 1];
    for y in 0..h {
        for x in 0..w {
            prefix[x + 1] = prefix[x] + v[y * w + x] as f64;
        }
        for x in 0..w {
            rows[y * w + x] = prefix[(x + r + 1).min(w)] - prefix[x.saturating_sub(r)];
        }
    }
    let mut out = vec![0f32; w * h];
    for x in 0..w {
        for y in 0..h {
            prefix[y + 1] = prefix[y] + rows[y * w + x];
        }
        for y in 0..h {
            out[y * w + x] = (prefix[(y + r + 1).min(h)] - prefix[y.saturating_sub(r)]) as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_sum_counts_the_clipped_window() {
        let ones = vec![1f32; 7 * 5];
        let s = box_sum(&ones, 7, 5, 1);
        assert_eq!(s[0], 4.0, "a corner sees 2×2");
        assert_eq!(s[7 + 1], 9.0, "inside, 3×3");
        assert_eq!(s[6], 4.0);
        assert_eq!(s[2 * 7], 6.0, "an edge sees 2×3");
    }

    #[test]
    fn a_flat_row_warps_by_its_disparity_and_a_step_leaves_an_unlit_gap() {
        // A floor at 1 m (disparity 20 px at fb = 20) with a block at 0.8 m (25 px) over 40..60.
        let z: Vec<f64> = (0..100).map(|u| if (40..60).contains(&u) { 0.8 } else { 1.0 }).collect();
        let view = warp_row(&z, 20.0);
        match view[10] {
            Seen::Lit { src, z } => assert!((src - 30.0).abs() < 1e-9 && z == 1.0, "{src} {z}"),
            s => panic!("{s:?}"),
        }
        // The block's left edge (u = 40) lands at 15 and hides the floor of 35..40 (landing 15..20).
        match view[16] {
            Seen::Lit { src, z } => assert!((src - 41.0).abs() < 1e-9 && z == 0.8, "{src} {z}"),
            s => panic!("{s:?}"),
        }
        // Right of the block (u = 59 lands at 34), the floor from u = 60 lands at 40: 35..40
        // are floor hidden from the first imager (its points lie under the block), so unlit.
        for (q, seen) in view.iter().enumerate().take(40).skip(35) {
            assert!(matches!(seen, Seen::Unlit { z, .. } if *z == 1.0), "{q}: {seen:?}");
        }
        assert!(matches!(view[40], Seen::Lit { z, .. } if z == 1.0));
    }

    /// A 160×80 scene: a white floor at 0.6 m with a white block at 0.5 m over columns 60..100,
    /// and a black patch of floor over columns 10..40.
    fn scene() -> (Vec<f64>, Vec<f64>, usize, usize) {
        let (w, h) = (160, 80);
        let z = (0..w * h).map(|i| if (60..100).contains(&(i % w)) { 0.5 } else { 0.6 }).collect();
        let grey = (0..w * h).map(|i| if (10..40).contains(&(i % w)) { 0.01 } else { 0.8 }).collect();
        (z, grey, w, h)
    }

    fn matcher() -> Matcher {
        Matcher {
            density: 0.12,
            dot_sigma: 0.7,
            ambient: 0.2,
            projector: 1.0,
            gain: 1.0,
            read_noise: 1.5,
            shot: 0.04,
            cost: Cost::Census { radius: 3, ad_weight: 0.2 },
            window: 3,
            texture: 2.0,
            score: 0.42,
            uniqueness: 0.9,
            subpixel: 16.0,
            equiangular: false,
        }
    }

    fn raster(z: Vec<f64>, w: usize, h: usize) -> Raster {
        let n = w * h;
        Raster { w, h, z, surf: vec![0; n], normal: vec![[0.0, 0.0, 1.0]; n], a: vec![0.0; n], b: vec![0.0; n] }
    }

    #[test]
    fn matching_reads_lit_surfaces_loses_dark_ones_and_the_occluded_band() {
        let (z, grey, w, h) = scene();
        let r = raster(z.clone(), w, h);
        let zncc = Matcher { cost: Cost::Zncc, score: 0.5, ..matcher() };
        for (name, m) in [("census", matcher()), ("zncc", zncc)] {
            // fx·B = 500 × 0.05 = 25: disparities 41.7 (floor) and 50 (block); the band 8.3 px wide.
            let (units, _) = m.depth(&r, &grey, 500.0, 0.05, 1.0, 0.0001, &mut Xoshiro256::new(7));
            let inner = |x: usize| (10..h - 10).map(move |y| y * w + x);
            let share = |xs: std::ops::Range<usize>, pred: &dyn Fn(u16, f64) -> bool| {
                let all: Vec<usize> = xs.flat_map(inner).collect();
                all.iter().filter(|&&i| pred(units[i], z[i])).count() as f64 / all.len() as f64
            };
            let close = |u: u16, z: f64| u != 0 && (u as f64 * 0.0001 - z).abs() < 0.004;
            // The lit floor and block top read true almost everywhere (away from the steps).
            assert!(share(110..150, &close) > 0.95, "{name}: floor {}", share(110..150, &close));
            assert!(share(66..94, &close) > 0.95, "{name}: block {}", share(66..94, &close));
            // The black patch: nearly nothing to match.
            let read = |u: u16, _: f64| u != 0;
            assert!(share(14..36, &read) < 0.1, "{name}: dark patch {}", share(14..36, &read));
            // The second imager (at +x) cannot see the floor just left of the block (the block
            // hides it): the band 52..60 is mostly lost, and the floor right of the block reads.
            assert!(share(53..59, &read) < 0.3, "{name}: occluded band {}", share(53..59, &read));
            assert!(share(104..114, &close) > 0.9, "{name}: right of the block {}", share(104..114, &close));
        }
    }

    #[test]
    fn a_mirrored_sensor_puts_the_band_on_the_other_side() {
        let (z, grey, w, h) = scene();
        let r = raster(z, w, h);
        let (units, ir) = matcher().depth(&r, &grey, 500.0, 0.05, -1.0, 0.0001, &mut Xoshiro256::new(7));
        let lost = |xs: std::ops::Range<usize>| {
            let all: Vec<usize> = xs.flat_map(|x| (10..h - 10).map(move |y| y * w + x)).collect();
            all.iter().filter(|&&i| units[i] == 0).count() as f64 / all.len() as f64
        };
        assert!(lost(101..107) > 0.7, "band right of the block {}", lost(101..107));
        // The IR image comes back the right way round: the black patch where it is.
        let mean = |xs: std::ops::Range<usize>| {
            let all: Vec<usize> = xs.flat_map(|x| (0..h).map(move |y| y * w + x)).collect();
            all.iter().map(|&i| ir[i] as f64).sum::<f64>() / all.len() as f64
        };
        assert!(mean(14..36) * 4.0 < mean(110..150), "IR {} vs {}", mean(14..36), mean(110..150));
        assert!(lost(46..54) < 0.1, "left of the block {}", lost(46..54));
    }

    #[test]
    fn the_same_seed_matches_the_same_depth() {
        let (z, grey, w, h) = scene();
        let r = raster(z, w, h);
        let a = matcher().depth(&r, &grey, 500.0, 0.05, 1.0, 0.001, &mut Xoshiro256::new(3));
        assert_eq!(a, matcher().depth(&r, &grey, 500.0, 0.05, 1.0, 0.001, &mut Xoshiro256::new(3)));
        assert_ne!(a, matcher().depth(&r, &grey, 500.0, 0.05, 1.0, 0.001, &mut Xoshiro256::new(4)));
    }
}
