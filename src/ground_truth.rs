//! The ground-truth processor: which pixels admit a positive grasp (SPEC §3, thesis
//! Algorithm 3.1 with eq. 3.7).
//!
//! # Definition
//! For a centre pixel `p` with a reading `z`, sizes `Dp = fx·d/z`, `Wp = fx·w/z`,
//! `Tp = max(1, fx·t/z)` and plates `k ∈ {−1, +1}` made of the integer pixels `q` with
//! `|(q−p)·u − k·Dp/2| ≤ Tp/2` and `|(q−p)·v| ≤ Wp/2`, the pose at angle θ is positive iff
//! every plate pixel is inside the image and every plate pixel with a reading is at least
//! `z + ε` deep. A pixel is graspable iff some `θ_j = j·s` is positive.
//!
//! # Algorithm (same result, far less work)
//! A plain implementation tests ~100 plate pixels for each of 99 angles at each pixel.
//! This one exploits three facts:
//! 1. Plate footprints depend only on the centre's depth value, so they are built once per
//!    distinct depth unit (and angle) as row spans `[x0, x1]`, with exact endpoints.
//! 2. "Every pixel of a span is free" is "the span's minimum is ≥ the threshold", answered
//!    in O(1) by a per-row sparse table (range-minimum query) over depth units where no
//!    reading counts as +∞. The threshold is the smallest unit `t` with `t·scale ≥ z + ε`,
//!    found with the very same floating-point comparison as the definition.
//! 3. A pose can only be positive if some pixel within the plates' reach is free, so a
//!    square max filter rejects most pixels (flat floors, object tops) before any angle.
//!
//! Rows are processed in parallel with rayon.

use std::f64::consts::PI;
use std::sync::OnceLock;

use rayon::prelude::*;

use crate::camera::Camera;
use crate::gripper::Gripper;
use crate::imaging::DepthImage;

/// The default angle step `s = 1/(10π)` rad, as in the thesis (99 angles).
pub const DEFAULT_ANGLE_STEP: f64 = 1.0 / (10.0 * PI);

/// The most angles the processor accepts (a step of 0.05°).
pub const MAX_ANGLES: usize = 3600;

/// Parameters of the ground-truth processor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// The gripper whose plates are tested.
    pub gripper: Gripper,
    /// The camera (its `depth_scale` is ignored: the depth image carries its own scale).
    pub fx: f64,
    /// The angle step `s` in radians.
    pub angle_step: f64,
    /// What a plate pixel without a reading counts as: [`Holes::Free`] is SPEC §3.
    pub holes: Holes,
}

/// What a plate pixel without a depth reading counts as.
///
/// SPEC §3 counts it as free space, right for labelling clean depth, where a missing reading
/// is beyond the sensor's range. On sensor depth a dark or shiny part's surface can drop out
/// too, and a plate would land on it: inference may count such pixels as blocked instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Holes {
    /// No reading is free space (SPEC §3).
    #[default]
    Free,
    /// No reading may be anything: it blocks a plate.
    Unknown,
}

impl Holes {
    /// The policy of a request's `holes` value.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "free" => Some(Self::Free),
            "unknown" => Some(Self::Unknown),
            _ => None,
        }
    }

    /// The unit a pixel without a reading stands for in the free-space test (`≥ threshold`).
    fn hole_unit(self) -> u32 {
        match self {
            Self::Free => u32::MAX,
            Self::Unknown => 0,
        }
    }
}

impl Default for Params {
    fn default() -> Self {
        Self {
            gripper: Gripper::default(),
            fx: Camera::default().fx,
            angle_step: DEFAULT_ANGLE_STEP,
            holes: Holes::default(),
        }
    }
}

/// Invalid processor parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GroundTruthError {
    /// The angle step is not positive or gives too many angles.
    #[error("angle step must be a positive number of radians giving at most {MAX_ANGLES} angles, got {0}")]
    AngleStep(f64),
    /// fx is not positive and finite.
    #[error("fx must be a positive finite number of pixels, got {0}")]
    Fx(f64),
    /// The depth scale is not positive and finite.
    #[error("depth scale must be a positive finite number of metres per unit, got {0}")]
    DepthScale(f64),
    /// A gripper length is invalid.
    #[error(transparent)]
    Gripper(#[from] crate::gripper::GripperError),
}

