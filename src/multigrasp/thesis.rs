//! The thesis's multigrasp: grasps all over an image from a grid of patches (SPEC §8, thesis 3.9).
//!
//! ROI centres every `stride` pixels from `padding`, each patch sized from the depth at its centre
//! (SPEC §5); on each patch a 5×5 grid of positions × 36 angles is scored with one trunk run; the
//! poses at or above the threshold are averaged (mean position, circular mean angle mod π) and 36
//! angles are re-evaluated there, reusing the same trunk run. A patch whose re-evaluated best pose
//! falls below the threshold reports nothing.

use rayon::prelude::*;

use crate::classifier::{ClassifierError, EncodedPoses, Model, PatchPose};
use crate::geometry::{GraspPose, circular_mean, normalize_angle};
use crate::patch::{Crop, Shot};
use crate::scoring::{ScoringError, patch_for};

/// Positions of the per-patch grid, in patch pixels: every 50 px of the 224 patch (SPEC §8).
pub const GRID_POSITIONS: [f32; 5] = [12.0, 62.0, 112.0, 162.0, 212.0];
/// Angles per position and for the re-evaluation: every 5°.
pub const ANGLES: usize = 36;

/// The thesis method's parameters (SPEC §8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Poses at or above this success probability count as positive (default 0.5).
    pub threshold: f32,
    /// Distance between ROI centres in pixels (default 40).
    pub stride: u32,
    /// Offset of the first ROI centre and half the excluded border (default 20).
    pub padding: u32,
    /// Re-evaluate 36 angles at the average position (default true).
    pub reevaluate: bool,
}

impl Default for Params {
    fn default() -> Self {
        Self { threshold: 0.5, stride: 40, padding: 20, reevaluate: true }
    }
}

/// The largest accepted `stride` and `padding`, in pixels.
pub const MAX_STEP_PX: u32 = 10_000;

/// A multigrasp parameter out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{detail}")]
pub struct ParamError {
    /// The parameter's name (`threshold`, `stride`, `padding`).
    pub field: &'static str,
    /// What is wrong with it.
    pub detail: String,
}

impl Params {
    /// Checks every parameter: `threshold` in [0, 1], `stride` 1 to [`MAX_STEP_PX`], `padding`
    /// 0 to [`MAX_STEP_PX`].
    pub fn validate(self) -> Result<Self, ParamError> {
        if !(0.0..=1.0).contains(&self.threshold) {
            let detail = format!("threshold must be in [0, 1], got {}", self.threshold);
            return Err(ParamError { field: "threshold", detail });
        }
        whole("stride", self.stride as f64, 1.0)?;
        whole("padding", self.padding as f64, 0.0)?;
        Ok(self)
    }

    /// Parameters from numbers as a request or command line gives them (`None`: the default),
    /// checked by [`Params::validate`]; `stride` and `padding` must be whole numbers.
    pub fn from_numbers(
        threshold: Option<f64>,
        stride: Option<f64>,
        padding: Option<f64>,
        reevaluate: Option<bool>,
    ) -> Result<Self, ParamError> {
        let d = Self::default();
        let threshold = threshold.unwrap_or(d.threshold as f64);
        if !(0.0..=1.0).contains(&threshold) {
            // Checked before narrowing to f32, which could round a value just above 1 into range.
            return Err(ParamError {
                field: "threshold",
                detail: format!("threshold must be in [0, 1], got {threshold}"),
            });
        }
        Self {
            threshold: threshold as f32,
            stride: whole("stride", stride.unwrap_or(d.stride as f64), 1.0)?,
            padding: whole("padding", padding.unwrap_or(d.padding as f64), 0.0)?,
            reevaluate: reevaluate.unwrap_or(d.reevaluate),
        }
        .validate()
    }
}

/// `v` as a whole number of pixels from `min` to [`MAX_STEP_PX`].
fn whole(field: &'static str, v: f64, min: f64) -> Result<u32, ParamError> {
    if v.fract() != 0.0 || v < min || v > MAX_STEP_PX as f64 {
        let detail = format!("{field} must be a whole number from {min} to {MAX_STEP_PX}, got {v}");
        return Err(ParamError { field, detail });
    }
    Ok(v as u32)
}

/// What the thesis's method found: poses in image coordinates with their grid-patch scores,
/// best first.
pub(super) struct Found {
    /// Poses and scores.
    pub poses: Vec<(GraspPose, f32)>,
    /// Patches evaluated.
    pub patches: usize,
    /// Poses scored, re-evaluations included.
    pub poses_evaluated: usize,
}

/// ROI centres `padding + stride·k` in x and y, keeping those below `extent − 2·padding`
/// (SPEC §8: 15 × 11 = 165 at 640×480 with the defaults).
pub fn roi_centres(width: u32, height: u32, stride: u32, padding: u32) -> Vec<(f64, f64)> {
    let axis = |extent: u32| -> Vec<f64> {
        let stride = stride.max(1) as u64;
        let limit = (extent as i64 - 2 * padding as i64).max(0) as u64;
        (0..).map(|k: u64| padding as u64 + stride * k).take_while(|&c| c < limit).map(|c| c as f64).collect()
    };
    let (xs, ys) = (axis(width), axis(height));
    ys.iter().flat_map(|&y| xs.iter().map(move |&x| (x, y))).collect()
}

