//! Evaluation of a served model on labelled scenes: the thesis's Tables 3.1 and 3.2
//! (SPEC §7), computed through tract on exactly the patches and poses of SPEC §5.

use std::fmt::Write as _;

use rayon::prelude::*;

use crate::classifier::{ClassifierError, Model, PatchPose};
use crate::dataset::{self, Options, Sample};
use crate::geometry::angle_diff;
use crate::gripper::Gripper;
use crate::ground_truth::{self, GRASPABLE_WITHIN_DEG, GRASPABLE_WITHIN_PX, graspable_near};
use crate::multigrasp;
use crate::patch::{Channel, INPUT_SIZE, Shot};
use crate::rng::Rng;
use crate::scoring::ScoringError;
use crate::store::{Store, StoreError};

/// Why an evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Reading the store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The model failed on a scene.
    #[error("scene {scene}: {source}")]
    Model {
        /// The scene.
        scene: i64,
        /// The failure.
        source: ScoringError,
    },
}

/// Thresholds on the success probability (SPEC §7).
pub const THRESHOLDS: [f64; 3] = [0.5, 0.7, 0.9];

/// The multigrasp thresholds its quality is measured at: the default and the stricter one
/// SPEC §8 names.
pub const MULTIGRASP_THRESHOLDS: [f64; 2] = [0.5, 0.7];

/// Counts at one threshold.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Counts {
    /// True positives.
    pub tp: u64,
    /// False positives.
    pub fp: u64,
    /// True negatives.
    pub tn: u64,
    /// False negatives.
    pub fn_: u64,
    /// Sum of the orientation errors (degrees) of the false positives.
    pub fp_error_deg: f64,
}

impl Counts {
    /// Precision of the success class.
    pub fn precision(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fp).max(1) as f64
    }
    /// Recall of the success class.
    pub fn recall(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fn_).max(1) as f64
    }
    /// Accuracy.
    pub fn accuracy(&self) -> f64 {
        (self.tp + self.tn) as f64 / (self.tp + self.fp + self.tn + self.fn_).max(1) as f64
    }
    /// Mean orientation error of the false positives, degrees.
    pub fn fp_error(&self) -> f64 {
        self.fp_error_deg / self.fp.max(1) as f64
    }
    fn add(&mut self, o: &Counts) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.tn += o.tn;
        self.fn_ += o.fn_;
        self.fp_error_deg += o.fp_error_deg;
    }
}

/// Results: per threshold, on the poses of positive labels and of negative labels.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Report {
    /// Scenes evaluated.
    pub scenes: Vec<i64>,
    /// Patches evaluated (positive, negative).
    pub patches: (usize, usize),
    /// Table 3.1 counts, one per threshold.
    pub positive: [Counts; 3],
    /// Table 3.2 counts, one per threshold.
    pub negative: [Counts; 3],
}

/// The thesis's rows (SPEC §7): (precision, recall, accuracy, FP error °, negative accuracy) at 0.9.
pub const THESIS_AT_09: [(&str, [f64; 5]); 2] =
    [("grasp-ir-depth", [0.65, 0.84, 0.90, 30.0, 0.97]), ("grasp-depth", [0.61, 0.57, 0.88, 29.0, 0.99])];

/// Scores every pose of a sample, handing the model the channels it reads (a sample stores
/// IR then depth).
fn score_sample(model: &Model, s: &Sample) -> Result<Vec<f32>, ClassifierError> {
    let size = INPUT_SIZE * INPUT_SIZE;
    let (ir, depth) = s.pixels.split_at(size);
    let patch: Vec<f32> = model
        .channels
        .iter()
        .flat_map(|c| match c {
            Channel::Ir => ir,
            Channel::Depth => depth,
        })
        .map(|&v| v as f32)
        .collect();
    let poses: Vec<PatchPose> = s.poses.iter().map(|&(x, y, t, _)| (x, y, t)).collect();
    model.score(&patch, &poses)
}

/// Evaluates `model` on the given scenes of `store`, with every grid pose of every patch.
pub fn evaluate(store: &Store, model: &Model, scene_ids: &[i64], opts: &Options) -> Result<Report, EvalError> {
    let mut report = Report { scenes: scene_ids.to_vec(), ..Default::default() };
    let opts = Options { max_poses: usize::MAX, ..opts.clone() };
    for &id in scene_ids {
        let scene = store.scene(id)?;
        let images = store.scene_images(&scene)?;
        let (_, labels) = store.labels(id)?;
        let mut rng = Rng::new(opts.seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xE7A1);
        let samples: Vec<Sample> = labels
            .iter()
            .flat_map(|(_, l)| dataset::label_samples(&images, scene.fx, id, l, &opts, &mut rng))
            .collect();
        let counted: Vec<Result<(bool, [Counts; 3]), EvalError>> = samples
            .par_iter()
            .map(|s| {
                let probs = score_sample(model, s).map_err(|e| EvalError::Model { scene: id, source: e.into() })?;
                let orientation = s.label.grasp_orientation();
                let mut c = [Counts::default(); 3];
                for (k, &t) in THRESHOLDS.iter().enumerate() {
                    for (p, &(_, _, theta, truth)) in probs.iter().zip(&s.poses) {
                        match ((*p as f64) >= t, truth == 1) {
                            (true, true) => c[k].tp += 1,
                            (true, false) => {
                                c[k].fp += 1;
                                c[k].fp_error_deg += angle_diff(theta as f64, orientation).to_degrees();
                            }
                            (false, false) => c[k].tn += 1,
                            (false, true) => c[k].fn_ += 1,
                        }
                    }
                }
                Ok((s.positive, c))
            })
            .collect();
        for r in counted {
            let (positive, c) = r?;
            let (target, n) = if positive {
                (&mut report.positive, &mut report.patches.0)
            } else {
                (&mut report.negative, &mut report.patches.1)
            };
            *n += 1;
            for k in 0..3 {
                target[k].add(&c[k]);
            }
        }
    }
    Ok(report)
}