impl Params {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), GroundTruthError> {
        self.gripper.validate()?;
        if !self.fx.is_finite() || self.fx <= 0.0 {
            return Err(GroundTruthError::Fx(self.fx));
        }
        let n = PI / self.angle_step;
        if !self.angle_step.is_finite() || self.angle_step <= 0.0 || n.is_nan() || n > MAX_ANGLES as f64 {
            return Err(GroundTruthError::AngleStep(self.angle_step));
        }
        Ok(())
    }

    /// The angles `θ_j = j·s` for `j = 0 … ceil(π/s)−1` (SPEC §3).
    pub fn angles(&self) -> Vec<f64> {
        let n = (PI / self.angle_step).ceil() as usize;
        (0..n).map(|j| j as f64 * self.angle_step).collect()
    }

    /// Plate sizes in pixels `(Dp, Wp, Tp)` for a centre at depth `z` metres (SPEC §3).
    pub fn plate_sizes(&self, z: f64) -> (f64, f64, f64) {
        let g = &self.gripper;
        (self.fx * g.plate_distance / z, self.fx * g.plate_width / z, (self.fx * g.plate_thickness / z).max(1.0))
    }
}

/// Whether offset `(dx, dy)` from the centre belongs to plate `k` (SPEC §3), evaluated
/// exactly as the definition reads.
#[inline]
fn in_plate(dx: i32, dy: i32, c: f64, s: f64, k: f64, sizes: (f64, f64, f64)) -> bool {
    let (dp, wp, tp) = sizes;
    let (dx, dy) = (dx as f64, dy as f64);
    let along_u = dx * c + dy * s;
    let along_v = -dx * s + dy * c;
    (along_u - k * dp / 2.0).abs() <= tp / 2.0 && along_v.abs() <= wp / 2.0
}

/// A bound on `|dx|` and `|dy|` of any plate pixel for these sizes (with a margin for rounding).
fn reach(sizes: (f64, f64, f64)) -> i32 {
    let (dp, wp, tp) = sizes;
    (((dp + tp) / 2.0).hypot(wp / 2.0)).ceil() as i32 + 1
}

/// One horizontal run of plate pixels, as offsets from the centre.
#[derive(Debug, Clone, Copy)]
struct Span {
    dy: i16,
    x0: i16,
    x1: i16,
}

/// Both plates of one angle at one depth.
#[derive(Debug, Clone, Copy, Default)]
struct Footprint {
    /// Range into [`Footprints::spans`].
    start: u32,
    end: u32,
    /// Tight bounds of the plate pixels (attained by real pixels), for the inside-image test.
    min_dx: i16,
    max_dx: i16,
    min_dy: i16,
    max_dy: i16,
    /// One pixel of each plate (a span's middle), tested before any span: most poses fail
    /// right there.
    probes: [(i16, i16); 2],
    /// Both plates are non-empty, so the probes are plate pixels.
    has_probes: bool,
}

/// The footprints of every angle for one depth value.
struct Footprints {
    spans: Vec<Span>,
    per_angle: Vec<Footprint>,
}