/// The 900 poses of one patch (5×5 positions × 36 angles), in patch coordinates.
pub fn grid_poses() -> Vec<PatchPose> {
    let mut poses = Vec::with_capacity(GRID_POSITIONS.len().pow(2) * ANGLES);
    for &v in &GRID_POSITIONS {
        for &u in &GRID_POSITIONS {
            for a in 0..ANGLES {
                poses.push((u, v, angle(a)));
            }
        }
    }
    poses
}

fn angle(a: usize) -> f32 {
    (a as f64 * std::f64::consts::PI / ANGLES as f64) as f32
}

/// The best grasp of one patch, if any pose reaches the threshold, and the poses scored.
fn patch_grasp(model: &Model, shot: &Shot, crop: &Crop, grid: &Grid, p: &Params) -> PatchResult {
    let features = model.features(&patch_for(model, shot, crop)?)?;
    let scores = model.score_encoded(&features, &grid.encoded)?;
    let grid = &grid.poses;
    let positive: Vec<&PatchPose> =
        grid.iter().zip(&scores).filter(|&(_, &s)| s >= p.threshold).map(|(q, _)| q).collect();
    if positive.is_empty() {
        return Ok((None, grid.len()));
    }
    let n = positive.len() as f64;
    let u = positive.iter().map(|q| q.0 as f64).sum::<f64>() / n;
    let v = positive.iter().map(|q| q.1 as f64).sum::<f64>() / n;
    let mean_theta = circular_mean(positive.iter().map(|q| q.2 as f64)).unwrap_or(0.0);
    let (theta, score, evaluated) = if p.reevaluate {
        let poses: Vec<PatchPose> = (0..ANGLES).map(|a| (u as f32, v as f32, angle(a))).collect();
        let s = model.score_features(&features, &poses)?;
        let (best, &score) = s.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).ok_or_else(|| {
            ClassifierError::Run { name: model.name.clone(), detail: "no re-evaluation scores".into() }
        })?;
        (poses[best].2 as f64, score, grid.len() + ANGLES)
    } else {
        let s = model.score_features(&features, &[(u as f32, v as f32, mean_theta as f32)])?;
        (mean_theta, s.first().copied().unwrap_or(0.0), grid.len() + 1)
    };
    let (x, y) = crop.to_image(u, v);
    Ok((Some((GraspPose::new(x, y, normalize_angle(theta)), score)), evaluated))
}

type PatchResult = Result<(Option<(GraspPose, f32)>, usize), ScoringError>;

/// The per-patch grid: the same patch coordinates on every patch, so encoded once per request.
struct Grid {
    poses: Vec<PatchPose>,
    encoded: EncodedPoses,
}

/// The patches multigrasp evaluates: one SPEC §5 crop per ROI centre.
pub fn crops(shot: &Shot, p: &Params) -> Vec<Crop> {
    roi_centres(shot.depth.width, shot.depth.height, p.stride, p.padding)
        .into_iter()
        .filter_map(|(x, y)| shot.crop_at(x, y).ok())
        .collect()
}

/// The network inputs of every patch multigrasp evaluates, flat `[P, C, 224, 224]` (to run
/// the same patches through another runtime), and `P`.
pub fn patches(model: &Model, shot: &Shot, p: &Params) -> Result<(Vec<f32>, usize), ScoringError> {
    let crops = crops(shot, p);
    let mut out = Vec::with_capacity(crops.len() * model.patch_len());
    for crop in &crops {
        out.extend(patch_for(model, shot, crop)?);
    }
    Ok((out, crops.len()))
}

/// Runs SPEC §8 on a shot. Patches run in parallel on rayon's pool.
pub(super) fn run(model: &Model, shot: &Shot, p: &Params) -> Result<Found, ScoringError> {
    let poses = grid_poses();
    let grid = Grid { encoded: model.encode_shared(&poses)?, poses };
    let crops = crops(shot, p);
    let results: Vec<PatchResult> = crops.par_iter().map(|crop| patch_grasp(model, shot, crop, &grid, p)).collect();
    let mut found = Vec::new();
    let mut poses_evaluated = 0;
    for r in results {
        let (pose, n) = r?;
        poses_evaluated += n;
        // The average of positives from two objects can land between them: a re-evaluated grasp
        // that no longer reaches the threshold is not reported (SPEC §8 keeps it; robots should not).
        found.extend(pose.filter(|&(_, s)| s >= p.threshold));
    }
    found.sort_by(|a, b| b.1.total_cmp(&a.1));
    Ok(Found { poses: found, patches: crops.len(), poses_evaluated })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roi_grid_is_the_thesis_165_at_640x480() {
        let c = roi_centres(640, 480, 40, 20);
        assert_eq!(c.len(), 165);
        assert_eq!(c[0], (20.0, 20.0));
        assert_eq!(*c.last().unwrap(), (580.0, 420.0));
        assert!(roi_centres(30, 30, 40, 20).is_empty());
    }

    #[test]
    fn grid_has_900_poses_on_50_px_steps_and_5_degrees() {
        let g = grid_poses();
        assert_eq!(g.len(), 900);
        assert_eq!(g[0], (12.0, 12.0, 0.0));
        assert!((g[1].2 - 5f32.to_radians()).abs() < 1e-6);
        assert_eq!(g[899].0, 212.0);
        assert!(g.iter().all(|q| q.2 < std::f32::consts::PI));
    }
}