/// The report as the thesis's two tables, ours beside the thesis's row.
pub fn format_tables(model: &str, r: &Report) -> String {
    let mut out = String::new();
    let thesis = THESIS_AT_09.iter().find(|(n, _)| *n == model).map(|(_, v)| *v);
    let _ = writeln!(
        out,
        "Model {model}: {} scenes, {} positive-label and {} negative-label patches",
        r.scenes.len(),
        r.patches.0,
        r.patches.1
    );
    let _ = writeln!(out, "\nTable 3.1 — poses of positive labels");
    let _ = writeln!(out, "| threshold | precision | recall | accuracy | FP orientation error |");
    let _ = writeln!(out, "|---|---|---|---|---|");
    for (k, t) in THRESHOLDS.iter().enumerate() {
        let c = &r.positive[k];
        let _ = writeln!(
            out,
            "| {t} | {:.1} % | {:.1} % | {:.1} % | {:.1}° |",
            100.0 * c.precision(),
            100.0 * c.recall(),
            100.0 * c.accuracy(),
            c.fp_error()
        );
    }
    if let Some(v) = thesis {
        let _ = writeln!(
            out,
            "| thesis 0.9 | {:.0} % | {:.0} % | {:.0} % | {:.0}° |",
            100.0 * v[0],
            100.0 * v[1],
            100.0 * v[2],
            v[3]
        );
    }
    let _ = writeln!(out, "\nTable 3.2 — poses of negative labels");
    let _ = writeln!(out, "| threshold | accuracy |");
    let _ = writeln!(out, "|---|---|");
    for (k, t) in THRESHOLDS.iter().enumerate() {
        let _ = writeln!(out, "| {t} | {:.1} % |", 100.0 * r.negative[k].accuracy());
    }
    if let Some(v) = thesis {
        let _ = writeln!(out, "| thesis 0.9 | {:.0} % |", 100.0 * v[4]);
    }
    out
}

/// How many of multigrasp's grasps at one threshold are truly graspable.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GraspQuality {
    /// The multigrasp threshold.
    pub threshold: f64,
    /// Grasps returned over all scenes.
    pub returned: usize,
    /// Of those, positive under SPEC §3 on the noise-free depth within the tolerances.
    pub graspable: usize,
}

impl GraspQuality {
    /// The fraction of returned grasps that are graspable (0 with none returned).
    pub fn fraction(&self) -> f64 {
        if self.returned == 0 { 0.0 } else { self.graspable as f64 / self.returned as f64 }
    }
}

/// Multigrasp's quality against exact geometry (issue: within 2 px and 10°): on each scene that
/// has a noise-free depth (`depth_clean`, synthetic scenes), runs multigrasp at each threshold
/// and checks every returned grasp with [`graspable_near`].
pub fn multigrasp_quality(
    store: &Store,
    model: &Model,
    scene_ids: &[i64],
    thresholds: &[f64],
) -> Result<Vec<GraspQuality>, EvalError> {
    let mut out: Vec<GraspQuality> =
        thresholds.iter().map(|&t| GraspQuality { threshold: t, ..Default::default() }).collect();
    for &id in scene_ids {
        let info = store.scene(id)?;
        let Some(clean) = store.clean_depth(&info)? else { continue };
        let images = store.scene_images(&info)?;
        let shot = Shot { depth: &images.depth, ir: images.ir.as_ref(), fx: info.fx, gripper: Gripper::default() };
        let gt = ground_truth::Params { fx: info.fx, ..Default::default() };
        for q in out.iter_mut() {
            let params = multigrasp::Params { threshold: q.threshold as f32, ..Default::default() };
            let found =
                multigrasp::run(model, &shot, &params).map_err(|e| EvalError::Model { scene: id, source: e })?;
            q.returned += found.grasps.len();
            q.graspable += found
                .grasps
                .par_iter()
                .filter(|g| graspable_near(&clean, &gt, g.x, g.y, g.theta, GRASPABLE_WITHIN_PX, GRASPABLE_WITHIN_DEG))
                .count();
        }
    }
    Ok(out)
}