/// Interval of real `x` with `|a·x + b| ≤ h`: `None` if empty, infinite bounds if `a ≈ 0`.
fn slab(a: f64, b: f64, h: f64) -> Option<(f64, f64)> {
    if a.abs() < 1e-12 {
        return (b.abs() <= h).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (p, q) = ((-h - b) / a, (h - b) / a);
    Some((p.min(q), p.max(q)))
}

impl Footprints {
    fn build(params: &Params, angles: &[(f64, f64)], z: f64) -> Self {
        Self::with_sizes(angles, params.plate_sizes(z))
    }

    /// The footprints of plates of sizes `(Dp, Wp, Tp)` in pixels.
    fn with_sizes(angles: &[(f64, f64)], sizes: (f64, f64, f64)) -> Self {
        let (dp, wp, tp) = sizes;
        let r = reach(sizes);
        let mut spans = Vec::new();
        let mut per_angle = Vec::with_capacity(angles.len());
        for &(c, s) in angles {
            let start = spans.len();
            let mut plates: [Vec<Span>; 2] = [Vec::new(), Vec::new()];
            for (plate, k) in plates.iter_mut().zip([-1.0f64, 1.0]) {
                let inside = |dx: i32, dy: i32| dx.abs() <= r && in_plate(dx, dy, c, s, k, sizes);
                // Only the rows the plate's rectangle can reach (with a pixel of margin).
                let cy = k * dp / 2.0 * s;
                let ext = tp / 2.0 * s.abs() + wp / 2.0 * c.abs();
                let (y0, y1) = (((cy - ext).floor() as i32 - 1).max(-r), ((cy + ext).ceil() as i32 + 1).min(r));
                for dy in y0..=y1 {
                    let fy = dy as f64;
                    // Real interval from both slabs, then exact integer endpoints by the predicate.
                    let iv = slab(c, fy * s - k * dp / 2.0, tp / 2.0)
                        .zip(slab(-s, fy * c, wp / 2.0))
                        .map(|((a0, a1), (b0, b1))| (a0.max(b0).max(-r as f64), a1.min(b1).min(r as f64)));
                    let Some((lo, hi)) = iv else { continue };
                    if lo > hi + 2.0 {
                        continue;
                    }
                    let (mut a, mut b) = (lo.ceil() as i32, hi.floor() as i32);
                    if a > b {
                        // Empty in real arithmetic; rounding may still admit a neighbour.
                        match [b, a].into_iter().find(|&x| inside(x, dy)) {
                            Some(x) => (a, b) = (x, x),
                            None => continue,
                        }
                    }
                    while a <= b && !inside(a, dy) {
                        a += 1;
                    }
                    while b >= a && !inside(b, dy) {
                        b -= 1;
                    }
                    if a > b {
                        continue;
                    }
                    while inside(a - 1, dy) {
                        a -= 1;
                    }
                    while inside(b + 1, dy) {
                        b += 1;
                    }
                    plate.push(Span { dy: dy as i16, x0: a as i16, x1: b as i16 });
                }
                // Rows nearest the plate centre first: they are the likeliest to fail early.
                plate.sort_by(|p, q| ((p.dy as f64 - cy).abs()).total_cmp(&(q.dy as f64 - cy).abs()));
            }
            let probe = |p: &Vec<Span>| p.first().map_or((0, 0), |sp| ((sp.x0 + sp.x1) / 2, sp.dy));
            let probes = [probe(&plates[0]), probe(&plates[1])];
            let has_probes = !plates[0].is_empty() && !plates[1].is_empty();
            // Alternate the plates so that a blocked plate on either side is found at once.
            let [minus, plus] = plates;
            let longest = minus.len().max(plus.len());
            for i in 0..longest {
                spans.extend(minus.get(i).copied());
                spans.extend(plus.get(i).copied());
            }
            let mut f = Footprint {
                start: start as u32,
                end: spans.len() as u32,
                min_dx: i16::MAX,
                max_dx: i16::MIN,
                min_dy: i16::MAX,
                max_dy: i16::MIN,
                probes,
                has_probes,
            };
            for sp in &spans[start..] {
                f.min_dx = f.min_dx.min(sp.x0);
                f.max_dx = f.max_dx.max(sp.x1);
                f.min_dy = f.min_dy.min(sp.dy);
                f.max_dy = f.max_dy.max(sp.dy);
            }
            per_angle.push(f);
        }
        Footprints { spans, per_angle }
    }
}

/// Per-row range-minimum over depth units, with "no reading" as +∞ (free space).
struct RowMin {
    width: usize,
    levels: Vec<Vec<u32>>,
}

impl RowMin {
    /// Builds the levels needed for spans up to `max_span` pixels long.
    fn new(base: Vec<u32>, width: usize, max_span: usize) -> Self {
        let mut levels = vec![base];
        let mut len = 1;
        while len * 2 <= width.min(max_span) {
            let prev = levels.last().expect("level 0 exists");
            let mut next = vec![u32::MAX; prev.len()];
            next.par_chunks_mut(width).zip(prev.par_chunks(width)).for_each(|(n, p)| {
                for x in 0..=width - 2 * len {
                    n[x] = p[x].min(p[x + len]);
                }
            });
            levels.push(next);
            len *= 2;
        }
        Self { width, levels }
    }

    /// The minimum of row `y` over columns `x0..=x1` (`x0 ≤ x1`, both inside the row).
    #[inline]
    fn min(&self, y: usize, x0: usize, x1: usize) -> u32 {
        let len = x1 - x0 + 1;
        let k = (usize::BITS - 1 - len.leading_zeros()) as usize;
        let row = &self.levels[k][y * self.width..];
        row[x0].min(row[x1 + 1 - (1 << k)])
    }
}

/// Sliding maximum with radius `r` along each row (`stride` 1) or column.
fn sliding_max(src: &[u32], width: usize, height: usize, r: usize, horizontal: bool) -> Vec<u32> {
    let mut out = vec![0u32; src.len()];
    let (lines, len) = if horizontal { (height, width) } else { (width, height) };
    let idx = move |line: usize, i: usize| if horizontal { line * width + i } else { i * width + line };
    let results: Vec<Vec<u32>> = (0..lines)
        .into_par_iter()
        .map(|line| {
            // Monotone deque of indices with decreasing values.
            let mut dq = std::collections::VecDeque::with_capacity(2 * r + 2);
            let mut res = vec![0u32; len];
            let mut next = 0;
            for (i, out) in res.iter_mut().enumerate() {
                let hi = (i + r).min(len - 1);
                while next <= hi {
                    let v = src[idx(line, next)];
                    while dq.back().is_some_and(|&j| src[idx(line, j)] <= v) {
                        dq.pop_back();
                    }
                    dq.push_back(next);
                    next += 1;
                }
                while dq.front().is_some_and(|&j| j + r < i) {
                    dq.pop_front();
                }
                *out = dq.front().map_or(0, |&j| src[idx(line, j)]);
            }
            res
        })
        .collect();
    for (line, res) in results.into_iter().enumerate() {
        for (i, v) in res.into_iter().enumerate() {
            out[idx(line, i)] = v;
        }
    }
    out
}

/// The smallest depth unit `t` with `t·scale ≥ z + ε`, by the definition's own comparison.
fn threshold(z: f64, epsilon: f64, scale: f64) -> u32 {
    let need = z + epsilon;
    let free = |t: u64| (t as f64) * scale >= need;
    let mut t = (need / scale).ceil().max(0.0) as u64;
    while t > 0 && free(t - 1) {
        t -= 1;
    }
    while !free(t) {
        t += 1;
    }
    t.min(u32::MAX as u64) as u32
}

/// Consecutive candidate depth units whose plates differ by less than [`BUCKET_PX`].
struct Bucket {
    /// Index of its first unit in the sorted unit list.
    first: usize,
    /// Units in it.
    count: usize,
    /// Its nearest and farthest unit (as unit values, to be scaled).
    near: f64,
    far: f64,
}

impl Bucket {
    fn len(&self) -> usize {
        self.count
    }
}

/// How far (pixels) plate sizes may differ within a bucket: small, so that few poses fall
/// between its inner and outer footprints.
const BUCKET_PX: f64 = 1.0;
/// The most units in one bucket.
const BUCKET_UNITS: usize = 64;

/// Groups sorted `units` into buckets (see `compute`).
fn buckets(params: &Params, units: &[u16], scale: f64) -> Vec<Bucket> {
    let mut out: Vec<Bucket> = Vec::new();
    let mut start = 0;
    while start < units.len() {
        let (d0, w0, t0) = params.plate_sizes(units[start] as f64 * scale);
        let mut end = start + 1;
        while end < units.len() && end - start < BUCKET_UNITS {
            let (d, w, t) = params.plate_sizes(units[end] as f64 * scale);
            if d0 - d > BUCKET_PX || w0 - w > BUCKET_PX || t0 - t > BUCKET_PX {
                break;
            }
            end += 1;
        }
        out.push(Bucket { first: start, count: end - start, near: units[start] as f64, far: units[end - 1] as f64 });
        start = end;
    }
    out
}

/// The footprints a bucket's pixels are tested with.
enum BucketFootprints {
    /// The one unit's own.
    Exact(Footprints),
    /// Inside every exact footprint of the bucket, and containing each.
    Bounds {
        /// Inside every exact footprint.
        inner: Footprints,
        /// Containing every exact footprint.
        outer: Footprints,
    },
}

/// A margin in pixels that absorbs rounding in the conservative footprints.
const SAFE_PX: f64 = 1e-6;

/// Plate sizes whose footprint lies inside the footprint of every depth between the sizes
/// `near` (largest) and `far` (smallest): the plate offset at the middle, the thickness less
/// half the spread of offsets (each plate is a slab `|a − k·Dp/2| ≤ Tp/2`, convex in `Dp`),
/// the smallest width.
fn inner_sizes(near: (f64, f64, f64), far: (f64, f64, f64)) -> (f64, f64, f64) {
    let spread = (near.0 - far.0) / 2.0;
    ((near.0 + far.0) / 2.0, far.1 - SAFE_PX, (far.2 - spread - SAFE_PX).max(0.0))
}

/// Plate sizes whose footprint contains the footprint of every depth between `near` and `far`.
fn outer_sizes(near: (f64, f64, f64), far: (f64, f64, f64)) -> (f64, f64, f64) {
    let spread = (near.0 - far.0) / 2.0;
    ((near.0 + far.0) / 2.0, near.1 + SAFE_PX, near.2 + spread + SAFE_PX)
}

/// The processor's result for one depth image.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The angles tested, `θ_j = j·s`.
    pub angles: Vec<f64>,
    /// Row-major: whether each pixel is graspable.
    pub mask: Vec<bool>,
    /// With [`compute`]'s `with_angles`: for each pixel, a bit per angle (`words_per_pixel`
    /// little-endian u64 words, bit `j` of the set for `θ_j`) marking the positive poses.
    pub angle_bits: Option<Vec<u64>>,
    /// u64 words per pixel in `angle_bits`.
    pub words_per_pixel: usize,
}

