//! Exact-geometry pose classes on a noise-free depth (SPEC §3, §5, §9): the training labels of
//! synthetic scenes and the poses the classifier's balanced accuracy is measured on.
//!
//! A pose `(x, y, θ)` in image pixels is **positive** iff some integer pixel within
//! [`Tolerance::px`] (Euclidean) of `(x, y)` and some angle `θ_j` of SPEC §3's grid within
//! [`Tolerance::deg`] of θ (mod π) make a positive pose under SPEC §3 on the noise-free depth.
//! The default tolerance is the evaluation's (`GRASPABLE_WITHIN_PX` / `GRASPABLE_WITHIN_DEG`,
//! 2 px / 10°), so training classes a pose as the quality measures judge it. Unlike
//! `ground_truth::graspable_near` (which tries θ ± 1° steps one pose at a time), the angles are
//! §3's own grid, read from one run of the processor with every angle: a pose costs a few
//! bit tests, not hundreds of footprints, which is what makes classing every training pose
//! affordable. The two differ only where a pixel's positive angles form a window narrower than
//! the grid step (1.8°).

use std::f64::consts::PI;

use crate::geometry::{GraspPose, angle_diff};
use crate::ground_truth::{self, GRASPABLE_WITHIN_DEG, GRASPABLE_WITHIN_PX, GroundTruthError, Params};
use crate::imaging::DepthImage;
use crate::rng::Rng;

/// Why exact labels could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ExactError {
    /// The ground-truth processor refused its parameters or the depth.
    #[error(transparent)]
    GroundTruth(#[from] GroundTruthError),
    /// The tolerance is negative or not finite.
    #[error("tolerance must be finite and ≥ 0, got {px} px / {deg}°")]
    Tolerance {
        /// Pixels.
        px: f64,
        /// Degrees.
        deg: f64,
    },
}

/// How near a SPEC §3 positive pose a pose must be to count as positive.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tolerance {
    /// Pixels (Euclidean, to integer pixel centres).
    pub px: f64,
    /// Degrees (mod 180°).
    pub deg: f64,
}

impl Default for Tolerance {
    /// The evaluation's tolerance (SPEC §9): 2 px / 10°.
    fn default() -> Self {
        Self { px: GRASPABLE_WITHIN_PX, deg: GRASPABLE_WITHIN_DEG }
    }
}

/// Hard negatives lie within this many pixels of a positive (SPEC §9's balanced accuracy).
pub const HARD_WITHIN_PX: f64 = 6.0;
/// Training hard negatives turn at most this far from the positive they are drawn beside.
pub const HARD_TURN_DEG: f64 = 30.0;
/// Draws tried per hard negative before giving up (a positive deep inside a wide graspable
/// region may have no negative pose near it).
const HARD_TRIES: usize = 12;

/// The exact classes of one noise-free depth image (module docs).
pub struct ExactLabels {
    width: u32,
    height: u32,
    angles: Vec<f64>,
    words: usize,
    bits: Vec<u64>,
    mask: Vec<bool>,
    /// Indices of the graspable pixels (positive at some θ_j), row-major.
    graspable: Vec<u32>,
    tolerance: Tolerance,
}

/// A pose drawn from exact geometry, with its class and how it was drawn.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Drawn {
    /// The pose in image pixels, its fields inline (`x`, `y`, `theta`).
    #[serde(flatten)]
    pub pose: GraspPose,
    /// Positive under [`ExactLabels::positive`].
    pub positive: bool,
    /// Drawn within [`HARD_WITHIN_PX`] of a positive pose (a hard negative when negative).
    pub hard: bool,
}

impl ExactLabels {
    /// Runs the processor with every angle on `clean` (SPEC §3).
    pub fn new(clean: &DepthImage, params: &Params, tolerance: Tolerance) -> Result<Self, ExactError> {
        if !(tolerance.px.is_finite() && tolerance.deg.is_finite() && tolerance.px >= 0.0 && tolerance.deg >= 0.0) {
            return Err(ExactError::Tolerance { px: tolerance.px, deg: tolerance.deg });
        }
        let truth = ground_truth::compute(clean, params, true)?;
        let graspable = (0..truth.mask.len() as u32).filter(|&i| truth.mask[i as usize]).collect();
        Ok(Self {
            width: truth.width,
            height: truth.height,
            words: truth.words_per_pixel,
            bits: truth.angle_bits.unwrap_or_default(),
            angles: truth.angles,
            mask: truth.mask,
            graspable,
            tolerance,
        })
    }

