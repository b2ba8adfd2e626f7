//! Positive labels: rectangles grown from the ground truth's best seeds, kept only where
//! the training poses SPEC §5 derives from them are really positive.

use std::f64::consts::PI;

use super::geom::rect_pixels;
use crate::geometry::{RotatedRect, angle_diff, circular_mean};
use crate::ground_truth::{self, GroundTruth, Params as GtParams};
use crate::imaging::DepthImage;
use crate::labels::{self, Label, LabelClass};
use crate::rng::Xoshiro256;

/// Read access to the processor's per-pixel angle sets.
pub(super) struct AngleSets<'a> {
    /// The processor's result.
    pub(super) gt: &'a GroundTruth,
    /// Its angle bits (`gt.angle_bits`).
    pub(super) bits: &'a [u64],
    /// Image width.
    pub(super) w: i64,
    /// Image height.
    pub(super) h: i64,
}

impl AngleSets<'_> {
    /// Whether pixel `i` is positive at angle index `j`.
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
pub(super) struct PosRule {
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
    pub(super) min_truth: f64,
}

/// The rule the scenes' positive labels follow (see the module docs of [`super`]).
pub(super) const POS_RULE: PosRule =
    PosRule { core: 0.0, margin: 0.4, min_u: 3.0, min_v: 4.0, centre_step: PI / 24.0, min_truth: 0.8 };

/// The fraction of (pixel, processor angle within ±π/12 of `theta`) pairs inside `rect`
/// that are positive: how true the training rule of SPEC §5 is of this label.
pub(super) fn label_truth(sets: &AngleSets, rect: &RotatedRect, theta: f64) -> f64 {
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

/// Greedy growth of a rectangle around a seed pixel, within the plate-size limits, over the
/// pixels good at `cone`.
struct Growth<'a> {
    frame: Frame,
    sets: &'a AngleSets<'a>,
    cone: &'a [usize],
    /// As [`PosRule`]'s `margin`.
    margin: f64,
    /// Largest closing-axis and jaw-axis edge, pixels.
    umax: f64,
    vmax: f64,
}

impl Growth<'_> {
    /// Grows `start` side by side in each phase (sides indexed as the extents), each side
    /// until its next step would leave the good pixels or the limits; then trims the
    /// closing-axis sides so that the jaw-axis edge is strictly the longest.
    fn grow(&self, start: [f64; 4], phases: &[&[usize]]) -> [f64; 4] {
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
                    let fits = e[2] + e[3] <= self.vmax && e[0] + e[1] <= self.umax;
                    // Only the pixels the step adds need testing.
                    let old = self.frame.pixels(ext, self.margin);
                    let ok = fits
                        && self
                            .frame
                            .pixels(e, self.margin)
                            .iter()
                            .filter(|p| !old.contains(p))
                            .all(|&(x, y)| self.sets.good(x, y, self.cone));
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
    }
}

/// Up to `target` positive labels grown from the graspable seed pixels (the longest runs
/// of positive angles first, ties broken at random), each kept only if it meets `rule`.
pub(super) fn positive_labels(
    sets: &AngleSets,
    clean: &DepthImage,
    gtp: &GtParams,
    rng: &mut Xoshiro256,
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
            cands.push((len as f64 + 6.0 * rng.unit(), i, start, len));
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
        let growth = Growth { frame, sets, cone: &cone, margin: rule.margin, umax, vmax };
        let area = |e: &[f64; 4]| (e[0] + e[1]) * (e[2] + e[3]);
        let ext = [
            growth.grow(start, &[&[2, 3, 0, 1]]),
            growth.grow(start, &[&[2, 3], &[0, 1]]),
            growth.grow(start, &[&[0, 1], &[2, 3]]),
        ]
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