impl GroundTruth {
    /// Number of graspable pixels.
    pub fn count(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }

    /// The 8-bit mask image: 255 where graspable.
    pub fn mask_u8(&self) -> Vec<u8> {
        self.mask.iter().map(|&m| if m { 255 } else { 0 }).collect()
    }

    /// The positive angles at `(x, y)` (needs `with_angles`; otherwise empty).
    pub fn positive_angles(&self, x: u32, y: u32) -> Vec<f64> {
        let Some(bits) = &self.angle_bits else { return Vec::new() };
        let i = (y as usize * self.width as usize + x as usize) * self.words_per_pixel;
        let words = &bits[i..i + self.words_per_pixel];
        (0..self.angles.len()).filter(|&j| words[j / 64] >> (j % 64) & 1 == 1).map(|j| self.angles[j]).collect()
    }

    /// The angle bits packed as bytes, `[H, W, ceil(n/8)]`, bit `j % 8` (little) of byte
    /// `j / 8` for `θ_j` — what `numpy.unpackbits(a, axis=2, bitorder="little")` reads.
    pub fn packed_angle_bytes(&self) -> Option<Vec<u8>> {
        let bits = self.angle_bits.as_ref()?;
        let nb = self.angles.len().div_ceil(8);
        let mut out = Vec::with_capacity(self.mask.len() * nb);
        for px in bits.chunks(self.words_per_pixel) {
            let bytes: Vec<u8> = px.iter().flat_map(|w| w.to_le_bytes()).collect();
            out.extend_from_slice(&bytes[..nb]);
        }
        Some(out)
    }
}

