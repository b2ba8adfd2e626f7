//! Synthetic bin scenes seen from above, with truthful labels: the built-in demo data and
//! the training data of the CNN (SPEC §1–§5).
//!
//! # What a scene is
//! A tote (orange/red, like a real one) seen straight down by a pinhole camera (`fx` pixels,
//! principal point at the image centre, SPEC §2): a flat floor 0.68–0.74 m away, walls
//! sloping up to a rim 0.12–0.16 m above the floor near the image border, a flat rim and,
//! where the image reaches past it, the table outside. On the floor lie chain-link-like
//! rectangular frames (the thesis's parts, Fig. 3.2) in its three postures — flat (a
//! rectangular ring), standing on a long side, standing on an end — plus a few plain
//! blocks, piled: each part rests on the highest thing under its footprint, so parts stack
//! and occlude each other. Every part is a set of metric boxes; each pixel's ray is cast
//! against them (so a box top at depth `Z` spans `fx·L/Z` pixels and boxes off-centre show
//! their sides). Frame dimensions: outer length 30–60 mm, width 18–35 mm, bar 5–9 mm,
//! thickness 12–25 mm, skewed toward thin bars and wide holes so that many flat links are
//! graspable across a bar; one or two lots (sizes) per bin, steel or painted.
//!
//! From that one geometry the module renders:
//! - `clean_depth`: the exact depth, quantised to units, with a reading everywhere;
//! - `depth`: a structured-light-like sensor: Gaussian noise growing with depth
//!   (σ ≈ 0.8 mm at the rim to 1.4 mm at the floor), a gentle low-frequency wobble, mixed
//!   ("flying") pixels at discontinuities, projector shadows (no reading) on the left side
//!   of raised edges, sparse dropouts (~0.5 %), dropouts on steep faces and a few blobs;
//! - `ir`: 8-bit intensity lit by an emitter at the camera (albedo × cos / z², dark parts,
//!   brighter bin, specular glints on steel, ambient occlusion, projector shadows,
//!   vignetting, speckle);
//! - `rgb`: the same scene in colour under a ceiling light (tote colour, steel-grey or
//!   painted parts, dirt texture, highlights, noise).
//!
//! # Labels (SPEC §4, §5)
//! Positives come from the ground-truth processor (SPEC §3) run on `clean_depth` with the
//! angle sets, at the gripper of [`SynthParams`]. Seeds are graspable pixels with the
//! longest run of positive angles, at least 15 px apart; θ is the circular mean of that run
//! (not of all positive angles: a pixel may be positive in a wide or split cone). From the
//! seed a rectangle grows along the jaw axis `v` (at most 1.2 plate widths) and along the
//! closing axis `u` while every pixel under it (centre within 0.4 px of it) is positive at θ
//! (the processor angles within one step of θ), trying `v`-first, `u`-first and alternating
//! growth and keeping the largest; the `v` edge is kept strictly the longest (≥ 4 px; `u`
//! ≥ 3 px), so the label's ground-truth orientation — perpendicular to its longest edge — is θ.
//! A rectangle is kept only if
//! - its centre is positive by [`ground_truth::pose_positive`] at θ, θ ± π/24 and θ ± π/12;
//! - at least 80 % of the training poses SPEC §5 derives from it (pixel under it × processor
//!   angle within ±π/12 of θ) are really positive. (With the default gripper, 15 mm between
//!   the plates' inner faces, a 5–9 mm bar admits a cone of roughly ±5–20° depending on
//!   where across it the centre lies, so ±π/12 cannot hold everywhere; in practice the kept
//!   labels score 0.8–1.0, about 0.93 on average.)
//!
//! Negatives — empty floor, walls/rim/table, flat part tops, just beside positives, part
//! edges the gripper cannot take — are 15–40 px rectangles at random angles that contain no
//! pixel of the graspable mask dilated by 2 px, so every pose inside them is negative; about
//! as many as positives (at least 8), the challenging kinds drawn twice as often, none
//! overlapping another. Every label is inside the image and passes [`labels::validate`].
//!
//! Everything is a pure function of the seed and the parameters: the generator has its own
//! PRNG (SplitMix64-seeded xoshiro256**), so a seed renders the same scene in every version
//! that keeps [`GENERATOR`].

use std::f64::consts::PI;
use std::path::Path;

use crate::geometry::{RotatedRect, angle_diff, circular_mean};
use crate::gripper::Gripper;
use crate::ground_truth::{self, DEFAULT_ANGLE_STEP, GroundTruth, Params as GtParams};
use crate::imaging::{self, DepthImage, IrImage};
use crate::labels::{self, Label, LabelClass};

use rayon::prelude::*;

/// The generator's name and version, written into each scene's `.json`.
pub const GENERATOR: &str = "grasplab synth v1";

/// What to render (SPEC §1–§2 defaults: 640×480, `fx` 475, millimetre units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthParams {
    /// Image width in pixels (at least 64).
    pub width: u32,
    /// Image height in pixels (at least 64).
    pub height: u32,
    /// Focal length in pixels (SPEC §2, default 475).
    pub fx: f64,
    /// Metres per depth unit (SPEC §1, default 0.001).
    pub depth_scale: f64,
    /// The gripper the labels are computed for (SPEC §2).
    pub gripper: Gripper,
    /// Inclusive range of the number of parts placed in the bin (default `(8, 24)`).
    pub parts: (usize, usize),
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: crate::camera::DEFAULT_FX,
            depth_scale: crate::camera::DEFAULT_DEPTH_SCALE,
            gripper: Gripper::default(),
            parts: (8, 24),
        }
    }
}

/// One rendered scene: images of one camera shot and its labels (SPEC §1, §4).
#[derive(Debug, Clone, PartialEq)]
pub struct SynthScene {
    /// Sensor-like depth in `depth_scale` units; `0` = no reading.
    pub depth: DepthImage,
    /// The exact depth in the same units, a reading at every pixel (for exact evaluation).
    pub clean_depth: DepthImage,
    /// 8-bit IR intensity (`bits: 8`).
    pub ir: IrImage,
    /// Colour image registered to the depth.
    pub rgb: image::RgbImage,
    /// Positive and negative labels, all inside the image and valid (SPEC §4).
    pub labels: Vec<Label>,
    /// Focal length in pixels used to render.
    pub fx: f64,
    /// Metres per depth unit.
    pub depth_scale: f64,
    /// The seed this scene was rendered from.
    pub seed: u64,
}

// ---------------------------------------------------------------------------------------
// Deterministic randomness
// ---------------------------------------------------------------------------------------

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// xoshiro256** seeded through SplitMix64: small, fast and fixed forever.
#[derive(Debug, Clone)]
struct Rng {
    s: [u64; 4],
    /// The second value of the last Box–Muller pair.
    spare: Option<f64>,
}

impl Rng {
    fn new(seed: u64) -> Self {
        let mut st = seed;
        let s = [splitmix64(&mut st), splitmix64(&mut st), splitmix64(&mut st), splitmix64(&mut st)];
        Self { s, spare: None }
    }

    /// The stream of row `y` of an image stage, so that rows can be rendered in parallel.
    fn row(seed: u64, y: usize) -> Self {
        Self::new(seed ^ (y as u64 + 1).wrapping_mul(0xA24B_AED4_963E_E407))
    }

    fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)`.
    fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }

    /// Uniform integer in `lo..=hi`.
    fn int(&mut self, lo: usize, hi: usize) -> usize {
        if hi <= lo {
            return lo;
        }
        let n = (hi - lo + 1) as u64;
        lo + ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    fn chance(&mut self, p: f64) -> bool {
        self.f64() < p
    }

    /// Standard normal (Box–Muller, both values of a pair used).
    fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = 1.0 - self.f64();
        let u2 = self.f64();
        let r = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (2.0 * PI * u2).sin_cos();
        self.spare = Some(r * sin);
        r * cos
    }

    /// An independent stream, so that changing one stage does not shift another.
    fn fork(&mut self) -> Rng {
        Rng::new(self.next_u64())
    }
}

/// Smooth value noise in `[0, 1)` on a unit lattice.
fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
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
fn fbm(seed: u64, x: f64, y: f64) -> f64 {
    (2.0 * value_noise(seed, x, y) + value_noise(seed ^ 0xA5A5, 2.1 * x, 2.1 * y)) / 3.0
}

// ---------------------------------------------------------------------------------------
// Scene geometry (metres; camera frame X right, Y down, Z = depth; heights above the floor)
// ---------------------------------------------------------------------------------------

const FLOOR: u16 = 0;
const WALL: u16 = 1;
const RIM: u16 = 2;
const TABLE: u16 = 3;
/// Surface id of part `k` is `PART0 + k`.
const PART0: u16 = 4;

/// The tote: floor rectangle, sloped walls, flat rim of width `rim_w`, table outside.
#[derive(Debug, Clone, Copy)]
struct Bin {
    z_floor: f64,
    rim_height: f64,
    /// Centre offset from the optical axis.
    ox: f64,
    oy: f64,
    /// cos/sin of the bin's yaw.
    c: f64,
    s: f64,
    /// Half extents of the floor and of the rim's inner edge, in the bin frame.
    xf: f64,
    yf: f64,
    xr: f64,
    yr: f64,
    rim_w: f64,
    z_table: f64,
}

impl Bin {
    fn z_rim(&self) -> f64 {
        self.z_floor - self.rim_height
    }

    /// Camera-frame XY to bin frame.
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.ox, y - self.oy);
        (dx * self.c + dy * self.s, -dx * self.s + dy * self.c)
    }

    /// Bin frame to camera-frame XY.
    fn world(&self, lx: f64, ly: f64) -> (f64, f64) {
        (self.ox + lx * self.c - ly * self.s, self.oy + lx * self.s + ly * self.c)
    }

    /// Wall parameter: ≤ 0 on the floor, 1 at the rim's inner edge.
    fn wall_t(&self, lx: f64, ly: f64) -> (f64, bool) {
        let tx = (lx.abs() - self.xf) / (self.xr - self.xf);
        let ty = (ly.abs() - self.yf) / (self.yr - self.yf);
        if tx >= ty { (tx, true) } else { (ty, false) }
    }

    /// Casts the ray `(a·Z, b·Z, Z)`: depth, surface and up-frame normal.
    fn cast(&self, a: f64, b: f64) -> (f64, u16, [f64; 3]) {
        let zr = self.z_rim();
        let (lx, ly) = self.local(a * zr, b * zr);
        let out = (lx.abs() - self.xr).max(ly.abs() - self.yr);
        if out > self.rim_w {
            return (self.z_table, TABLE, [0.0, 0.0, 1.0]);
        }
        if out > 0.0 {
            return (zr, RIM, [0.0, 0.0, 1.0]);
        }
        let zf = self.z_floor;
        let (lx, ly) = self.local(a * zf, b * zf);
        if self.wall_t(lx, ly).0 <= 0.0 {
            return (zf, FLOOR, [0.0, 0.0, 1.0]);
        }
        // The wall faces the camera, so g(Z) = Z − z_floor + h(Z) grows along the ray and
        // h = H·max(t_x, t_y): the hit is the smaller of the roots for t_x and t_y, each a
        // linear equation once the side (sign of the bin-frame coordinate) is fixed.
        let g = |z: f64| {
            let (lx, ly) = self.local(a * z, b * z);
            z - zf + self.rim_height * self.wall_t(lx, ly).0.clamp(0.0, 1.0)
        };
        let (lx0, ly0) = self.local(0.0, 0.0);
        let (lx1, ly1) = self.local(a, b);
        let (kx, ky) = (lx1 - lx0, ly1 - ly0); // l(Z) = l0 + k·Z
        let root = |l0: f64, k: f64, half: f64, run: f64| {
            let sg = (l0 + k * zf).signum();
            let q = self.rim_height / run;
            let den = 1.0 + q * sg * k;
            (den > 1e-9).then(|| (zf - q * (sg * l0 - half)) / den)
        };
        let candidates = [root(lx0, kx, self.xf, self.xr - self.xf), root(ly0, ky, self.yf, self.yr - self.yf)];
        let closed = candidates.into_iter().flatten().filter(|z| (zr..=zf).contains(z)).fold(f64::INFINITY, f64::min);
        let z = if closed.is_finite() && g(closed).abs() < 1e-9 {
            closed
        } else {
            let (mut lo, mut hi) = (zr, zf);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if g(mid) < 0.0 { lo = mid } else { hi = mid }
            }
            0.5 * (lo + hi)
        };
        let (lx, ly) = self.local(a * z, b * z);
        let (_, along_x) = self.wall_t(lx, ly);
        // Height rises outward: the normal tilts back toward the bin's centre.
        let (gx, gy) = if along_x {
            (lx.signum() * self.rim_height / (self.xr - self.xf), 0.0)
        } else {
            (0.0, ly.signum() * self.rim_height / (self.yr - self.yf))
        };
        let (wx, wy) = (gx * self.c - gy * self.s, gx * self.s + gy * self.c);
        let n = norm3([-wx, -wy, 1.0]);
        (z, WALL, n)
    }
}

fn norm3(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
    [v[0] / l, v[1] / l, v[2] / l]
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// An upright box: centre, yaw (cos/sin), half length along `e1`, half width along `e2`,
/// heights `h0..h1` above the floor, and the part it belongs to.
#[derive(Debug, Clone, Copy)]
struct Cuboid {
    x: f64,
    y: f64,
    c: f64,
    s: f64,
    hl: f64,
    hw: f64,
    h0: f64,
    h1: f64,
    part: usize,
}

impl Cuboid {
    fn corners(&self) -> [[f64; 2]; 4] {
        let (c, s) = (self.c, self.s);
        [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]].map(|[i, j]| {
            let (lx, ly) = (i * self.hl, j * self.hw);
            [self.x + lx * c - ly * s, self.y + lx * s + ly * c]
        })
    }

    /// Ray `(a·Z, b·Z, Z)` against the box: entry depth and up-frame normal of the face hit.
    fn hit(&self, a: f64, b: f64, z_floor: f64) -> Option<(f64, [f64; 3])> {
        let mut lo = z_floor - self.h1;
        let mut hi = z_floor - self.h0;
        let mut normal = [0.0, 0.0, 1.0];
        // Along e1: s1(Z) = k·Z − m must lie in [−h, h].
        let slabs = [
            (a * self.c + b * self.s, self.x * self.c + self.y * self.s, self.hl, [self.c, self.s]),
            (-a * self.s + b * self.c, -self.x * self.s + self.y * self.c, self.hw, [-self.s, self.c]),
        ];
        for (k, m, h, e) in slabs {
            if k.abs() < 1e-12 {
                if m.abs() > h {
                    return None;
                }
                continue;
            }
            let (p, q) = ((m - h) / k, (m + h) / k);
            let (l, u) = if p < q { (p, q) } else { (q, p) };
            if l > lo {
                lo = l;
                let sg = -k.signum();
                normal = [sg * e[0], sg * e[1], 0.0];
            }
            hi = hi.min(u);
        }
        (lo <= hi).then_some((lo, normal))
    }
}

/// Separating-axis test for two convex quadrilaterals (touching does not count).
fn quads_overlap(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let p = poly[i];
            let q = poly[(i + 1) % 4];
            let axis = [-(q[1] - p[1]), q[0] - p[0]];
            let proj = |pts: &[[f64; 2]; 4]| {
                pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    let d = v[0] * axis[0] + v[1] * axis[1];
                    (lo.min(d), hi.max(d))
                })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            let tol = 1e-9 * (axis[0].abs() + axis[1].abs());
            if a1 <= b0 + tol || b1 <= a0 + tol {
                return false;
            }
        }
    }
    true
}

/// Surface appearance: IR albedo, RGB albedo, specular strength, texture strength.
#[derive(Debug, Clone, Copy)]
struct Material {
    ir: f64,
    rgb: [f64; 3],
    spec: f64,
    texture: f64,
}

/// A chain link's outer length and width, bar width and plate thickness (metres).
#[derive(Debug, Clone, Copy)]
struct LinkDims {
    length: f64,
    width: f64,
    bar: f64,
    thickness: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Posture {
    /// Lying flat: a rectangular ring.
    Flat,
    /// Standing on a long side: a ridge `thickness` wide, `width` high.
    Side,
    /// Standing on an end: a ridge `thickness` wide, `length` high.
    End,
    /// A plain block.
    Block,
}

/// The boxes of one part in its own frame (x along its length), resting at height `rest`:
/// `(cx, cy, half_x, half_y, h0, h1)`.
fn part_boxes(posture: Posture, d: LinkDims, rest: f64) -> Vec<[f64; 6]> {
    let (l, w, b, t) = (d.length, d.width, d.bar, d.thickness);
    match posture {
        Posture::Flat => vec![
            [0.0, w / 2.0 - b / 2.0, l / 2.0, b / 2.0, rest, rest + t],
            [0.0, -(w / 2.0 - b / 2.0), l / 2.0, b / 2.0, rest, rest + t],
            [l / 2.0 - b / 2.0, 0.0, b / 2.0, w / 2.0 - b, rest, rest + t],
            [-(l / 2.0 - b / 2.0), 0.0, b / 2.0, w / 2.0 - b, rest, rest + t],
        ],
        // A frame in the vertical plane: bottom and top bars, two posts.
        Posture::Side | Posture::End => {
            let (span, tall) = if posture == Posture::Side { (l, w) } else { (w, l) };
            vec![
                [0.0, 0.0, span / 2.0, t / 2.0, rest, rest + b],
                [0.0, 0.0, span / 2.0, t / 2.0, rest + tall - b, rest + tall],
                [span / 2.0 - b / 2.0, 0.0, b / 2.0, t / 2.0, rest + b, rest + tall - b],
                [-(span / 2.0 - b / 2.0), 0.0, b / 2.0, t / 2.0, rest + b, rest + tall - b],
            ]
        }
        // For blocks the dims mean: length × width footprint, thickness high.
        Posture::Block => vec![[0.0, 0.0, l / 2.0, w / 2.0, rest, rest + t]],
    }
}

/// The sampled scene before rendering.
struct Layout {
    bin: Bin,
    cuboids: Vec<Cuboid>,
    /// Per part.
    materials: Vec<Material>,
    floor: Material,
    wall: Material,
    rim: Material,
    table: Material,
    /// Seed of the texture noise.
    texture_seed: u64,
}

impl Layout {
    fn material(&self, surf: u16) -> Material {
        match surf {
            FLOOR => self.floor,
            WALL => self.wall,
            RIM => self.rim,
            TABLE => self.table,
            p => self.materials[(p - PART0) as usize],
        }
    }
}

fn jitter_rgb(rng: &mut Rng, base: [f64; 3], amount: f64) -> [f64; 3] {
    let k = 1.0 + rng.range(-amount, amount);
    base.map(|v| (v * k * (1.0 + rng.range(-amount, amount) * 0.5)).clamp(0.0, 1.0))
}

fn sample_layout(rng: &mut Rng, p: &SynthParams) -> Layout {
    let (w, h, fx) = (p.width as f64, p.height as f64, p.fx);
    let z_floor = rng.range(0.68, 0.74);
    let rim_height = rng.range(0.12, 0.16);
    let zr = z_floor - rim_height;
    let yaw: f64 = if rng.chance(0.6) { rng.range(-2.5, 2.5).to_radians() } else { 0.0 };
    let margin = rng.range(6.0, 28.0);
    let band = rng.range(30.0, 50.0);
    let ox = rng.range(-8.0, 8.0) * zr / fx;
    let oy = rng.range(-8.0, 8.0) * zr / fx;
    let xr = (w / 2.0 - margin) * zr / fx;
    let yr = (h / 2.0 - margin) * zr / fx;
    // Walls slope outward at least a little; at the image border perspective already
    // shows the wall over a band of fx·x·(1/z_rim − 1/z_floor) pixels.
    let xf = ((w / 2.0 - margin - band) * z_floor / fx).min(xr - 0.006).max(0.4 * xr);
    let yf = ((h / 2.0 - margin - band) * z_floor / fx).min(yr - 0.006).max(0.4 * yr);
    let bin = Bin {
        z_floor,
        rim_height,
        ox,
        oy,
        c: yaw.cos(),
        s: yaw.sin(),
        xf,
        yf,
        xr,
        yr,
        rim_w: rng.range(0.015, 0.035),
        z_table: z_floor + rng.range(0.005, 0.04),
    };

    // Tote colour: orange or red, like real ones.
    let tote = if rng.chance(0.6) { [0.88, 0.42, 0.12] } else { [0.72, 0.14, 0.11] };
    let tote = jitter_rgb(rng, tote, 0.08);
    let floor = Material { ir: rng.range(0.65, 0.8), rgb: tote, spec: 0.05, texture: 0.12 };
    let wall = Material { rgb: tote.map(|v| v * 0.95), texture: 0.08, ..floor };
    let rim = Material { ir: floor.ir * 1.05, rgb: tote.map(|v| (v * 1.05).min(1.0)), texture: 0.05, ..floor };
    let table_rgb = if rng.chance(0.5) { [0.42, 0.42, 0.44] } else { [0.55, 0.42, 0.28] };
    let table = Material { ir: rng.range(0.4, 0.6), rgb: jitter_rgb(rng, table_rgb, 0.1), spec: 0.0, texture: 0.2 };

    // Parts: one or two families of identical links (a bin of one production lot).
    // Bars skew thin and frames wide, within the ranges, so that many lie-flat links have
    // a hole a plate fits into (the ground truth decides which really do).
    let family = |rng: &mut Rng| {
        let length = 0.030 + 0.030 * rng.f64().powf(0.35);
        let bar = 0.005 + 0.004 * rng.f64().powi(2);
        let wmin = (0.018f64).max(2.0 * bar + 0.012);
        let wmax = (0.035f64).min(length - 0.004).max(wmin);
        let width = wmin + (wmax - wmin) * rng.f64().powf(0.3);
        LinkDims { length, width, bar, thickness: rng.range(0.012, 0.025) }
    };
    let families: Vec<LinkDims> = (0..if rng.chance(0.3) { 2 } else { 1 }).map(|_| family(rng)).collect();
    let steel = |rng: &mut Rng| {
        let g = rng.range(0.36, 0.55);
        Material {
            ir: rng.range(0.18, 0.32),
            rgb: [g * 0.96, g * 0.99, g * 1.04],
            spec: rng.range(0.25, 0.5),
            texture: 0.05,
        }
    };
    let palette = [[0.12, 0.12, 0.13], [0.15, 0.3, 0.7], [0.9, 0.75, 0.15], [0.2, 0.55, 0.25], [0.85, 0.85, 0.82]];
    let painted = |rng: &mut Rng| {
        let base = palette[rng.int(0, palette.len() - 1)];
        Material {
            ir: rng.range(0.15, 0.3),
            rgb: jitter_rgb(rng, base, 0.06),
            spec: rng.range(0.08, 0.2),
            texture: 0.04,
        }
    };
    let style = rng.f64();
    let lot = if style < 0.55 { steel(rng) } else { painted(rng) };

    let n_parts = rng.int(p.parts.0, p.parts.1.max(p.parts.0));
    let n_piles = rng.int(1, 3);
    let piles: Vec<(f64, f64)> = (0..n_piles)
        .map(|_| (rng.range(-0.7, 0.7) * (xf - 0.05).max(0.0), rng.range(-0.7, 0.7) * (yf - 0.05).max(0.0)))
        .collect();
    let pile_sigma = rng.range(0.025, 0.05);
    // From scattered (easy) to heaped (hard) bins.
    let pile_share = rng.range(0.3, 0.85);

    let mut cuboids: Vec<Cuboid> = Vec::new();
    let mut materials = Vec::new();
    for _ in 0..n_parts {
        let dims = families[rng.int(0, families.len() - 1)];
        let vary = |rng: &mut Rng, v: f64| v * rng.range(0.98, 1.02);
        let mut dims = LinkDims {
            length: vary(rng, dims.length),
            width: vary(rng, dims.width),
            bar: vary(rng, dims.bar),
            thickness: vary(rng, dims.thickness),
        };
        let roll = rng.f64();
        let posture = match roll {
            r if r < 0.62 => Posture::Flat,
            r if r < 0.82 => Posture::Side,
            r if r < 0.89 => Posture::End,
            _ => Posture::Block,
        };
        if posture == Posture::Block {
            dims = LinkDims {
                length: rng.range(0.02, 0.05),
                width: rng.range(0.015, 0.04),
                bar: 0.0,
                thickness: rng.range(0.01, 0.03),
            };
        }
        let material = if style < 0.8 {
            lot
        } else if rng.chance(0.5) {
            steel(rng)
        } else {
            painted(rng)
        };
        let part = materials.len();
        for _try in 0..30 {
            let (px, py) = if rng.chance(pile_share) {
                let (cx, cy) = piles[rng.int(0, piles.len() - 1)];
                (cx + pile_sigma * rng.normal(), cy + pile_sigma * rng.normal())
            } else {
                (rng.range(-1.0, 1.0) * xf, rng.range(-1.0, 1.0) * yf)
            };
            let yaw = rng.range(0.0, 2.0 * PI);
            let (c, s) = (yaw.cos(), yaw.sin());
            let place = |posture: Posture, rest: f64| -> Vec<Cuboid> {
                part_boxes(posture, dims, rest)
                    .into_iter()
                    .map(|[bx, by, hx, hy, h0, h1]| {
                        let (lx, ly) = (px + bx * c - by * s, py + bx * s + by * c);
                        let (x, y) = bin.world(lx, ly);
                        let (wc, ws) = (c * bin.c - s * bin.s, s * bin.c + c * bin.s);
                        Cuboid { x, y, c: wc, s: ws, hl: hx, hw: hy, h0, h1, part }
                    })
                    .collect()
            };
            let boxes = place(posture, 0.0);
            let on_floor = boxes.iter().flat_map(|b| b.corners()).all(|[x, y]| {
                let (lx, ly) = bin.local(x, y);
                lx.abs() <= xf - 0.002 && ly.abs() <= yf - 0.002
            });
            if !on_floor {
                continue;
            }
            let rest = boxes
                .iter()
                .flat_map(|b| {
                    let q = b.corners();
                    cuboids.iter().filter(move |o| quads_overlap(&q, &o.corners())).map(|o| o.h1)
                })
                .fold(0.0f64, f64::max);
            // Standing parts only stand on the floor; on the pile they topple flat.
            let mut posture_here = posture;
            if rest > 0.0 && matches!(posture, Posture::Side | Posture::End) {
                posture_here = Posture::Flat;
            }
            let mut boxes = place(posture_here, 0.0);
            let rest = if posture_here != posture {
                boxes
                    .iter()
                    .flat_map(|b| {
                        let q = b.corners();
                        cuboids.iter().filter(move |o| quads_overlap(&q, &o.corners())).map(|o| o.h1)
                    })
                    .fold(0.0f64, f64::max)
            } else {
                rest
            };
            let top = boxes.iter().map(|b| b.h1).fold(0.0, f64::max);
            if rest + top > rim_height - 0.015 {
                continue;
            }
            for b in &mut boxes {
                b.h0 += rest;
                b.h1 += rest;
            }
            cuboids.extend(boxes);
            break;
        }
        materials.push(material);
    }
    Layout { bin, cuboids, materials, floor, wall, rim, table, texture_seed: rng.next_u64() }
}

// ---------------------------------------------------------------------------------------
// Rendering
// ---------------------------------------------------------------------------------------

/// The noise-free raster: depth in metres, surface id and up-frame normal per pixel.
struct Raster {
    w: usize,
    h: usize,
    z: Vec<f64>,
    surf: Vec<u16>,
    normal: Vec<[f64; 3]>,
    /// Ray slopes per column and row: X = a·Z, Y = b·Z.
    a: Vec<f64>,
    b: Vec<f64>,
}

fn raycast(layout: &Layout, p: &SynthParams) -> Raster {
    let (w, h) = (p.width as usize, p.height as usize);
    let (ppx, ppy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let a: Vec<f64> = (0..w).map(|x| (x as f64 - ppx) / p.fx).collect();
    let b: Vec<f64> = (0..h).map(|y| (y as f64 - ppy) / p.fx).collect();
    let mut z = vec![0.0; w * h];
    let mut surf = vec![FLOOR; w * h];
    let mut normal = vec![[0.0, 0.0, 1.0]; w * h];
    z.par_chunks_mut(w).zip(surf.par_chunks_mut(w)).zip(normal.par_chunks_mut(w)).enumerate().for_each(
        |(y, ((zr, sr), nr))| {
            for (x, &ax) in a.iter().enumerate() {
                (zr[x], sr[x], nr[x]) = layout.bin.cast(ax, b[y]);
            }
        },
    );
    let zf = layout.bin.z_floor;
    for cb in &layout.cuboids {
        // Pixel bounds of the box: project its eight corners.
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [cx, cy] in cb.corners() {
            for hh in [cb.h0, cb.h1] {
                let zz = zf - hh;
                let (px, py) = (ppx + p.fx * cx / zz, ppy + p.fx * cy / zz);
                x0 = x0.min(px);
                x1 = x1.max(px);
                y0 = y0.min(py);
                y1 = y1.max(py);
            }
        }
        let xa = (x0.floor() - 1.0).max(0.0) as usize;
        let ya = (y0.floor() - 1.0).max(0.0) as usize;
        let xb = ((x1.ceil() + 1.0).max(0.0) as usize).min(w - 1);
        let yb = ((y1.ceil() + 1.0).max(0.0) as usize).min(h - 1);
        for (y, &by) in b.iter().enumerate().take(yb + 1).skip(ya) {
            for (x, &ax) in a.iter().enumerate().take(xb + 1).skip(xa) {
                let i = y * w + x;
                if let Some((zz, n)) = cb.hit(ax, by, zf)
                    && zz < z[i]
                {
                    z[i] = zz;
                    surf[i] = PART0 + cb.part as u16;
                    normal[i] = n;
                }
            }
        }
    }
    Raster { w, h, z, surf, normal, a, b }
}

fn to_units(z: f64, scale: f64) -> u16 {
    (z / scale).round().clamp(1.0, u16::MAX as f64) as u16
}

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

/// Whether a pixel sits at a depth discontinuity (an 8-neighbour differs by more than 5 mm).
fn edge_map(r: &Raster) -> Vec<bool> {
    let (w, h) = (r.w, r.h);
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let z = r.z[y * w + x];
            let mut e = false;
            for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0
                    && ny >= 0
                    && (nx as usize) < w
                    && (ny as usize) < h
                    && (r.z[ny as usize * w + nx as usize] - z).abs() > 0.005
                {
                    e = true;
                    break;
                }
            }
            out[y * w + x] = e;
        }
    }
    out
}

/// The sensor model: returns the noisy depth units and the projector-shadow mask.
fn sensor_depth(r: &Raster, p: &SynthParams, rng: &mut Rng) -> (Vec<u16>, Vec<bool>) {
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
        let mut rng = Rng::row(noise_seed, y);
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
            let view = norm3([-r.a[x], -r.b[y], 1.0]);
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
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let (fx, fy) = (dx as f64, dy as f64);
                let (u, v) = (fx * rot.cos() + fy * rot.sin(), -fx * rot.sin() + fy * rot.cos());
                let d = (u / ra).powi(2) + (v / rb).powi(2);
                if d < 0.7 + 0.6 * value_noise(blob_seed, x as f64 / 2.0, y as f64 / 2.0) {
                    units[y as usize * w + x as usize] = 0;
                }
            }
        }
    }
    (units, shadow)
}

/// Ambient occlusion: pixels lower than their neighbourhood are darker.
fn ambient_occlusion(r: &Raster) -> Vec<f64> {
    let mean = box_mean(&r.z, r.w, r.h, 5);
    r.z.iter().zip(&mean).map(|(&z, &m)| 1.0 - 0.45 * ((z - m) / 0.012).clamp(0.0, 1.0)).collect()
}

fn vignette(x: usize, y: usize, w: usize, h: usize, strength: f64) -> f64 {
    let dx = (x as f64 - (w as f64 - 1.0) / 2.0) / (w as f64 / 2.0);
    let dy = (y as f64 - (h as f64 - 1.0) / 2.0) / (h as f64 / 2.0);
    1.0 - strength * (dx * dx + dy * dy) / 2.0
}

fn texture(layout: &Layout, surf: u16, m: &Material, x: usize, y: usize) -> f64 {
    let n = fbm(layout.texture_seed ^ (surf as u64) << 8, x as f64 / 23.0, y as f64 / 23.0);
    1.0 + m.texture * (2.0 * n - 1.0)
}

fn render_ir(layout: &Layout, r: &Raster, shadow: &[bool], ao: &[f64], rng: &mut Rng) -> IrImage {
    let (w, h) = (r.w, r.h);
    let gain = rng.range(0.95, 1.15);
    let z_ref = layout.bin.z_floor;
    let noise_seed = rng.next_u64();
    let mut data = vec![0u16; w * h];
    data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let mut rng = Rng::row(noise_seed, y);
        for (x, out) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let m = layout.material(r.surf[i]);
            let view = norm3([-r.a[x], -r.b[y], 1.0]);
            let cos = dot3(r.normal[i], view).max(0.0);
            let falloff = (z_ref / r.z[i]).powi(2);
            let spec = m.spec * 0.6 * cos.powi(40);
            let mut v = 235.0 * gain * (m.ir * (0.12 + 0.88 * cos) * texture(layout, r.surf[i], &m, x, y) + spec);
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

fn render_rgb(layout: &Layout, r: &Raster, ao: &[f64], rng: &mut Rng) -> image::RgbImage {
    let (w, h) = (r.w, r.h);
    let light = norm3([rng.range(-0.4, 0.4), rng.range(-0.5, 0.2), 1.0]);
    let exposure = rng.range(0.9, 1.1);
    let tint = [rng.range(0.96, 1.04), 1.0, rng.range(0.94, 1.04)];
    let dirt_seed = rng.next_u64();
    let noise_seed = rng.next_u64();
    let mut buf = vec![0u8; w * h * 3];
    buf.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        let mut rng = Rng::row(noise_seed, y);
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let i = y * w + x;
            let surf = r.surf[i];
            let m = layout.material(surf);
            let n = r.normal[i];
            let view = norm3([-r.a[x], -r.b[y], 1.0]);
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

// ---------------------------------------------------------------------------------------
// Labels
// ---------------------------------------------------------------------------------------

/// Read access to the processor's per-pixel angle sets.
struct AngleSets<'a> {
    gt: &'a GroundTruth,
    bits: &'a [u64],
    w: i64,
    h: i64,
}

impl AngleSets<'_> {
    fn has(&self, i: usize, j: usize) -> bool {
        self.bits[i * self.gt.words_per_pixel + j / 64] >> (j % 64) & 1 == 1
    }

    /// Whether `(x, y)` is inside the image and positive at every angle index of `cone`.
    fn good(&self, x: i64, y: i64, cone: &[usize]) -> bool {
        if x < 0 || y < 0 || x >= self.w || y >= self.h {
            return false;
        }
        let i = (y * self.w + x) as usize;
        self.gt.mask[i] && cone.iter().all(|&j| self.has(i, j))
    }

    /// The longest circular run of positive angle indices at pixel `i`: `(start, length)`.
    fn dominant_run(&self, i: usize) -> (usize, usize) {
        let n = self.gt.angles.len();
        let Some(gap) = (0..n).find(|&j| !self.has(i, j)) else { return (0, n) };
        let (mut best, mut cur_start, mut cur) = ((0, 0), 0, 0);
        for k in 1..=n {
            let j = (gap + k) % n;
            if self.has(i, j) {
                if cur == 0 {
                    cur_start = j;
                }
                cur += 1;
                if cur > best.1 {
                    best = (cur_start, cur);
                }
            } else {
                cur = 0;
            }
        }
        best
    }
}

/// A rectangle in a seed pixel's frame: extents `[u−, u+, v−, v+]` along the closing axis
/// `u = (cos θ, sin θ)` and the jaw axis `v = (−sin θ, cos θ)`.
#[derive(Debug, Clone, Copy)]
struct Frame {
    sx: f64,
    sy: f64,
    c: f64,
    s: f64,
}

impl Frame {
    /// Integer pixels whose centre lies strictly within the extents grown by `margin`: with
    /// `margin` ½ these are the pixels whose cells the rectangle covers (exactly so when it
    /// is axis-aligned), i.e. where a point inside it rounds to.
    fn pixels(&self, ext: [f64; 4], margin: f64) -> Vec<(i64, i64)> {
        let [u0, u1, v0, v1] = ext.map(|e| e + margin);
        let r = u0.max(u1).hypot(v0.max(v1)).ceil() as i64 + 1;
        let (cx, cy) = (self.sx.round() as i64, self.sy.round() as i64);
        let mut out = Vec::new();
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                let (dx, dy) = (x as f64 - self.sx, y as f64 - self.sy);
                let du = dx * self.c + dy * self.s;
                let dv = -dx * self.s + dy * self.c;
                if du > -u0 && du < u1 && dv > -v0 && dv < v1 {
                    out.push((x, y));
                }
            }
        }
        out
    }
}

/// Half-width of the orientation cone a positive label promises (SPEC §5: ±π/12).
const CONE: f64 = PI / 12.0;

/// How strict a positive label is.
#[derive(Debug, Clone, Copy)]
struct PosRule {
    /// Every pixel under the rectangle (see [`Frame::pixels`] with `margin`) is positive at
    /// every processor angle within `core` + one step of θ (`core` 0: "positive at θ").
    core: f64,
    /// Growth of the rectangle when deciding which pixels are under it (½ would be exactly
    /// the pixels whose cells it touches; a little less ignores slivers of a tilted edge).
    margin: f64,
    /// Smallest closing-axis (short) and jaw-axis (long) edge, pixels.
    min_u: f64,
    min_v: f64,
    /// The centre must be positive (by `pose_positive`) at θ + k·`centre_step`, |k| ≤ 2.
    centre_step: f64,
    /// Smallest fraction of (pixel inside, processor angle within ±π/12) pairs positive.
    min_truth: f64,
}

const POS_RULE: PosRule =
    PosRule { core: 0.0, margin: 0.4, min_u: 3.0, min_v: 4.0, centre_step: PI / 24.0, min_truth: 0.8 };

/// The fraction of (pixel, processor angle within ±π/12 of `theta`) pairs inside `rect`
/// that are positive: how true the training rule of SPEC §5 is of this label.
fn label_truth(sets: &AngleSets, rect: &RotatedRect, theta: f64) -> f64 {
    let gt = sets.gt;
    let cone: Vec<usize> = (0..gt.angles.len()).filter(|&j| angle_diff(gt.angles[j], theta) <= CONE).collect();
    let (mut good, mut all) = (0usize, 0usize);
    for (x, y) in rect_pixels(rect, 0.0, gt.width, gt.height) {
        let i = (y * gt.width + x) as usize;
        all += cone.len();
        good += cone.iter().filter(|&&j| gt.mask[i] && sets.has(i, j)).count();
    }
    if all == 0 { 0.0 } else { good as f64 / all as f64 }
}

fn positive_labels(
    sets: &AngleSets,
    clean: &DepthImage,
    gtp: &GtParams,
    rng: &mut Rng,
    target: usize,
    rule: PosRule,
) -> Vec<Label> {
    let gt = sets.gt;
    let (w, h) = (gt.width, gt.height);
    let n = gt.angles.len();
    let step = gtp.angle_step;
    let cone_of = |theta: f64| -> Vec<usize> {
        (0..n).filter(|&j| angle_diff(gt.angles[j], theta) <= rule.core + step + 1e-9).collect()
    };
    let need = ((2.0 * (rule.core + step)) / step).floor() as usize + 1;
    let mut cands: Vec<(f64, usize, usize, usize)> = Vec::new();
    for (i, _) in gt.mask.iter().enumerate().filter(|(_, m)| **m) {
        let (start, len) = sets.dominant_run(i);
        if len >= need && len < n {
            cands.push((len as f64 + 6.0 * rng.f64(), i, start, len));
        }
    }
    cands.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));

    let mut out: Vec<Label> = Vec::new();
    let mut centres: Vec<[f64; 2]> = Vec::new();
    for &(_, i, start, len) in cands.iter().take(2000) {
        if out.len() >= target {
            break;
        }
        let (sx, sy) = ((i % w as usize) as f64, (i / w as usize) as f64);
        if centres.iter().any(|c| (c[0] - sx).hypot(c[1] - sy) < 15.0) || out.iter().any(|l| l.rect.contains(sx, sy)) {
            continue;
        }
        let run = (0..len).map(|k| gt.angles[(start + k) % n]);
        let Some(theta) = circular_mean(run) else { continue };
        let cone = cone_of(theta);
        let z = clean.metres(sx as u32, sy as u32).unwrap_or(0.7);
        let (_, wp, _) = gtp.plate_sizes(z);
        let vmax = (1.2 * wp).floor();
        let umax = (0.7 * wp).floor();
        let frame = Frame { sx, sy, c: theta.cos(), s: theta.sin() };
        let start = [0.5; 4];
        if !frame.pixels(start, rule.margin).iter().all(|&(x, y)| sets.good(x, y, &cone)) {
            continue;
        }
        // Grow greedily, side by side in each phase; a ragged band edge can stop one side
        // early, so try jaw-axis first, closing-axis first and alternating, keep the largest.
        let grow = |phases: &[&[usize]]| {
            let mut ext = start;
            for phase in phases {
                let mut frozen = [false; 4];
                loop {
                    let mut grew = false;
                    for &side in phase.iter() {
                        if frozen[side] {
                            continue;
                        }
                        let mut e = ext;
                        e[side] += 1.0;
                        let fits = e[2] + e[3] <= vmax && e[0] + e[1] <= umax;
                        // Only the pixels the step adds need testing.
                        let old = frame.pixels(ext, rule.margin);
                        let ok = fits
                            && frame
                                .pixels(e, rule.margin)
                                .iter()
                                .filter(|p| !old.contains(p))
                                .all(|&(x, y)| sets.good(x, y, &cone));
                        if ok {
                            ext = e;
                            grew = true;
                        } else {
                            frozen[side] = true;
                        }
                    }
                    if !grew {
                        break;
                    }
                }
            }
            let (lu, lv) = (ext[0] + ext[1], ext[2] + ext[3]);
            if lu >= lv {
                // The jaw-axis edge must be strictly the longest: trim the closing-axis sides.
                let cut = (lu - (lv - 1.0)) / 2.0;
                ext[0] -= cut;
                ext[1] -= cut;
            }
            ext
        };
        let area = |e: &[f64; 4]| (e[0] + e[1]) * (e[2] + e[3]);
        let ext = [grow(&[&[2, 3, 0, 1]]), grow(&[&[2, 3], &[0, 1]]), grow(&[&[0, 1], &[2, 3]])]
            .into_iter()
            .filter(|e| e[0] + e[1] >= rule.min_u && e[2] + e[3] >= rule.min_v && e[2] + e[3] > e[0] + e[1])
            .fold(None, |best: Option<[f64; 4]>, e| match best {
                Some(b) if area(&b) >= area(&e) => Some(b),
                _ => Some(e),
            });
        let Some(ext) = ext else { continue };
        let (lu, lv) = (ext[0] + ext[1], ext[2] + ext[3]);
        let du = (ext[1] - ext[0]) / 2.0;
        let dv = (ext[3] - ext[2]) / 2.0;
        let cx = sx + du * frame.c - dv * frame.s;
        let cy = sy + du * frame.s + dv * frame.c;
        let rect = RotatedRect::from_center(cx, cy, lv, lu, theta + PI / 2.0);
        let Ok(label) = labels::validate(LabelClass::Positive, rect.points, w, h) else {
            continue;
        };
        let orient = label.rect.grasp_orientation();
        let (px, py) = (cx.round().max(0.0) as u32, cy.round().max(0.0) as u32);
        let centre_ok =
            (-2..=2).all(|k| ground_truth::pose_positive(clean, gtp, px, py, orient + k as f64 * rule.centre_step));
        if !centre_ok {
            continue;
        }
        if label_truth(sets, &label.rect, orient) < rule.min_truth {
            continue;
        }
        centres.push([cx, cy]);
        out.push(label);
    }
    out
}

/// Where negative labels are sampled (thesis 3.4: trivial and challenging cases).
#[derive(Debug, Clone, Copy, PartialEq)]
enum NegKind {
    Floor,
    Bin,
    PartTop,
    NearPositive,
    PartEdge,
}

/// Dilates a mask by a `(2r+1)²` square.
fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            tmp[y * w + x] = mask[y * w + a..=y * w + b].iter().any(|&m| m);
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (a..=b).any(|yy| tmp[yy * w + x]);
        }
    }
    out
}

/// Integer pixels within `margin` of a rectangle (their centres).
fn rect_pixels(rect: &RotatedRect, margin: f64, w: u32, h: u32) -> Vec<(u32, u32)> {
    let c = rect.center();
    let ang = rect.angle();
    let (hw, hh) = (rect.width() / 2.0 + margin, rect.height() / 2.0 + margin);
    let (x0, y0, x1, y1) = rect.bounds();
    let xa = (x0 - margin).floor().max(0.0) as u32;
    let ya = (y0 - margin).floor().max(0.0) as u32;
    let xb = ((x1 + margin).ceil().max(0.0) as u32).min(w - 1);
    let yb = ((y1 + margin).ceil().max(0.0) as u32).min(h - 1);
    let (co, si) = (ang.cos(), ang.sin());
    let mut out = Vec::new();
    for y in ya..=yb {
        for x in xa..=xb {
            let (dx, dy) = (x as f64 - c[0], y as f64 - c[1]);
            let (lx, ly) = (dx * co + dy * si, -dx * si + dy * co);
            if lx.abs() <= hw && ly.abs() <= hh {
                out.push((x, y));
            }
        }
    }
    out
}

fn negative_labels(
    r: &Raster,
    gt: &GroundTruth,
    edges: &[bool],
    positives: &[Label],
    rng: &mut Rng,
    target: usize,
) -> Vec<Label> {
    let (w, h) = (r.w, r.h);
    let blocked = dilate(&gt.mask, w, h, 2);
    let near_part = dilate(&r.surf.iter().map(|&s| s >= PART0).collect::<Vec<_>>(), w, h, 3);
    let flat = |i: usize| !edges[i];
    let mut pools: Vec<(NegKind, Vec<usize>)> = vec![
        (NegKind::Floor, (0..w * h).filter(|&i| r.surf[i] == FLOOR && !near_part[i]).collect()),
        (NegKind::Bin, (0..w * h).filter(|&i| matches!(r.surf[i], WALL | RIM | TABLE)).collect()),
        (NegKind::PartTop, (0..w * h).filter(|&i| r.surf[i] >= PART0 && flat(i) && !blocked[i]).collect()),
        (NegKind::PartEdge, (0..w * h).filter(|&i| edges[i] && near_part[i] && !blocked[i]).collect()),
    ];
    if !positives.is_empty() {
        pools.push((NegKind::NearPositive, Vec::new()));
    }
    pools.retain(|(k, v)| *k == NegKind::NearPositive || !v.is_empty());
    // Challenging cases come up twice as often as trivial ones.
    let weight = |k: NegKind| match k {
        NegKind::Floor | NegKind::Bin => 1,
        NegKind::PartTop | NegKind::PartEdge | NegKind::NearPositive => 2,
    };
    let schedule: Vec<NegKind> = pools.iter().flat_map(|(k, _)| std::iter::repeat_n(*k, weight(*k))).collect();
    if schedule.is_empty() {
        return Vec::new();
    }
    let mut out: Vec<Label> = Vec::new();
    let mut slot = rng.int(0, schedule.len() - 1);
    let mut failures = 0;
    while out.len() < target && failures < 12 * target.max(1) {
        let kind = schedule[slot % schedule.len()];
        slot += 1;
        let mut placed = false;
        for _ in 0..40 {
            let (rw, rh) = (rng.range(15.0, 40.0), rng.range(15.0, 40.0));
            let angle = rng.range(0.0, PI);
            let (cx, cy) = if kind == NegKind::NearPositive {
                let l = &positives[rng.int(0, positives.len() - 1)];
                let c = l.rect.center();
                let dir = rng.range(0.0, 2.0 * PI);
                let (dx, dy) = (dir.cos(), dir.sin());
                // Half extents of both rectangles along the offset direction.
                let extent = |width: f64, height: f64, a: f64| {
                    (width / 2.0 * (a - dir).cos()).abs() + (height / 2.0 * (a - dir).sin()).abs()
                };
                let d = extent(l.rect.width(), l.rect.height(), l.rect.angle())
                    + extent(rw, rh, angle)
                    + rng.range(1.0, 6.0);
                (c[0] + d * dx, c[1] + d * dy)
            } else {
                let pool = &pools.iter().find(|(k, _)| *k == kind).expect("kind from pools").1;
                let i = pool[rng.int(0, pool.len() - 1)];
                ((i % w) as f64 + rng.range(-0.5, 0.5), (i / w) as f64 + rng.range(-0.5, 0.5))
            };
            let rect = RotatedRect::from_center(cx, cy, rw, rh, angle);
            let (x0, y0, x1, y1) = rect.bounds();
            if x0 < 0.5 || y0 < 0.5 || x1 > w as f64 - 1.5 || y1 > h as f64 - 1.5 {
                continue;
            }
            if out.iter().any(|o| quads_overlap(&o.rect.points, &rect.points)) {
                continue;
            }
            if rect_pixels(&rect, 0.75, w as u32, h as u32).iter().any(|&(x, y)| blocked[y as usize * w + x as usize]) {
                continue;
            }
            if let Ok(label) = labels::validate(LabelClass::Negative, rect.points, w as u32, h as u32) {
                out.push(label);
                placed = true;
                break;
            }
        }
        if !placed {
            failures += 1;
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// Public entry points
// ---------------------------------------------------------------------------------------

/// Renders the scene of `seed` (a pure function of `seed` and `params`; see the module docs).
///
/// Positive labels are computed from the noise-free depth by the ground-truth processor
/// (SPEC §3) with `params.gripper`, `params.fx` and the default angle step; negatives avoid
/// its graspable mask (SPEC §4–§5). Typically 8–20 positives and about as many negatives.
///
/// # Panics
/// If the image is smaller than 64×64, `fx` or `depth_scale` is not positive and finite,
/// or the gripper is invalid ([`Gripper::validate`]).
pub fn render(seed: u64, params: &SynthParams) -> SynthScene {
    assert!(params.width >= 64 && params.height >= 64, "synthetic scenes need at least 64×64 pixels");
    assert!(params.fx.is_finite() && params.fx > 0.0, "fx must be positive");
    assert!(params.depth_scale.is_finite() && params.depth_scale > 0.0, "depth_scale must be positive");
    let mut root = Rng::new(seed ^ 0x6772_6173_706C_6162); // "grasplab"
    let mut layout_rng = root.fork();
    let mut depth_rng = root.fork();
    let mut ir_rng = root.fork();
    let mut rgb_rng = root.fork();
    let mut label_rng = root.fork();

    let layout = sample_layout(&mut layout_rng, params);
    let raster = raycast(&layout, params);
    let (w, h) = (params.width, params.height);
    let scale = params.depth_scale;
    let clean_depth = DepthImage::new(w, h, raster.z.iter().map(|&z| to_units(z, scale)).collect(), scale);
    let (units, shadow) = sensor_depth(&raster, params, &mut depth_rng);
    let depth = DepthImage::new(w, h, units, scale);
    let ao = ambient_occlusion(&raster);
    let ir = render_ir(&layout, &raster, &shadow, &ao, &mut ir_rng);
    let rgb = render_rgb(&layout, &raster, &ao, &mut rgb_rng);

    let gtp = GtParams { gripper: params.gripper, fx: params.fx, angle_step: DEFAULT_ANGLE_STEP };
    let gt = ground_truth::compute(&clean_depth, &gtp, true).expect("valid ground-truth parameters");
    let sets =
        AngleSets { gt: &gt, bits: gt.angle_bits.as_deref().expect("computed with angles"), w: w as i64, h: h as i64 };
    let target = label_rng.int(8, 20);
    let mut labels = positive_labels(&sets, &clean_depth, &gtp, &mut label_rng, target, POS_RULE);
    let edges = edge_map(&raster);
    let n_neg = (labels.len() + label_rng.int(0, 2)).clamp(8, 22);
    let negatives = negative_labels(&raster, &gt, &edges, &labels, &mut label_rng, n_neg);
    labels.extend(negatives);

    SynthScene { depth, clean_depth, ir, rgb, labels, fx: params.fx, depth_scale: scale, seed }
}

/// The seed of scene `index` (0-based) of a [`generate`] run with `seed`.
pub fn scene_seed(seed: u64, index: usize) -> u64 {
    let mut s = seed ^ (index as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
    splitmix64(&mut s)
}

fn io_err(e: imaging::ImagingError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Writes a scene into `dir` as `{name}.depth.png` (16-bit units), `{name}.depth-clean.png`,
/// `{name}.ir.png` (8-bit grey), `{name}.rgb.png`, `{name}.labels.json` (the thesis's JSON,
/// SPEC §4) and `{name}.json` (`depth_scale`, `fx`, `seed`, `generator`).
pub fn write_scene(dir: &Path, name: &str, scene: &SynthScene) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join(format!("{name}.depth.png")), scene.depth.to_png16().map_err(io_err)?)?;
    std::fs::write(dir.join(format!("{name}.depth-clean.png")), scene.clean_depth.to_png16().map_err(io_err)?)?;
    let ir = imaging::png_gray8(scene.ir.width, scene.ir.height, scene.ir.to_gray8()).map_err(io_err)?;
    std::fs::write(dir.join(format!("{name}.ir.png")), ir)?;
    std::fs::write(dir.join(format!("{name}.rgb.png")), imaging::png_rgb8(scene.rgb.clone()).map_err(io_err)?)?;
    std::fs::write(dir.join(format!("{name}.labels.json")), labels::to_thesis_json(&scene.labels))?;
    let meta = serde_json::json!({
        "depth_scale": scene.depth_scale,
        "fx": scene.fx,
        "seed": scene.seed,
        "generator": GENERATOR,
    });
    std::fs::write(dir.join(format!("{name}.json")), serde_json::to_string_pretty(&meta)?)?;
    Ok(())
}

/// Renders and writes `scenes` scenes named `scene-0001`, `scene-0002`, …; scene `i`
/// (0-based) uses [`scene_seed`]`(seed, i)`. Returns the names in order.
/// `on_scene` sees each scene once it is written (e.g. to report progress).
pub fn generate(
    dir: &Path,
    scenes: usize,
    seed: u64,
    params: &SynthParams,
    mut on_scene: impl FnMut(&str, &SynthScene),
) -> std::io::Result<Vec<String>> {
    let mut names = Vec::with_capacity(scenes);
    for i in 0..scenes {
        let name = format!("scene-{:04}", i + 1);
        let scene = render(scene_seed(seed, i), params);
        write_scene(dir, &name, &scene)?;
        on_scene(&name, &scene);
        names.push(name);
    }
    Ok(names)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SynthParams {
        SynthParams { width: 320, height: 240, parts: (6, 12), ..SynthParams::default() }
    }

    #[test]
    fn rng_is_fixed() {
        let mut r = Rng::new(1);
        let a: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        let mut r = Rng::new(1);
        let b: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        assert_eq!(a, b);
        let mut r = Rng::new(7);
        for _ in 0..1000 {
            let v = r.int(3, 5);
            assert!((3..=5).contains(&v));
            let f = r.f64();
            assert!((0.0..1.0).contains(&f));
        }
    }

    #[test]
    fn box_hit_from_above() {
        let b = Cuboid { x: 0.0, y: 0.0, c: 1.0, s: 0.0, hl: 0.02, hw: 0.01, h0: 0.0, h1: 0.02, part: 0 };
        let (z, n) = b.hit(0.0, 0.0, 0.7).unwrap();
        assert!((z - 0.68).abs() < 1e-12 && n[2] == 1.0);
        assert!(b.hit(0.1, 0.0, 0.7).is_none());
        // A box off the axis shows the camera its near side: the ray reaching its edge
        // x = 0.1 at Z = 0.69 enters through that side, whose normal points back at −x.
        let side = Cuboid { x: 0.12, ..b };
        let (z, n) = side.hit(0.1 / 0.69, 0.0, 0.7).unwrap();
        assert!((z - 0.69).abs() < 1e-9 && n[0] < -0.99, "{z} {n:?}");
        // The same ray misses the box on the axis side of the camera.
        assert!(Cuboid { x: -0.12, ..b }.hit(0.1 / 0.69, 0.0, 0.7).is_none());
    }

    #[test]
    fn quads_overlap_sat() {
        let a = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]];
        let b = [[1.0, 0.5], [3.0, 0.5], [3.0, 2.0], [1.0, 2.0]];
        let c = [[2.0, 0.0], [3.0, 0.0], [3.0, 1.0], [2.0, 1.0]];
        assert!(quads_overlap(&a, &b));
        assert!(!quads_overlap(&a, &c));
    }

    #[test]
    fn scenes_are_deterministic_and_labels_truthful() {
        let p = small();
        let s = render(42, &p);
        assert_eq!(s, render(42, &p), "same seed, same scene");
        assert_ne!(s.depth, render(43, &p).depth);
        check_scene(&s, &p, true);
    }

    fn check_scene(s: &SynthScene, p: &SynthParams, need_positives: bool) {
        let (w, h) = (p.width, p.height);
        for (name, (iw, ih)) in [
            ("depth", (s.depth.width, s.depth.height)),
            ("clean", (s.clean_depth.width, s.clean_depth.height)),
            ("ir", (s.ir.width, s.ir.height)),
            ("rgb", s.rgb.dimensions()),
        ] {
            assert_eq!((iw, ih), (w, h), "{name} size");
        }
        assert_eq!(s.ir.bits, 8);
        let missing = s.depth.units.iter().filter(|&&u| u == 0).count();
        assert!(missing > 0 && missing < (w * h / 8) as usize, "missing readings {missing}");
        assert!(s.clean_depth.units.iter().all(|&u| u != 0));

        let gtp = GtParams { gripper: p.gripper, fx: p.fx, angle_step: DEFAULT_ANGLE_STEP };
        let gt = ground_truth::compute(&s.clean_depth, &gtp, true).unwrap();
        let pos: Vec<&Label> = s.labels.iter().filter(|l| l.class == LabelClass::Positive).collect();
        let neg: Vec<&Label> = s.labels.iter().filter(|l| l.class == LabelClass::Negative).collect();
        assert!(
            !neg.is_empty() && (!need_positives || !pos.is_empty()),
            "{} positives, {} negatives",
            pos.len(),
            neg.len()
        );
        for l in &s.labels {
            labels::validate(l.class, l.rect.points, w, h).unwrap();
        }
        for l in &pos {
            let c = l.rect.center();
            let (x, y) = (c[0].round() as u32, c[1].round() as u32);
            let o = l.rect.grasp_orientation();
            for k in -2..=2 {
                let t = o + k as f64 * PI / 24.0;
                assert!(ground_truth::pose_positive(&s.clean_depth, &gtp, x, y, t), "label {l:?} at {t}");
            }
            let sets = AngleSets { gt: &gt, bits: gt.angle_bits.as_deref().unwrap(), w: w as i64, h: h as i64 };
            assert!(label_truth(&sets, &l.rect, o) >= POS_RULE.min_truth, "{l:?}");
            // The grasp direction is perpendicular to the strictly longest edge.
            assert!((l.rect.width() - l.rect.height()).abs() >= 0.99);
            // Every pixel inside is positive at the label's orientation.
            for (px, py) in rect_pixels(&l.rect, 0.0, w, h) {
                let angles = gt.positive_angles(px, py);
                assert!(angles.iter().any(|&a| angle_diff(a, o) <= PI / 12.0), "({px},{py}) in {l:?}");
            }
        }
        for l in &neg {
            for (px, py) in rect_pixels(&l.rect, 0.5, w, h) {
                assert!(!gt.mask[(py * w + px) as usize], "graspable ({px},{py}) in negative {l:?}");
            }
        }
    }

    #[test]
    fn full_size_scene_and_files() {
        let p = SynthParams::default();
        let s = render(7, &p);
        check_scene(&s, &p, true);
        let dir = tempfile::tempdir().unwrap();
        let names = generate(dir.path(), 2, 5, &small(), |_, _| {}).unwrap();
        assert_eq!(names, vec!["scene-0001", "scene-0002"]);
        for suffix in ["depth.png", "depth-clean.png", "ir.png", "rgb.png", "labels.json", "json"] {
            assert!(dir.path().join(format!("scene-0001.{suffix}")).is_file(), "{suffix}");
        }
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("scene-0002.json")).unwrap()).unwrap();
        assert_eq!(meta["seed"], scene_seed(5, 1));
        assert_eq!(meta["generator"], GENERATOR);
        let bytes = std::fs::read(dir.path().join("scene-0001.depth.png")).unwrap();
        let d = imaging::decode_depth(&bytes, 0.001, imaging::Limits::default()).unwrap();
        assert_eq!(d, render(scene_seed(5, 0), &small()).depth);
        let text = std::fs::read_to_string(dir.path().join("scene-0001.labels.json")).unwrap();
        assert!(!labels::from_thesis_json(&text).unwrap().is_empty());
    }

    #[test]
    fn odd_parameters_do_not_panic() {
        let tiny = SynthParams { width: 64, height: 64, ..SynthParams::default() };
        let s = render(1, &tiny);
        assert_eq!(s.depth.units.len(), 64 * 64);
        let empty = SynthParams { parts: (0, 0), depth_scale: 0.0001, ..small() };
        let s = render(2, &empty);
        assert!(s.labels.iter().all(|l| l.class == LabelClass::Negative) && !s.labels.is_empty());
        assert!(s.clean_depth.units.iter().all(|&u| u > 5000), "0.1 mm units");
    }

    /// The label invariants over many seeds (slow: run with `--ignored`).
    #[test]
    #[ignore]
    fn many_seeds_hold_the_invariants() {
        let mut counts = Vec::new();
        for (p, seeds) in [(small(), 100..130u64), (SynthParams::default(), 200..210)] {
            for seed in seeds {
                let s = render(seed, &p);
                check_scene(&s, &p, false);
                let pos = s.labels.iter().filter(|l| l.class == LabelClass::Positive).count();
                counts.push((p.width, pos, s.labels.len() - pos));
            }
        }
        eprintln!("(width, positives, negatives): {counts:?}");
    }
}