    /// The tolerance in use.
    pub fn tolerance(&self) -> Tolerance {
        self.tolerance
    }

    /// Number of graspable pixels (positive at some angle).
    pub fn graspable_pixels(&self) -> usize {
        self.graspable.len()
    }

    /// Whether SPEC §3's pose at pixel `(x, y)` and grid angle `θ_j` is positive.
    pub fn grid_positive(&self, x: u32, y: u32, j: usize) -> bool {
        if x >= self.width || y >= self.height || j >= self.angles.len() {
            return false;
        }
        let i = (y as usize * self.width as usize + x as usize) * self.words;
        self.bits[i + j / 64] >> (j % 64) & 1 == 1
    }

    /// The angle grid `θ_j` of SPEC §3.
    pub fn angles(&self) -> &[f64] {
        &self.angles
    }

    /// The grid angles within the tolerance of `theta`, as bits.
    fn window(&self, theta: f64) -> [u64; 64] {
        let limit = self.tolerance.deg.to_radians() + 1e-12;
        let mut w = [0u64; 64];
        for (j, &a) in self.angles.iter().enumerate() {
            if angle_diff(a, theta) <= limit {
                w[j / 64] |= 1 << (j % 64);
            }
        }
        w
    }

    /// The angle bits of each integer pixel within [`Tolerance::px`] of `(x, y)`: `None` for
    /// one outside the image or without a positive angle.
    fn near_bits(&self, x: f64, y: f64) -> impl Iterator<Item = Option<&[u64]>> + '_ {
        let (r, px) = (self.tolerance.px.ceil() as i64, self.tolerance.px);
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        (cy - r..=cy + r)
            .flat_map(move |qy| (cx - r..=cx + r).map(move |qx| (qx, qy)))
            .filter(move |&(qx, qy)| (qx as f64 - x).hypot(qy as f64 - y) <= px)
            .map(move |(qx, qy)| {
                if qx < 0 || qy < 0 || qx >= self.width as i64 || qy >= self.height as i64 {
                    return None;
                }
                let i = qy as usize * self.width as usize + qx as usize;
                self.mask[i].then(|| &self.bits[i * self.words..(i + 1) * self.words])
            })
    }

    /// The class of the pose `(x, y, θ)` in image pixels (module docs).
    pub fn positive(&self, x: f64, y: f64, theta: f64) -> bool {
        let window = self.window(theta);
        self.near_bits(x, y).flatten().any(|px| px.iter().zip(&window).any(|(a, b)| a & b != 0))
    }

    /// How robust the pose `(x, y, θ)` is: the share of the SPEC §3 poses within the tolerance
    /// of it (integer pixels within [`Tolerance::px`], grid angles within [`Tolerance::deg`])
    /// that are positive. 0 for a pose with no positive near it, so never above 0 where
    /// [`ExactLabels::positive`] is false; 1 where every small position and angle error a robot
    /// makes still grasps.
    pub fn robustness(&self, x: f64, y: f64, theta: f64) -> f64 {
        let window = self.window(theta);
        let per_pixel: u32 = window.iter().map(|w| w.count_ones()).sum();
        let (mut hit, mut all) = (0u32, 0u32);
        for bits in self.near_bits(x, y) {
            all += per_pixel;
            if let Some(px) = bits {
                hit += px.iter().zip(&window).map(|(a, b)| (a & b).count_ones()).sum::<u32>();
            }
        }
        if all == 0 { 0.0 } else { hit as f64 / all as f64 }
    }

    /// Whether a graspable pixel lies within `r` pixels of `(x, y)`.
    pub fn near_graspable(&self, x: f64, y: f64, r: f64) -> bool {
        let k = r.ceil() as i64;
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        (cy - k..=cy + k).any(|qy| {
            (cx - k..=cx + k).any(|qx| {
                qx >= 0
                    && qy >= 0
                    && qx < self.width as i64
                    && qy < self.height as i64
                    && (qx as f64 - x).hypot(qy as f64 - y) <= r
                    && self.mask[qy as usize * self.width as usize + qx as usize]
            })
        })
    }

    /// The graspable pixels inside the image rectangle `[x0, x1] × [y0, y1]` (row-major).
    pub fn graspable_in(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<u32> {
        let clamp = |v: f64, hi: u32| v.round().clamp(0.0, hi as f64 - 1.0) as u32;
        let (x0, x1) = (clamp(x0, self.width), clamp(x1, self.width));
        let (y0, y1) = (clamp(y0, self.height), clamp(y1, self.height));
        let mut out = Vec::new();
        for y in y0..=y1 {
            let row = y as usize * self.width as usize;
            out.extend((x0..=x1).filter(|&x| self.mask[row + x as usize]).map(|x| (row + x as usize) as u32));
        }
        out
    }

    /// A SPEC §3 positive pose at pixel index `i` (graspable), at one of its positive grid angles.
    fn positive_at(&self, i: u32, rng: &mut Rng) -> GraspPose {
        let px = &self.bits[i as usize * self.words..(i as usize + 1) * self.words];
        let n: u32 = px.iter().map(|w| w.count_ones()).sum();
        let mut k = rng.below(n.max(1) as usize) as u32;
        let mut j = 0;
        for (wi, &w) in px.iter().enumerate() {
            if k < w.count_ones() {
                let mut w = w;
                for _ in 0..k {
                    w &= w - 1;
                }
                j = wi * 64 + w.trailing_zeros() as usize;
                break;
            }
            k -= w.count_ones();
        }
        let (x, y) = (i % self.width, i / self.width);
        GraspPose::new(x as f64, y as f64, self.angles[j])
    }

    /// A SPEC §3 positive pose drawn uniformly over the graspable pixels among `pixels` (then
    /// over that pixel's positive angles); `None` when there are none.
    pub fn draw_positive(&self, pixels: &[u32], rng: &mut Rng) -> Option<GraspPose> {
        (!pixels.is_empty()).then(|| self.positive_at(pixels[rng.below(pixels.len())], rng))
    }

    /// A training hard negative beside the positive pose `p`: moved by up to
    /// [`HARD_WITHIN_PX`] and turned by up to [`HARD_TURN_DEG`], negative; `None` if
    /// [`HARD_TRIES`] draws found none. `inside` bounds where it may land.
    pub fn hard_negative_beside(
        &self,
        p: GraspPose,
        rng: &mut Rng,
        inside: impl Fn(f64, f64) -> bool,
    ) -> Option<GraspPose> {
        (0..HARD_TRIES).find_map(|_| {
            let (r, a) = (HARD_WITHIN_PX * rng.unit().sqrt(), rng.range(0.0, 2.0 * PI));
            let (x, y) = (p.x + r * a.cos(), p.y + r * a.sin());
            let theta = p.theta + rng.range(-HARD_TURN_DEG, HARD_TURN_DEG).to_radians();
            let q = GraspPose::new(x, y, theta);
            (self.in_image(x, y) && inside(x, y) && !self.positive(x, y, theta)).then_some(q)
        })
    }

    fn in_image(&self, x: f64, y: f64) -> bool {
        (0.0..=self.width as f64 - 1.0).contains(&x) && (0.0..=self.height as f64 - 1.0).contains(&y)
    }

    /// The poses of SPEC §9's classifier balanced accuracy: `positives` SPEC §3 positive poses
    /// (pixel and grid angle drawn uniformly over the graspable pixels), and `negatives`
    /// negative ones (under [`ExactLabels::positive`], so none within the tolerance of a
    /// positive), half of them within [`HARD_WITHIN_PX`] of a graspable pixel at a uniform
    /// angle, the rest uniform over the image. A scene without a graspable pixel gives no
    /// poses; draws are bounded, so a scene that is graspable nearly everywhere may give fewer
    /// negatives.
    pub fn balanced_poses(&self, positives: usize, negatives: usize, rng: &mut Rng) -> Vec<Drawn> {
        if self.graspable.is_empty() {
            return Vec::new();
        }
        let mut out = Vec::with_capacity(positives + negatives);
        for _ in 0..positives {
            let pose = self.positive_at(self.graspable[rng.below(self.graspable.len())], rng);
            out.push(Drawn { pose, positive: true, hard: true });
        }
        let hard = negatives / 2;
        for k in 0..negatives {
            let near = k < hard;
            let found = (0..HARD_TRIES * 8).find_map(|_| {
                let (x, y) = if near {
                    let i = self.graspable[rng.below(self.graspable.len())];
                    let (r, a) = (HARD_WITHIN_PX * rng.unit().sqrt(), rng.range(0.0, 2.0 * PI));
                    ((i % self.width) as f64 + r * a.cos(), (i / self.width) as f64 + r * a.sin())
                } else {
                    (rng.range(0.0, self.width as f64 - 1.0), rng.range(0.0, self.height as f64 - 1.0))
                };
                let theta = rng.range(0.0, PI);
                (self.in_image(x, y) && !self.positive(x, y, theta)).then(|| GraspPose::new(x, y, theta))
            });
            if let Some(pose) = found {
                let hard = near || self.near_graspable(pose.x, pose.y, HARD_WITHIN_PX);
                out.push(Drawn { pose, positive: false, hard });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ground_truth::pose_positive;

    /// A ridge 8 px wide at 0.67 m on a floor at 0.70 m: graspable across its width.
    fn ridge() -> DepthImage {
        let (w, h) = (80u32, 60u32);
        let mut units = vec![700u16; (w * h) as usize];
        for y in 0..h {
            for x in 34..42 {
                units[(y * w + x) as usize] = 670;
            }
        }
        DepthImage::new(w, h, units, 0.001)
    }

    #[test]
    fn balanced_poses_are_what_they_say() {
        let d = ridge();
        let params = Params::default();
        let labels = ExactLabels::new(&d, &params, Tolerance::default()).unwrap();
        assert!(labels.graspable_pixels() > 0);
        let drawn = labels.balanced_poses(50, 40, &mut Rng::new(3));
        let (pos, neg): (Vec<Drawn>, Vec<Drawn>) = drawn.iter().partition(|d| d.positive);
        assert_eq!((pos.len(), neg.len()), (50, 40));
        for p in &pos {
            assert!(pose_positive(&d, &params, p.pose.x as u32, p.pose.y as u32, p.pose.theta), "{p:?}");
        }
        let hard = neg.iter().filter(|n| labels.near_graspable(n.pose.x, n.pose.y, HARD_WITHIN_PX)).count();
        assert!(hard >= 20, "{hard} of 40 negatives within 6 px of a positive");
        assert!(neg.iter().all(|n| !labels.positive(n.pose.x, n.pose.y, n.pose.theta)));
        assert_eq!(drawn, labels.balanced_poses(50, 40, &mut Rng::new(3)), "seeded");
    }

    /// The SPEC §3 poses within the tolerance of `(x, y, θ)`, literally: every integer pixel
    /// within `t.px` (those left or above the image as `None`) times every grid angle within `t.deg`.
    fn nearby(
        params: &Params,
        t: Tolerance,
        x: f64,
        y: f64,
        theta: f64,
    ) -> impl Iterator<Item = Option<(u32, u32, f64)>> {
        let angles: Vec<f64> =
            params.angles().into_iter().filter(|&a| angle_diff(a, theta) <= t.deg.to_radians() + 1e-12).collect();
        let r = t.px.ceil() as i64;
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        (cy - r..=cy + r)
            .flat_map(move |qy| (cx - r..=cx + r).map(move |qx| (qx, qy)))
            .filter(move |&(qx, qy)| (qx as f64 - x).hypot(qy as f64 - y) <= t.px)
            .flat_map(move |(qx, qy)| {
                angles.clone().into_iter().map(move |a| (qx >= 0 && qy >= 0).then_some((qx as u32, qy as u32, a)))
            })
    }

    /// The definition, literally: some pixel within the tolerance and some grid angle within it
    /// positive under SPEC §3 (`pose_positive`, one footprint at a time).
    fn literal(d: &DepthImage, params: &Params, t: Tolerance, x: f64, y: f64, theta: f64) -> bool {
        nearby(params, t, x, y, theta).flatten().any(|(qx, qy, a)| pose_positive(d, params, qx, qy, a))
    }

    /// A synthetic scene of 320×240 and the processor's parameters for it.
    fn scene() -> (crate::synth::SynthScene, Params) {
        let scene =
            crate::synth::render(4, &crate::synth::SynthParams { width: 320, height: 240, ..Default::default() });
        let params = Params { fx: scene.fx, ..Default::default() };
        (scene, params)
    }

    #[test]
    fn a_pose_is_positive_exactly_where_the_ground_truth_says_so() {
        let (scene, params) = scene();
        let d = &scene.clean_depth;
        for t in [Tolerance::default(), Tolerance { px: 0.0, deg: 0.0 }, Tolerance { px: 1.0, deg: 4.0 }] {
            let labels = ExactLabels::new(d, &params, t).unwrap();
            let mut rng = Rng::new(11);
            let (mut pos, mut neg) = (0, 0);
            // Poses near graspable pixels (where the answer is in doubt) and anywhere.
            for k in 0..400 {
                let (x, y) = if k % 2 == 0 {
                    let p = labels.draw_positive(&labels.graspable, &mut rng).unwrap();
                    (p.x + rng.range(-4.0, 4.0), p.y + rng.range(-4.0, 4.0))
                } else {
                    (rng.range(0.0, 319.0), rng.range(0.0, 239.0))
                };
                let theta = rng.range(0.0, PI);
                let expected = literal(d, &params, t, x, y, theta);
                assert_eq!(labels.positive(x, y, theta), expected, "({x}, {y}, {theta}) at {t:?}");
                if expected { pos += 1 } else { neg += 1 }
            }
            // Zero tolerance is SPEC §3 itself on the grid: off-grid poses are never positive.
            if t.deg > 0.0 {
                assert!(pos > 20 && neg > 20, "{pos} positive, {neg} negative at {t:?}");
            } else {
                let p = labels.draw_positive(&labels.graspable, &mut rng).unwrap();
                assert!(labels.positive(p.x, p.y, p.theta));
                assert!(pose_positive(d, &params, p.x as u32, p.y as u32, p.theta));
            }
        }
        assert!(ExactLabels::new(d, &params, Tolerance { px: -1.0, deg: 0.0 }).is_err());
    }

    /// Robustness is, literally, the share of the SPEC §3 poses within the tolerance that
    /// `pose_positive` calls positive, and above 0 exactly where the pose is positive.
    #[test]
    fn robustness_is_the_share_of_nearby_poses_that_grasp() {
        let (scene, params) = scene();
        let d = &scene.clean_depth;
        let t = Tolerance::default();
        let labels = ExactLabels::new(d, &params, t).unwrap();
        let mut rng = Rng::new(5);
        let (mut sure, mut marginal) = (0, 0);
        for k in 0..60 {
            let p = labels.draw_positive(&labels.graspable, &mut rng).unwrap();
            let (x, y, theta) = if k % 3 == 0 {
                (p.x, p.y, p.theta)
            } else {
                (p.x + rng.range(-3.0, 3.0), p.y + rng.range(-3.0, 3.0), p.theta + rng.range(-0.3, 0.3))
            };
            let (mut hit, mut all) = (0, 0);
            for pose in nearby(&params, t, x, y, theta) {
                all += 1;
                hit += usize::from(pose.is_some_and(|(qx, qy, a)| pose_positive(d, &params, qx, qy, a)));
            }
            let r = labels.robustness(x, y, theta);
            assert!((r - hit as f64 / all as f64).abs() < 1e-9, "({x}, {y}, {theta}): {r} against {hit}/{all}");
            assert_eq!(r > 0.0, labels.positive(x, y, theta), "({x}, {y}, {theta})");
            if r >= 0.5 {
                sure += 1
            } else if r > 0.0 {
                marginal += 1
            }
        }
        assert!(sure > 0 && marginal > 0, "{sure} at least half robust, {marginal} less");
    }
}