/// Whether the single pose `(x, y, θ)` is positive (SPEC §3), for any θ (not only the grid).
///
/// Builds the one footprint it needs, so it suits spot checks (labels, evaluation), not
/// whole images: use [`compute`] for those.
pub fn pose_positive(depth: &DepthImage, params: &Params, x: u32, y: u32, theta: f64) -> bool {
    pose_positive_within(depth, params, x, y, theta, 0)
}

/// [`pose_positive`] with the centre's depth taken as the farthest reading within `margin`
/// pixels of it (a disc): the plates must clear every surface a centre that far off could be
/// on. A stereo sensor spreads a raised surface a few pixels beyond its edge; a centre on
/// such a spread reading is not on the part, and with a margin it is not positive.
/// `margin` 0 is SPEC §3 exactly.
pub fn pose_positive_within(depth: &DepthImage, params: &Params, x: u32, y: u32, theta: f64, margin: u32) -> bool {
    if x >= depth.width || y >= depth.height {
        return false;
    }
    let (w, h) = (depth.width as i32, depth.height as i32);
    let u = depth.units[(y * depth.width + x) as usize];
    if u == 0 {
        return false;
    }
    let z = u as f64 * depth.scale;
    let m = margin as i32;
    let mut far = u;
    for dy in -m..=m {
        for dx in -m..=m {
            let (qx, qy) = (x as i32 + dx, y as i32 + dy);
            if dx * dx + dy * dy <= m * m && qx >= 0 && qy >= 0 && qx < w && qy < h {
                far = far.max(depth.units[(qy * w + qx) as usize]);
            }
        }
    }
    let t = threshold(far as f64 * depth.scale, params.gripper.epsilon, depth.scale);
    let fp = Footprints::build(params, &[(theta.cos(), theta.sin())], z);
    let (xi, yi) = (x as i32, y as i32);
    fp.spans.iter().all(|sp| {
        let (yy, x0, x1) = (yi + sp.dy as i32, xi + sp.x0 as i32, xi + sp.x1 as i32);
        if yy < 0 || yy >= h || x0 < 0 || x1 >= w {
            return false;
        }
        let row = &depth.units[(yy * w) as usize..];
        let hole = params.holes.hole_unit();
        row[x0 as usize..=x1 as usize].iter().all(|&q| if q == 0 { hole >= t } else { q as u32 >= t })
    })
}

/// What the exact check says of one pose on a depth image (SPEC §9): whether it is positive
/// under the params' hole policy, and how much of its plates has no reading.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PlateCheck {
    /// Positive: the centre has a reading, every plate pixel is inside the image and every
    /// plate pixel is free (holes as the policy says).
    pub clear: bool,
    /// Share of the plate pixels (inside the image) without a reading, 0 to 1; `None` where
    /// the centre has no reading, so the plates cannot be sized.
    pub holes: Option<f64>,
}

/// The exact check of the pose `(x, y, θ)`, `x`, `y` rounded to the nearest pixel.
pub fn check_pose(depth: &DepthImage, params: &Params, x: f64, y: f64, theta: f64) -> PlateCheck {
    let (xi, yi) = (x.round(), y.round());
    if xi < 0.0 || yi < 0.0 || xi >= depth.width as f64 || yi >= depth.height as f64 {
        return PlateCheck { clear: false, holes: None };
    }
    let (xi, yi) = (xi as u32, yi as u32);
    let clear = pose_positive(depth, params, xi, yi, theta);
    let u = depth.units[(yi * depth.width + xi) as usize];
    if u == 0 {
        return PlateCheck { clear, holes: None };
    }
    let fp = Footprints::build(params, &[(theta.cos(), theta.sin())], u as f64 * depth.scale);
    let (w, h) = (depth.width as i32, depth.height as i32);
    let (mut n, mut holes) = (0usize, 0usize);
    for sp in &fp.spans {
        let yy = yi as i32 + sp.dy as i32;
        if yy < 0 || yy >= h {
            continue;
        }
        for xx in (xi as i32 + sp.x0 as i32).max(0)..=(xi as i32 + sp.x1 as i32).min(w - 1) {
            n += 1;
            holes += usize::from(depth.units[(yy * w + xx) as usize] == 0);
        }
    }
    PlateCheck { clear, holes: Some(if n == 0 { 0.0 } else { holes as f64 / n as f64 }) }
}

/// Connected regions (8-neighbours) of a mask: a region index per pixel (`u32::MAX` outside)
/// and the number of regions. On the processor's mask, a region is one graspable part (SPEC §9).
pub fn regions(mask: &[bool], width: usize) -> (Vec<u32>, usize) {
    let mut label = vec![u32::MAX; mask.len()];
    let height = mask.len() / width.max(1);
    let mut n = 0u32;
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || label[start] != u32::MAX {
            continue;
        }
        label[start] = n;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % width) as i64, (i / width) as i64);
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (qx, qy) = (x + dx, y + dy);
                if qx < 0 || qy < 0 || qx >= width as i64 || qy >= height as i64 {
                    continue;
                }
                let q = qy as usize * width + qx as usize;
                if mask[q] && label[q] == u32::MAX {
                    label[q] = n;
                    stack.push(q);
                }
            }
        }
        n += 1;
    }
    (label, n as usize)
}

/// The tolerance of "truly graspable" (SPEC §9): within 2 px and 10° of a positive pose. The
/// quality measures use it, and so do the training poses classed by exact geometry.
pub const GRASPABLE_WITHIN_PX: f64 = 2.0;
/// See [`GRASPABLE_WITHIN_PX`].
pub const GRASPABLE_WITHIN_DEG: f64 = 10.0;

/// Whether the pose `(x, y, θ)` in image pixels is positive under SPEC §3 on `depth` at some
/// pixel within `px` pixels and some angle within `deg` degrees (1° steps).
pub fn graspable_near(depth: &DepthImage, params: &Params, gx: f64, gy: f64, gtheta: f64, px: f64, deg: f64) -> bool {
    positive_near(depth, params, gx, gy, gtheta, px, deg).is_some()
}

/// The first pixel within `px` pixels of `(x, y)` (row by row) where some angle within `deg`
/// degrees of `θ` (1° steps) is positive under SPEC §3 on `depth`, if any.
pub fn positive_near(
    depth: &DepthImage,
    params: &Params,
    gx: f64,
    gy: f64,
    gtheta: f64,
    px: f64,
    deg: f64,
) -> Option<(u32, u32)> {
    let r = px.ceil() as i64;
    let (cx, cy) = (gx.round() as i64, gy.round() as i64);
    let steps = deg.floor() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (cx + dx, cy + dy);
            let near = ((x as f64 - gx).powi(2) + (y as f64 - gy).powi(2)).sqrt() <= px;
            if !near || x < 0 || y < 0 || x >= depth.width as i64 || y >= depth.height as i64 {
                continue;
            }
            for k in -steps..=steps {
                let theta = gtheta + (k as f64).to_radians();
                if pose_positive(depth, params, x as u32, y as u32, theta) {
                    return Some((x as u32, y as u32));
                }
            }
        }
    }
    None
}

/// Runs the processor (SPEC §3). With `with_angles` it also records every positive angle of
/// every pixel; without, it stops at a pixel's first positive angle.
pub fn compute(depth: &DepthImage, params: &Params, with_angles: bool) -> Result<GroundTruth, GroundTruthError> {
    params.validate()?;
    if !depth.scale.is_finite() || depth.scale <= 0.0 {
        return Err(GroundTruthError::DepthScale(depth.scale));
    }
    let (w, h) = (depth.width as usize, depth.height as usize);
    let scale = depth.scale;
    let eps = params.gripper.epsilon;
    let angles = params.angles();
    let trig: Vec<(f64, f64)> = angles.iter().map(|t| (t.cos(), t.sin())).collect();
    let words = angles.len().div_ceil(64);
    let mut result = GroundTruth {
        width: depth.width,
        height: depth.height,
        angles,
        mask: vec![false; w * h],
        angle_bits: with_angles.then(|| vec![0u64; w * h * words]),
        words_per_pixel: words,
    };
    let Some(min_unit) = depth.units.iter().copied().filter(|&u| u != 0).min() else {
        return Ok(result);
    };

    // Thresholds per distinct unit, and the pruning max filter with the widest reach.
    let mut thresh = vec![0u32; 65536];
    let mut seen = vec![false; 65536];
    for &u in &depth.units {
        if u != 0 && !seen[u as usize] {
            seen[u as usize] = true;
            thresh[u as usize] = threshold(u as f64 * scale, eps, scale);
        }
    }
    // Free-space units: no reading is +∞ (counts as free, SPEC §3) or 0 (blocks), by policy.
    let hole = params.holes.hole_unit();
    let free_units: Vec<u32> = depth.units.iter().map(|&u| if u == 0 { hole } else { u as u32 }).collect();
    // Pruning: a positive pose has a plate whose every pixel is free. A plate at least
    // 2√2 px in both directions (3 here, for rounding) contains a whole 2×2 block of pixels,
    // so some 2×2 block within reach must be free: its minimum ≥ the threshold. Blocks, not
    // single pixels, so that scattered missing readings do not defeat the test.
    let mut block_min = vec![0u32; w * h];
    block_min.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        if y + 1 >= h {
            return;
        }
        let (a, b) = (&free_units[y * w..(y + 1) * w], &free_units[(y + 1) * w..(y + 2) * w]);
        for x in 0..w.saturating_sub(1) {
            row[x] = a[x].min(a[x + 1]).min(b[x]).min(b[x + 1]);
        }
    });
    let r = reach(params.plate_sizes(min_unit as f64 * scale)) as usize;
    let reach_max = sliding_max(&sliding_max(&block_min, w, h, r, true), w, h, r, false);
    // Depths whose plates are too thin for the block argument are never pruned.
    // (At default sizes that is beyond 0.84 m at fx 475.)
    let mut narrow = vec![false; 65536];
    for u in (1..=u16::MAX).filter(|&u| seen[u as usize]) {
        let (_, wp, tp) = params.plate_sizes(u as f64 * scale);
        narrow[u as usize] = wp.min(tp) < 3.0;
    }
    let candidate = |i: usize| {
        let u = depth.units[i] as usize;
        u != 0 && (narrow[u] || reach_max[i] >= thresh[u])
    };

    // Footprints for the depth values of candidate pixels only. Neighbouring depth units
    // (0.1 mm ones above all) have plates that differ by a fraction of a pixel: they share a
    // bucket with two conservative footprints, `inner` (in every exact footprint of the bucket)
    // and `outer` (containing each). A pose blocked on `inner` is negative, one free on `outer`
    // positive; only the rare pose in between needs its unit's exact footprint, built on first
    // use. So the mask is exactly the definition's while far fewer footprints are built.
    let mut needed = vec![false; 65536];
    for i in 0..w * h {
        if candidate(i) {
            needed[depth.units[i] as usize] = true;
        }
    }
    let units: Vec<u16> = (1..=u16::MAX).filter(|&u| needed[u as usize]).collect();
    let buckets = buckets(params, &units, scale);
    // A single-unit bucket has its unit's exact footprints; the others their conservative pair.
    let shared: Vec<BucketFootprints> = buckets
        .par_iter()
        .map(|b| {
            if b.len() == 1 {
                BucketFootprints::Exact(Footprints::build(params, &trig, b.near * scale))
            } else {
                let (lo, hi) = (params.plate_sizes(b.near * scale), params.plate_sizes(b.far * scale));
                BucketFootprints::Bounds {
                    inner: Footprints::with_sizes(&trig, inner_sizes(lo, hi)),
                    outer: Footprints::with_sizes(&trig, outer_sizes(lo, hi)),
                }
            }
        })
        .collect();
    // In a bucket of several units, a unit's exact footprint of one angle, built on demand.
    let lazy: Vec<OnceLock<Vec<OnceLock<Footprints>>>> = units.iter().map(|_| OnceLock::new()).collect();
    let mut index = vec![u32::MAX; 65536];
    let mut bucket_of = vec![u32::MAX; 65536];
    for (k, b) in buckets.iter().enumerate() {
        for (i, &u) in units.iter().enumerate().skip(b.first).take(b.len()) {
            index[u as usize] = i as u32;
            bucket_of[u as usize] = k as u32;
        }
    }
    // One angle's exact footprint of unit `u` (its `per_angle[0]`).
    let exact_angle = |u: u16, j: usize| -> &Footprints {
        let i = index[u as usize] as usize;
        let angles = lazy[i].get_or_init(|| (0..trig.len()).map(|_| OnceLock::new()).collect());
        angles[j].get_or_init(|| Footprints::build(params, &trig[j..=j], u as f64 * scale))
    };

    // The longest span any footprint can have: the widest plates are the outer ones of the
    // nearest bucket (or the nearest unit's own).
    let widest = buckets.first().map_or(1, |b| {
        let lo = params.plate_sizes(b.near * scale);
        let sizes = outer_sizes(lo, lo);
        (sizes.0 + sizes.2).hypot(sizes.1).ceil() as usize + 4
    });
    let rmq = RowMin::new(free_units, w, widest);
    // Level 0 of the table is the free-space image itself.
    let free_units = &rmq.levels[0];
    let n_angles = result.angles.len();
    // Whether every pixel of one footprint of one angle lies inside the image and is free.
    let fits = |f: &Footprint, spans: &[Span], xi: i32, yi: i32, t: u32| -> bool {
        if f.start != f.end
            && (xi + (f.min_dx as i32) < 0
                || xi + (f.max_dx as i32) >= w as i32
                || yi + (f.min_dy as i32) < 0
                || yi + (f.max_dy as i32) >= h as i32)
        {
            return false;
        }
        if f.has_probes
            && f.probes
                .iter()
                .any(|&(dx, dy)| free_units[((yi + dy as i32) as usize) * w + (xi + dx as i32) as usize] < t)
        {
            return false;
        }
        spans[f.start as usize..f.end as usize].iter().all(|sp| {
            let yy = (yi + sp.dy as i32) as usize;
            rmq.min(yy, (xi + sp.x0 as i32) as usize, (xi + sp.x1 as i32) as usize) >= t
        })
    };
    let eval_row = |y: usize, mask_row: &mut [bool], mut bits_row: Option<&mut [u64]>| {
        for x in 0..w {
            let i = y * w + x;
            let u = depth.units[i];
            if !candidate(i) {
                continue;
            }
            let t = thresh[u as usize];
            let (xi, yi) = (x as i32, y as i32);
            let bucket = &shared[bucket_of[u as usize] as usize];
            for j in 0..n_angles {
                let ok = match bucket {
                    BucketFootprints::Exact(fp) => fits(&fp.per_angle[j], &fp.spans, xi, yi, t),
                    BucketFootprints::Bounds { inner, outer } => {
                        if !fits(&inner.per_angle[j], &inner.spans, xi, yi, t) {
                            false
                        } else if fits(&outer.per_angle[j], &outer.spans, xi, yi, t) {
                            true
                        } else {
                            let fp = exact_angle(u, j);
                            fits(&fp.per_angle[0], &fp.spans, xi, yi, t)
                        }
                    }
                };
                if ok {
                    mask_row[x] = true;
                    match bits_row.as_deref_mut() {
                        Some(b) => b[x * words + j / 64] |= 1 << (j % 64),
                        None => break,
                    }
                }
            }
        }
    };
    match result.angle_bits.as_mut() {
        Some(bits) => result
            .mask
            .par_chunks_mut(w)
            .zip(bits.par_chunks_mut(w * words))
            .enumerate()
            .for_each(|(y, (m, b))| eval_row(y, m, Some(b))),
        None => result.mask.par_chunks_mut(w).enumerate().for_each(|(y, m)| eval_row(y, m, None)),
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_step_gives_99_angles() {
        assert_eq!(Params::default().angles().len(), 99);
        let p = Params { angle_step: PI / 4.0, ..Params::default() };
        assert_eq!(p.angles().len(), 4);
        assert!(Params { angle_step: 0.0, ..Params::default() }.validate().is_err());
        assert!(Params { angle_step: f64::NAN, ..Params::default() }.validate().is_err());
    }

    #[test]
    fn threshold_matches_the_comparison() {
        for &(z, s) in &[(0.5, 0.001), (0.7, 0.0001), (0.123, 0.000125), (1.0, 0.001)] {
            let t = threshold(z, 0.01, s);
            assert!(t as f64 * s >= z + 0.01);
            assert!(((t - 1) as f64) * s < z + 0.01);
        }
    }

    #[test]
    fn footprint_spans_equal_the_predicate() {
        let p = Params::default();
        let trig: Vec<(f64, f64)> = p.angles().iter().map(|t| (t.cos(), t.sin())).collect();
        for z in [0.3, 0.55, 0.8] {
            let f = Footprints::build(&p, &trig, z);
            let sizes = p.plate_sizes(z);
            let r = reach(sizes);
            for (j, &(c, s)) in trig.iter().enumerate() {
                let mut want: Vec<(i32, i32)> = Vec::new();
                for dy in -r - 2..=r + 2 {
                    for dx in -r - 2..=r + 2 {
                        if in_plate(dx, dy, c, s, -1.0, sizes) || in_plate(dx, dy, c, s, 1.0, sizes) {
                            want.push((dx, dy));
                        }
                    }
                }
                let fa = f.per_angle[j];
                let mut got: Vec<(i32, i32)> = f.spans[fa.start as usize..fa.end as usize]
                    .iter()
                    .flat_map(|sp| (sp.x0..=sp.x1).map(move |x| (x as i32, sp.dy as i32)))
                    .collect();
                got.sort_unstable();
                got.dedup();
                want.sort_unstable();
                assert_eq!(got, want, "z={z} angle {j}");
            }
        }
    }
}
