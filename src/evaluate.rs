//! Evaluation of a served model on labelled scenes: the thesis's Tables 3.1 and 3.2
//! (SPEC §7), computed through tract on exactly the patches and poses of SPEC §5; the
//! classifier's balanced accuracy on poses sampled by exact geometry, per folder (= world
//! family; SPEC §9); and the detection quality measures (SPEC §9).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use rayon::prelude::*;

use crate::classifier::{ClassifierError, Model, PatchPose};
use crate::dataset::{self, Options, Sample};
use crate::exact::{Drawn, ExactError, ExactLabels, Tolerance};
use crate::geometry::{GraspPose, angle_diff};
use crate::gripper::Gripper;
use crate::ground_truth::{self, GRASPABLE_WITHIN_DEG, GRASPABLE_WITHIN_PX};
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
    /// Detection failed on a scene.
    #[error("scene {scene}: {source}")]
    Detect {
        /// The scene.
        scene: i64,
        /// The failure.
        source: multigrasp::DetectError,
    },
    /// Exact labels could not be computed on a scene.
    #[error("scene {scene}: {source}")]
    Exact {
        /// The scene.
        scene: i64,
        /// The failure.
        source: ExactError,
    },
}

/// Thresholds on the success probability (SPEC §7).
pub const THRESHOLDS: [f64; 3] = [0.5, 0.7, 0.9];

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
    /// Counts one pose: predicted positive or not, truly positive or not, and its orientation
    /// error (degrees), which a false positive adds to the sum.
    fn count(&mut self, predicted: bool, truth: bool, error_deg: f64) {
        match (predicted, truth) {
            (true, true) => self.tp += 1,
            (true, false) => {
                self.fp += 1;
                self.fp_error_deg += error_deg;
            }
            (false, false) => self.tn += 1,
            (false, true) => self.fn_ += 1,
        }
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
    /// Tables 3.1 and 3.2 with exact geometry on the noise-free depth as the classifier (a pose
    /// scores 1 iff SPEC §9's exact rule calls it positive), on the scenes that have one: what a
    /// model that learned exact geometry perfectly would score against SPEC §5's label rule.
    pub exact: Option<(Counts, Counts)>,
    /// The same with exact robustness as the score ([`ExactLabels::robustness`]: the share of
    /// the poses within 2 px / 10° that grasp), at each of the thresholds: how much of what the
    /// label rule rewards is a grasp's tolerance of small errors.
    pub robust: Option<([Counts; 3], [Counts; 3])>,
    /// The model's counts scene by scene (they sum to `positive` and `negative`): what
    /// [`Report::interval_09`] resamples, and what lets reports of several scene sets be pooled.
    pub per_scene: Vec<SceneCounts>,
}

/// One scene's share of a [`Report`]'s model counts.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SceneCounts {
    /// The scene.
    pub scene: i64,
    /// Its Table 3.1 counts, one per threshold.
    pub positive: [Counts; 3],
    /// Its Table 3.2 counts, one per threshold.
    pub negative: [Counts; 3],
}

/// Scene resamplings behind [`Report::interval_09`].
pub const BOOTSTRAP_REPLICATES: usize = 2000;

/// The tables' row at 0.9 as 95 % intervals over scenes (SPEC §7's figures are sums over a
/// few dozen scenes, and scenes differ far more than poses do): each bound a percentile of
/// the figure over [`BOOTSTRAP_REPLICATES`] resamplings of the scenes with replacement.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Interval {
    /// Precision, Table 3.1: [low, high].
    pub precision: [f64; 2],
    /// Recall, Table 3.1.
    pub recall: [f64; 2],
    /// Accuracy, Table 3.1.
    pub accuracy: [f64; 2],
    /// Mean false-positive orientation error, degrees.
    pub fp_error_deg: [f64; 2],
    /// Accuracy on the poses of negative labels, Table 3.2.
    pub negative_accuracy: [f64; 2],
    /// With the thesis's row: the share of resamplings in which every one of its five figures
    /// is beaten at once (higher precision, recall and both accuracies, lower error).
    pub beats_thesis: Option<f64>,
}

impl Report {
    /// Adds one patch's counts, of scene `scene`, to Table 3.1 (`positive`) or 3.2.
    fn add(&mut self, scene: i64, positive: bool, c: &[Counts; 3]) {
        let (target, n) = if positive {
            (&mut self.positive, &mut self.patches.0)
        } else {
            (&mut self.negative, &mut self.patches.1)
        };
        *n += 1;
        if self.per_scene.last().is_none_or(|s| s.scene != scene) {
            self.per_scene.push(SceneCounts { scene, ..Default::default() });
        }
        let Some(mine) = self.per_scene.last_mut() else { return };
        let mine = if positive { &mut mine.positive } else { &mut mine.negative };
        for ((t, m), c) in target.iter_mut().zip(mine.iter_mut()).zip(c) {
            t.add(c);
            m.add(c);
        }
    }

    /// The row at 0.9 as 95 % scene-bootstrap intervals, and how often it beats `thesis`
    /// (precision, recall, accuracy, FP error °, negative accuracy, as [`THESIS_AT_09`]).
    /// `None` without scenes. The resamplings are seeded, so a report always gives the same.
    pub fn interval_09(&self, thesis: Option<[f64; 5]>) -> Option<Interval> {
        let n = self.per_scene.len();
        if n == 0 {
            return None;
        }
        let at = THRESHOLDS.len() - 1;
        let mut rng = Rng::new(0xB007_5EED);
        let mut figures: [Vec<f64>; 5] = Default::default();
        let mut beaten = 0usize;
        for _ in 0..BOOTSTRAP_REPLICATES {
            let (mut pos, mut neg) = (Counts::default(), Counts::default());
            for _ in 0..n {
                let s = &self.per_scene[rng.below(n)];
                pos.add(&s.positive[at]);
                neg.add(&s.negative[at]);
            }
            let row = [pos.precision(), pos.recall(), pos.accuracy(), pos.fp_error(), neg.accuracy()];
            if let Some(t) = thesis {
                let better = row[0] > t[0] && row[1] > t[1] && row[2] > t[2] && row[3] < t[3] && row[4] > t[4];
                beaten += usize::from(better);
            }
            for (f, v) in figures.iter_mut().zip(row) {
                f.push(v);
            }
        }
        let [p, r, a, e, na] = &mut figures;
        Some(Interval {
            precision: percentile_bounds(p),
            recall: percentile_bounds(r),
            accuracy: percentile_bounds(a),
            fp_error_deg: percentile_bounds(e),
            negative_accuracy: percentile_bounds(na),
            beats_thesis: thesis.map(|_| beaten as f64 / BOOTSTRAP_REPLICATES as f64),
        })
    }
}

/// The thesis's row at 0.9 for a model name (the shipped names), as [`THESIS_AT_09`].
pub fn thesis_row(model: &str) -> Option<[f64; 5]> {
    THESIS_AT_09.iter().find(|(n, _)| *n == model).map(|(_, v)| *v)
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

/// Tables 3.1 and 3.2 in both protocols (SPEC §7; docs/spec.md §7).
#[derive(Debug, Clone, Default)]
pub struct Tables {
    /// The thesis's protocol: every grid pose of every SPEC §5 patch, scored inside the patch.
    pub thesis: Report,
    /// As served: for each label, one SPEC §5 patch's grid poses (at most [`SERVED_POSITIONS`]
    /// positions of it, drawn at random, with all their angles), each scored as `/classify`
    /// scores it — on a patch sized and centred on the pose — and judged by the same label rule.
    /// The server never scores a pose off its patch's centre (SPEC §9), so this is the figure a
    /// client sees.
    pub served: Report,
}

/// Grid positions of a label kept by [`Tables::served`] (each with all 18 angles).
pub const SERVED_POSITIONS: usize = 64;

/// Evaluates `model` on the given scenes of `store`: both protocols of the tables, each scene
/// read and its exact labels built once for both.
pub fn evaluate(store: &Store, model: &Model, scene_ids: &[i64], opts: &Options) -> Result<Tables, EvalError> {
    let empty = Report { scenes: scene_ids.to_vec(), ..Default::default() };
    let mut tables = Tables { thesis: empty.clone(), served: empty };
    // The patches are cut as the model reads them.
    let opts = Options { max_poses: usize::MAX, depth_norm: model.depth_norm, ..opts.clone() };
    let served_opts = Options { per_positive: 1, per_negative: 1, ..opts.clone() };
    for &id in scene_ids {
        let scene = store.scene(id)?;
        let images = store.scene_images(&scene)?;
        let (_, labels) = store.labels(id)?;
        let draw = |opts: &Options, rng: &mut Rng| -> Vec<Sample> {
            labels.iter().flat_map(|(_, l)| dataset::label_samples(&images, scene.fx, id, l, opts, rng)).collect()
        };
        let mut rng = Rng::new(opts.seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xE7A1);
        let samples = draw(&opts, &mut rng);
        let mut served_rng = Rng::new(opts.seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5E4E);
        let mut served = draw(&served_opts, &mut served_rng);
        for s in &mut served {
            keep_positions(s, SERVED_POSITIONS, &mut served_rng);
        }

        if let Some(clean) = store.clean_depth(&scene)? {
            let gt = ground_truth::Params { fx: scene.fx, ..Default::default() };
            let exact = ExactLabels::new(&clean, &gt, Tolerance::default())
                .map_err(|e| EvalError::Exact { scene: id, source: e })?;
            tally_exact(&exact, &samples, &mut tables.thesis);
            tally_exact(&exact, &served, &mut tables.served);
        }

        let counted: Vec<Result<(bool, [Counts; 3]), EvalError>> = samples
            .par_iter()
            .map(|s| {
                let probs = score_sample(model, s).map_err(|e| EvalError::Model { scene: id, source: e.into() })?;
                Ok((s.positive, tally(s, &probs)))
            })
            .collect();
        for r in counted {
            let (positive, c) = r?;
            tables.thesis.add(id, positive, &c);
        }

        let shot = Shot { depth: &images.depth, ir: images.ir.as_ref(), fx: scene.fx, gripper: opts.gripper };
        for s in &served {
            let poses: Vec<GraspPose> = s
                .poses
                .iter()
                .map(|&(u, v, t, _)| {
                    let (x, y) = s.crop.to_image(u as f64, v as f64);
                    GraspPose::new(x, y, t as f64)
                })
                .collect();
            let probs = crate::scoring::classify(model, &shot, &poses)
                .map_err(|e| EvalError::Model { scene: id, source: e })?;
            tables.served.add(id, s.positive, &tally(s, &probs));
        }
    }
    Ok(tables)
}

/// Keeps the poses of at most `n` of a sample's grid positions, drawn at random.
fn keep_positions(s: &mut Sample, n: usize, rng: &mut Rng) {
    let mut positions: Vec<(u32, u32)> = s.poses.iter().map(|p| (p.0.to_bits(), p.1.to_bits())).collect();
    positions.sort_unstable();
    positions.dedup();
    let keep = positions.len().min(n);
    for i in 0..keep {
        let j = i + rng.below(positions.len() - i);
        positions.swap(i, j);
    }
    positions.truncate(keep);
    positions.sort_unstable();
    let mut kept = Vec::new();
    let mut kinds = Vec::new();
    for (p, &k) in s.poses.iter().zip(&s.kinds) {
        if positions.binary_search(&(p.0.to_bits(), p.1.to_bits())).is_ok() {
            kept.push(*p);
            kinds.push(k);
        }
    }
    s.poses = kept;
    s.kinds = kinds;
}

/// Table counts of one sample's poses with success probabilities `probs`, per threshold.
fn tally(s: &Sample, probs: &[f32]) -> [Counts; 3] {
    let orientation = s.label.grasp_orientation();
    THRESHOLDS.map(|t| {
        let mut c = Counts::default();
        for (p, &(_, _, theta, truth)) in probs.iter().zip(&s.poses) {
            c.count((*p as f64) >= t, truth == 1, angle_diff(theta as f64, orientation).to_degrees());
        }
        c
    })
}

/// Adds exact geometry as a classifier (`exact`, the noise-free depth's exact rule) and exact
/// robustness as a score on the samples' poses to `report.exact` and `report.robust`.
fn tally_exact(exact: &ExactLabels, samples: &[Sample], report: &mut Report) {
    let (pos, neg) = report.exact.get_or_insert_with(Default::default);
    let (robust_pos, robust_neg) = report.robust.get_or_insert_with(Default::default);
    for s in samples {
        let orientation = s.label.grasp_orientation();
        let (c, robust) = if s.positive { (&mut *pos, &mut *robust_pos) } else { (&mut *neg, &mut *robust_neg) };
        for &(u, v, theta, truth) in &s.poses {
            let (x, y) = s.crop.to_image(u as f64, v as f64);
            let error = angle_diff(theta as f64, orientation).to_degrees();
            // Positive under the exact rule exactly where some pose within its tolerance grasps.
            let r = exact.robustness(x, y, theta as f64);
            c.count(r > 0.0, truth == 1, error);
            for (c, t) in robust.iter_mut().zip(THRESHOLDS) {
                c.count(r >= t, truth == 1, error);
            }
        }
    }
}

/// The report as the thesis's two tables, ours beside the thesis's row, with the row at 0.9 as
/// `interval` (the report's [`Report::interval_09`], worked out once by the caller) where given.
pub fn format_tables(model: &str, r: &Report, interval: Option<&Interval>) -> String {
    let mut out = String::new();
    let thesis = thesis_row(model);
    let _ = writeln!(
        out,
        "Model {model}: {} scenes, {} positive-label and {} negative-label patches",
        r.scenes.len(),
        r.patches.0,
        r.patches.1
    );
    // The rows of both tables: the model at each threshold, then exact geometry's, then exact
    // robustness's at each threshold; Table 3.1 reads the first of each pair of counts, 3.2 the second.
    let mut rows: Vec<(String, &Counts, &Counts)> =
        THRESHOLDS.iter().zip(r.positive.iter().zip(&r.negative)).map(|(t, (p, n))| (t.to_string(), p, n)).collect();
    if let Some((p, n)) = &r.exact {
        rows.push(("exact geometry".into(), p, n));
    }
    if let Some((p, n)) = &r.robust {
        rows.extend(
            THRESHOLDS.iter().zip(p.iter().zip(n)).map(|(t, (p, n))| (format!("exact robustness ≥ {t}"), p, n)),
        );
    }
    let _ = writeln!(out, "\nTable 3.1 — poses of positive labels");
    let _ = writeln!(out, "| threshold | precision | recall | accuracy | FP orientation error |");
    let _ = writeln!(out, "|---|---|---|---|---|");
    for (name, c, _) in &rows {
        let _ = writeln!(
            out,
            "| {name} | {:.1} % | {:.1} % | {:.1} % | {:.1}° |",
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
    if let Some(i) = interval {
        let _ = writeln!(
            out,
            "| 0.9, 95 % over scenes | {:.1}–{:.1} % | {:.1}–{:.1} % | {:.1}–{:.1} % | {:.1}–{:.1}° |",
            100.0 * i.precision[0],
            100.0 * i.precision[1],
            100.0 * i.recall[0],
            100.0 * i.recall[1],
            100.0 * i.accuracy[0],
            100.0 * i.accuracy[1],
            i.fp_error_deg[0],
            i.fp_error_deg[1]
        );
    }
    let _ = writeln!(out, "\nTable 3.2 — poses of negative labels");
    let _ = writeln!(out, "| threshold | accuracy |");
    let _ = writeln!(out, "|---|---|");
    for (name, _, c) in &rows {
        let _ = writeln!(out, "| {name} | {:.1} % |", 100.0 * c.accuracy());
    }
    if let Some(v) = thesis {
        let _ = writeln!(out, "| thesis 0.9 | {:.0} % |", 100.0 * v[4]);
    }
    if let Some(i) = interval {
        let _ = writeln!(
            out,
            "| 0.9, 95 % over scenes | {:.1}–{:.1} % |",
            100.0 * i.negative_accuracy[0],
            100.0 * i.negative_accuracy[1]
        );
        if let Some(b) = i.beats_thesis {
            let _ = writeln!(
                out,
                "\n(95 % over scenes: the 2.5th and 97.5th percentiles over {BOOTSTRAP_REPLICATES} resamplings of the {} \
                 scenes with replacement; all five figures of the thesis's row beaten at once in {:.0} % of them)",
                r.per_scene.len(),
                100.0 * b
            );
        }
    }
    if r.exact.is_some() {
        let _ = writeln!(
            out,
            "\n(exact geometry: a pose scores 1 iff SPEC §3 holds on the noise-free depth within 2 px / 10°, \
             judged by SPEC §5's label rule as the tables judge the model; exact robustness: the share of the \
             SPEC §3 poses within 2 px / 10° of it that are positive, as its score)"
        );
    }
    out
}

/// The k of P@k (SPEC §9).
pub const PRECISION_AT: [usize; 3] = [1, 5, 10];

/// One way of finding grasps, as the detection measure runs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Detector {
    /// `multigrasp::run` with these options.
    Multigrasp(multigrasp::Options),
    /// The baseline: the ground-truth processor on the sensor depth (SPEC §3 as it stands),
    /// its positive poses in a seeded random order with the default suppression, `top_k` of them.
    GroundTruthOnSensor,
    /// `multigrasp::run`'s grasps put in the best order the noise-free depth allows, the
    /// correct ones first: the ceiling of any ranking of what the method returns. Only where a
    /// noise-free depth exists.
    BestOrder(multigrasp::Options),
}

/// How well a detector's grasps hold up against the noise-free depth (SPEC §9).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DetectionQuality {
    /// What was measured.
    pub name: String,
    /// Scenes with a noise-free depth.
    pub scenes: usize,
    /// Grasps returned over all scenes.
    pub returned: usize,
    /// Of those, correct: positive under SPEC §3 on the noise-free depth within 2 px and 10°.
    pub correct: usize,
    /// For each k of [`PRECISION_AT`]: correct grasps among the k best of each scene, and how
    /// many grasps that was (fewer where a scene returned fewer than k).
    pub at_k: [(usize, usize); 3],
    /// Graspable parts (connected regions of the exact mask) with a correct grasp, and parts.
    pub covered: (usize, usize),
    /// Mean time per scene, milliseconds.
    pub ms_per_scene: f64,
    /// How well the network's score separates the correct grasps from the others among those
    /// returned: the area under its ROC curve (0.5 is chance), over all scenes; `None` for a
    /// detector without scores or where one class is missing.
    pub score_roc_area: Option<f64>,
}

impl DetectionQuality {
    /// P@k for the i-th k of [`PRECISION_AT`].
    pub fn precision_at(&self, i: usize) -> f64 {
        let (hits, of) = self.at_k[i];
        if of == 0 { 0.0 } else { hits as f64 / of as f64 }
    }

    /// The share of everything returned that is correct.
    pub fn precision(&self) -> f64 {
        if self.returned == 0 { 0.0 } else { self.correct as f64 / self.returned as f64 }
    }

    /// The share of graspable parts with a correct grasp.
    pub fn coverage(&self) -> f64 {
        if self.covered.1 == 0 { 0.0 } else { self.covered.0 as f64 / self.covered.1 as f64 }
    }
}

impl Detector {
    /// The grasps this detector finds on a shot, best first (`seed` orders the baseline), each
    /// with the network's score where the detector has one. [`Detector::BestOrder`] answers in
    /// the method's order here; [`detection_quality`] reorders it.
    pub fn find_scored(
        &self,
        model: &Model,
        shot: &Shot,
        seed: u64,
    ) -> Result<Vec<(GraspPose, Option<f32>)>, multigrasp::DetectError> {
        Ok(match self {
            Self::Multigrasp(opts) | Self::BestOrder(opts) => multigrasp::run(model, shot, opts)?
                .grasps
                .iter()
                .map(|g| (GraspPose::new(g.x, g.y, g.theta), Some(g.score)))
                .collect(),
            Self::GroundTruthOnSensor => {
                ground_truth_on_sensor(shot, multigrasp::DEFAULT_TOP_K, seed)?.into_iter().map(|p| (p, None)).collect()
            }
        })
    }

    /// [`Detector::find_scored`]'s poses.
    pub fn find(&self, model: &Model, shot: &Shot, seed: u64) -> Result<Vec<GraspPose>, multigrasp::DetectError> {
        Ok(self.find_scored(model, shot, seed)?.into_iter().map(|(p, _)| p).collect())
    }

    /// Whether the detector needs the noise-free depth to order its grasps.
    pub fn needs_reference(&self) -> bool {
        matches!(self, Self::BestOrder(_))
    }
}

/// The area under the ROC curve of `scored` (score, correct) pairs: the chance that a correct
/// one outscores an incorrect one, ties counting half; `None` without both.
pub fn roc_area(scored: &[(f32, bool)]) -> Option<f64> {
    let mut sorted = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (pos, neg) = (sorted.iter().filter(|s| s.1).count(), sorted.iter().filter(|s| !s.1).count());
    if pos == 0 || neg == 0 {
        return None;
    }
    // Over runs of equal scores: each correct one beats the incorrect ones below the run and
    // ties with those in it.
    let (mut wins, mut below, mut i) = (0.0f64, 0usize, 0usize);
    while i < sorted.len() {
        let j = i + sorted[i..].iter().take_while(|s| s.0 == sorted[i].0).count();
        let run_pos = sorted[i..j].iter().filter(|s| s.1).count();
        let run_neg = j - i - run_pos;
        wins += run_pos as f64 * (below as f64 + 0.5 * run_neg as f64);
        below += run_neg;
        i = j;
    }
    Some(wins / (pos * neg) as f64)
}

/// `items` with those `right` says are correct first, each group in its own order.
fn right_first<T: Copy>(items: &[T], right: &[bool]) -> Vec<T> {
    let (mut yes, mut no): (Vec<T>, Vec<T>) = (Vec::new(), Vec::new());
    for (&item, &r) in items.iter().zip(right) {
        if r { yes.push(item) } else { no.push(item) }
    }
    yes.extend(no);
    yes
}

/// What grasps on one scene are measured against: its noise-free depth and the graspable
/// parts there (connected regions of the exact mask), computed once for every detector.
pub struct Reference<'a> {
    clean: &'a crate::imaging::DepthImage,
    gt: &'a ground_truth::Params,
    label: Vec<u32>,
    parts: usize,
}

impl<'a> Reference<'a> {
    /// Runs the processor on the noise-free depth `clean` and finds its parts.
    pub fn new(
        clean: &'a crate::imaging::DepthImage,
        gt: &'a ground_truth::Params,
    ) -> Result<Self, ground_truth::GroundTruthError> {
        let exact = ground_truth::compute(clean, gt, false)?;
        let (label, parts) = ground_truth::regions(&exact.mask, clean.width as usize);
        Ok(Self { clean, gt, label, parts })
    }
}

impl Reference<'_> {
    /// For each grasp, the positive pixel within the tolerance that makes it correct, if any.
    fn hits(&self, grasps: &[GraspPose]) -> Vec<Option<(u32, u32)>> {
        grasps
            .par_iter()
            .map(|g| {
                ground_truth::positive_near(
                    self.clean,
                    self.gt,
                    g.x,
                    g.y,
                    g.theta,
                    GRASPABLE_WITHIN_PX,
                    GRASPABLE_WITHIN_DEG,
                )
            })
            .collect()
    }
}

/// Scores grasps found on one scene against its reference and adds them to `q`.
pub fn score_detection(q: &mut DetectionQuality, reference: &Reference, grasps: &[GraspPose]) {
    score_hits(q, reference, &reference.hits(grasps));
}

/// [`score_detection`] with each grasp's hit already found, best grasp first.
fn score_hits(q: &mut DetectionQuality, reference: &Reference, hits: &[Option<(u32, u32)>]) {
    let (clean, label, parts) = (reference.clean, &reference.label, reference.parts);
    q.scenes += 1;
    q.returned += hits.len();
    q.correct += hits.iter().flatten().count();
    for (i, &k) in PRECISION_AT.iter().enumerate() {
        let top = &hits[..k.min(hits.len())];
        q.at_k[i].0 += top.iter().flatten().count();
        q.at_k[i].1 += top.len();
    }
    let mut covered = vec![false; parts];
    for &(x, y) in hits.iter().flatten() {
        if let Some(r) = label.get((y * clean.width + x) as usize).filter(|&&r| r != u32::MAX) {
            covered[*r as usize] = true;
        }
    }
    q.covered.0 += covered.iter().filter(|&&c| c).count();
    q.covered.1 += parts;
}

/// The baseline detector on one shot (see [`Detector::GroundTruthOnSensor`]).
pub fn ground_truth_on_sensor(
    shot: &Shot,
    top_k: usize,
    seed: u64,
) -> Result<Vec<GraspPose>, ground_truth::GroundTruthError> {
    let gt = ground_truth::Params { fx: shot.fx, gripper: shot.gripper, ..Default::default() };
    let truth = ground_truth::compute(shot.depth, &gt, true)?;
    let mut poses: Vec<GraspPose> = Vec::new();
    for y in 0..truth.height {
        for x in 0..truth.width {
            for theta in truth.positive_angles(x, y) {
                poses.push(GraspPose::new(x as f64, y as f64, theta));
            }
        }
    }
    let mut rng = Rng::new(seed);
    for i in (1..poses.len()).rev() {
        poses.swap(i, rng.below(i + 1));
    }
    let mut nms = multigrasp::Suppressor::new(multigrasp::DEFAULT_NMS_DEG);
    let mut kept = Vec::new();
    for p in poses {
        if kept.len() == top_k {
            break;
        }
        if nms.admit(p, multigrasp::plate_px(shot, p.x, p.y)) {
            kept.push(p);
        }
    }
    Ok(kept)
}

/// One returned grasp as [`detection_quality`] judged it, for a closer look at which were wrong.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JudgedGrasp {
    /// The grasp, its fields inline (`x`, `y`, `theta`).
    #[serde(flatten)]
    pub pose: GraspPose,
    /// The network's score, where the detector has one.
    pub score: Option<f32>,
    /// Correct: positive under SPEC §3 on the noise-free depth within 2 px and 10°.
    pub correct: bool,
}

/// One scene's grasps from one detector, best first, each judged.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SceneGrasps {
    /// The scene's id in the store.
    pub scene: i64,
    /// Its folder in the scene tree.
    pub folder: String,
    /// Its display name.
    pub name: String,
    /// Its grasps in the detector's order.
    pub grasps: Vec<JudgedGrasp>,
}

/// Detection quality on the scenes of `store` that have a noise-free depth, for each detector
/// (SPEC §9), and, if `keep` names one of them by index, its judged grasps scene by scene.
pub fn detection_quality(
    store: &Store,
    model: &Model,
    scene_ids: &[i64],
    detectors: &[(String, Detector)],
    keep: Option<usize>,
) -> Result<(Vec<DetectionQuality>, Vec<SceneGrasps>), EvalError> {
    let mut kept: Vec<SceneGrasps> = Vec::new();
    let mut out: Vec<DetectionQuality> =
        detectors.iter().map(|(name, _)| DetectionQuality { name: name.clone(), ..Default::default() }).collect();
    let mut elapsed = vec![0.0f64; detectors.len()];
    let mut scored: Vec<Vec<(f32, bool)>> = vec![Vec::new(); detectors.len()];
    for &id in scene_ids {
        let info = store.scene(id)?;
        let Some(clean) = store.clean_depth(&info)? else { continue };
        let images = store.scene_images(&info)?;
        let shot = Shot { depth: &images.depth, ir: images.ir.as_ref(), fx: info.fx, gripper: Gripper::default() };
        let gt = ground_truth::Params { fx: info.fx, ..Default::default() };
        let detect_err = |e: multigrasp::DetectError| EvalError::Detect { scene: id, source: e };
        let reference = Reference::new(&clean, &gt).map_err(|e| detect_err(e.into()))?;
        for (k, (_, detector)) in detectors.iter().enumerate() {
            let started = std::time::Instant::now();
            let found = detector.find_scored(model, &shot, id as u64).map_err(detect_err)?;
            elapsed[k] += started.elapsed().as_secs_f64() * 1e3;
            let grasps: Vec<GraspPose> = found.iter().map(|f| f.0).collect();
            let mut hits = reference.hits(&grasps);
            for (f, h) in found.iter().zip(&hits) {
                if let Some(score) = f.1 {
                    scored[k].push((score, h.is_some()));
                }
            }
            if keep == Some(k) {
                let grasps = found
                    .iter()
                    .zip(&hits)
                    .map(|(&(pose, score), h)| JudgedGrasp { pose, score, correct: h.is_some() })
                    .collect();
                kept.push(SceneGrasps { scene: id, folder: info.folder.clone(), name: info.name.clone(), grasps });
            }
            if detector.needs_reference() {
                let right: Vec<bool> = hits.iter().map(Option::is_some).collect();
                hits = right_first(&hits, &right);
            }
            score_hits(&mut out[k], &reference, &hits);
        }
    }
    for ((q, ms), scored) in out.iter_mut().zip(elapsed).zip(&scored) {
        q.ms_per_scene = if q.scenes == 0 { 0.0 } else { ms / q.scenes as f64 };
        q.score_roc_area = roc_area(scored);
    }
    Ok((out, kept))
}

/// The detection measures as a table.
pub fn format_detection(rows: &[DetectionQuality]) -> String {
    let mut out = String::new();
    let scenes = rows.first().map_or(0, |r| r.scenes);
    let _ = writeln!(
        out,
        "Detection on {scenes} scenes against the noise-free depth (SPEC §9: correct within 2 px and 10°):"
    );
    let _ =
        writeln!(out, "| detector | P@1 | P@5 | P@10 | precision | coverage | returned | score ROC area | ms/scene |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} ({} of {}) | {} | {} | {:.0} |",
            r.name,
            r.precision_at(0),
            r.precision_at(1),
            r.precision_at(2),
            r.precision(),
            r.coverage(),
            r.covered.0,
            r.covered.1,
            r.returned,
            r.score_roc_area.map_or("–".to_string(), |a| format!("{a:.2}")),
            r.ms_per_scene
        );
    }
    out
}

/// Of the `k` best grasps on a real frame, how many lie on an object: their centre at least
/// [`ON_OBJECT_M`] nearer than the empty bin `background` there (SPEC §9).
pub fn on_objects(
    shot: &Shot,
    background: &crate::imaging::DepthImage,
    grasps: &[GraspPose],
    k: usize,
) -> (usize, usize) {
    let top = &grasps[..k.min(grasps.len())];
    let on = top
        .iter()
        .filter(|g| {
            let z = crate::patch::center_depth(shot.depth, g.x, g.y);
            let b = crate::patch::center_depth(background, g.x, g.y);
            matches!((z, b), (Some(z), Some(b)) if b - z >= ON_OBJECT_M)
        })
        .count();
    (on, top.len())
}

/// How much nearer than the empty bin a grasp centre must be to lie on an object, metres.
pub const ON_OBJECT_M: f64 = 0.015;

/// Poses per scene of the balanced accuracy unless told otherwise: half positive, half negative.
pub const DEFAULT_BALANCED_POSES: usize = 200;
/// Thresholds of the balanced accuracy (SPEC §9): 0.5, and the thesis's 0.9.
pub const BALANCED_THRESHOLDS: [f64; 2] = [0.5, 0.9];

/// Counts of the balanced accuracy at one threshold.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct BalancedCounts {
    /// The threshold on the success probability.
    pub threshold: f64,
    /// Positives scored at or above the threshold.
    pub tp: u64,
    /// Positives scored below it.
    pub fn_: u64,
    /// Negatives scored below it.
    pub tn: u64,
    /// Negatives scored at or above it.
    pub fp: u64,
    /// Hard negatives (within 6 px of a positive) scored below it.
    pub hard_tn: u64,
    /// Hard negatives.
    pub hard: u64,
}

impl BalancedCounts {
    /// Recall of the positives.
    pub fn recall(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fn_).max(1) as f64
    }
    /// Specificity: the share of negatives scored below the threshold.
    pub fn specificity(&self) -> f64 {
        self.tn as f64 / (self.tn + self.fp).max(1) as f64
    }
    /// The mean of recall and specificity.
    pub fn balanced_accuracy(&self) -> f64 {
        (self.recall() + self.specificity()) / 2.0
    }
    /// Specificity on the hard negatives alone.
    pub fn hard_specificity(&self) -> f64 {
        self.hard_tn as f64 / self.hard.max(1) as f64
    }
    fn add(&mut self, o: &Self) {
        self.tp += o.tp;
        self.fn_ += o.fn_;
        self.tn += o.tn;
        self.fp += o.fp;
        self.hard_tn += o.hard_tn;
        self.hard += o.hard;
    }
}

/// Pixels around a pose's centre searched for a reading when telling whether the sensor saw
/// it: the window a patch's reference depth starts from (`patch`).
pub const CENTRE_READ_PX: i64 = 2;

/// One scene's share of a [`Balanced`] row, at the first of [`BALANCED_THRESHOLDS`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SceneBalanced {
    /// The scene.
    pub scene: i64,
    /// Its name.
    pub name: String,
    /// Its counts at 0.5.
    pub counts: BalancedCounts,
    /// Its positives with no sensor reading within [`CENTRE_READ_PX`] of their centre: grasps
    /// on parts the sensor lost.
    pub unread_positives: u64,
    /// Those of them scored below 0.5.
    pub unread_missed: u64,
}

/// The balanced accuracy of one folder (or of all, `folder` "all").
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Balanced {
    /// The scene-tree folder (a world family when imported by family).
    pub folder: String,
    /// Scenes with a noise-free depth measured.
    pub scenes: usize,
    /// Counts at each of [`BALANCED_THRESHOLDS`].
    pub counts: [BalancedCounts; 2],
    /// Positives with no sensor reading within [`CENTRE_READ_PX`] of their centre.
    pub unread_positives: u64,
    /// The balanced accuracy at 0.5 as a 95 % interval over [`BOOTSTRAP_REPLICATES`]
    /// resamplings of the scenes (a family's figure rests on a few scenes, and one whose only
    /// graspable part the sensor lost moves it by points); `None` under two scenes.
    pub interval: Option<[f64; 2]>,
    /// The area under the ROC curve of its poses' scores ([`roc_area`]): how well the scores
    /// separate positives from negatives at any threshold, so a shortfall at 0.5 that a
    /// threshold elsewhere would mend shows as a high area; `None` without both classes.
    pub roc_area: Option<f64>,
    /// Each scene's counts at 0.5, in the order measured (scenes that drew poses); empty in the
    /// "all" row, whose scenes are its folders'.
    pub per_scene: Vec<SceneBalanced>,
}

impl Balanced {
    /// The 95 % scene-bootstrap interval of the balanced accuracy at 0.5 of `per_scene`
    /// (seeded, so a report always gives the same); `None` under two scenes.
    fn bootstrap(per_scene: &[&SceneBalanced]) -> Option<[f64; 2]> {
        let n = per_scene.len();
        if n < 2 {
            return None;
        }
        let mut rng = Rng::new(0xBA1A_5EED);
        let mut v: Vec<f64> = (0..BOOTSTRAP_REPLICATES)
            .map(|_| {
                let mut c = BalancedCounts::default();
                for _ in 0..n {
                    c.add(&per_scene[rng.below(n)].counts);
                }
                c.balanced_accuracy()
            })
            .collect();
        Some(percentile_bounds(&mut v))
    }
}

/// The 2.5th and 97.5th percentiles of `v` (sorted here): a 95 % bootstrap interval.
fn percentile_bounds(v: &mut [f64]) -> [f64; 2] {
    v.sort_by(f64::total_cmp);
    let last = v.len().saturating_sub(1) as f64;
    [v[(0.025 * last).round() as usize], v[(0.975 * last).round() as usize]]
}

/// How [`balanced_accuracy`] measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BalancedOptions {
    /// Poses drawn per scene, half positive ([`DEFAULT_BALANCED_POSES`]).
    pub poses_per_scene: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Score the poses on the noise-free depth instead of the sensor's (the IR stays the
    /// sensor's): the same poses, so the difference is what the sensor costs, and what is
    /// left is what the parts' shapes cost.
    pub noise_free_depth: bool,
    /// Return every drawn pose with its score and class ([`ScenePoses`]).
    pub keep_poses: bool,
}

impl BalancedOptions {
    /// The default draw of `seed` on the sensor depth, keeping no poses.
    pub fn new(seed: u64) -> Self {
        Self { poses_per_scene: DEFAULT_BALANCED_POSES, seed, noise_free_depth: false, keep_poses: false }
    }
}

/// One pose of the balanced accuracy, as scored and classed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JudgedPose {
    /// The pose as drawn, its fields inline (`x`, `y`, `theta`, `positive`, `hard`).
    #[serde(flatten)]
    pub drawn: Drawn,
    /// The network's success probability.
    pub score: f32,
    /// Its exact robustness (`ExactLabels::robustness`): 0 for a negative.
    pub robustness: f64,
    /// A positive with no reading within [`CENTRE_READ_PX`] of its centre on the depth scored.
    pub unread: bool,
}

/// One scene's poses of the balanced accuracy, in the order drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScenePoses {
    /// The scene's id in the store.
    pub scene: i64,
    /// Its folder in the scene tree.
    pub folder: String,
    /// Its display name.
    pub name: String,
    /// Its poses.
    pub poses: Vec<JudgedPose>,
}

/// The classifier's balanced accuracy on poses sampled by exact geometry (SPEC §9), per folder
/// and over all: on each scene of `scene_ids` with a noise-free depth, `poses_per_scene`
/// poses from `ExactLabels::balanced_poses` (half positive; half the negatives within 6 px of a
/// positive), each scored as `/classify` scores it (a patch sized and centred on it, on the
/// sensor depth and IR, or the noise-free depth as `opts` says). Deterministic per `seed`.
/// `progress(done, total)` follows the scenes. With `opts.keep_poses` each scene's poses come
/// back too, for a closer look at which were missed.
pub fn balanced_accuracy(
    store: &Store,
    model: &Model,
    scene_ids: &[i64],
    opts: &BalancedOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<(Vec<Balanced>, Vec<ScenePoses>), EvalError> {
    let (poses_per_scene, seed) = (opts.poses_per_scene, opts.seed);
    let mut kept: Vec<ScenePoses> = Vec::new();
    // Each folder's row, and its poses' (score, positive) pairs for the ROC area.
    let mut by_folder: BTreeMap<String, (Balanced, Vec<(f32, bool)>)> = BTreeMap::new();
    let empty = |folder: &str| Balanced {
        folder: folder.to_string(),
        scenes: 0,
        counts: BALANCED_THRESHOLDS.map(|threshold| BalancedCounts { threshold, ..Default::default() }),
        ..Default::default()
    };
    for (done, &id) in scene_ids.iter().enumerate() {
        let info = store.scene(id)?;
        let Some(clean) = store.clean_depth(&info)? else {
            progress(done + 1, scene_ids.len());
            continue;
        };
        let images = store.scene_images(&info)?;
        let gt = ground_truth::Params { fx: info.fx, ..Default::default() };
        let exact = ExactLabels::new(&clean, &gt, Tolerance::default())
            .map_err(|e| EvalError::Exact { scene: id, source: e })?;
        let mut rng = Rng::new(seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xBA1A_7CED);
        let half = poses_per_scene / 2;
        let drawn = exact.balanced_poses(half, poses_per_scene - half, &mut rng);
        let depth = if opts.noise_free_depth { &clean } else { &images.depth };
        let shot = Shot { depth, ir: images.ir.as_ref(), fx: info.fx, gripper: Gripper::default() };
        let poses: Vec<GraspPose> = drawn.iter().map(|d| d.pose).collect();
        let scores =
            crate::scoring::classify(model, &shot, &poses).map_err(|e| EvalError::Model { scene: id, source: e })?;
        let (row, scored) = by_folder.entry(info.folder.clone()).or_insert_with(|| (empty(&info.folder), Vec::new()));
        row.scenes += 1;
        scored.extend(drawn.iter().zip(&scores).map(|(d, &p)| (p, d.positive)));
        let unread: Vec<bool> =
            drawn.iter().map(|d| d.positive && !depth.reads_within(d.pose.x, d.pose.y, CENTRE_READ_PX)).collect();
        if opts.keep_poses {
            let poses = drawn
                .iter()
                .zip(&scores)
                .zip(&unread)
                .map(|((&drawn, &score), &unread)| JudgedPose {
                    drawn,
                    score,
                    robustness: exact.robustness(drawn.pose.x, drawn.pose.y, drawn.pose.theta),
                    unread,
                })
                .collect();
            kept.push(ScenePoses { scene: id, folder: info.folder.clone(), name: info.name.clone(), poses });
        }
        let unread_positives = unread.iter().filter(|&&u| u).count() as u64;
        let unread_missed =
            unread.iter().zip(&scores).filter(|&(&u, &p)| u && (p as f64) < BALANCED_THRESHOLDS[0]).count() as u64;
        row.unread_positives += unread_positives;
        let mut mine = BALANCED_THRESHOLDS.map(|threshold| BalancedCounts { threshold, ..Default::default() });
        for c in &mut mine {
            for (d, &p) in drawn.iter().zip(&scores) {
                let yes = p as f64 >= c.threshold;
                match (d.positive, yes) {
                    (true, true) => c.tp += 1,
                    (true, false) => c.fn_ += 1,
                    (false, false) => c.tn += 1,
                    (false, true) => c.fp += 1,
                }
                if !d.positive && d.hard {
                    c.hard += 1;
                    c.hard_tn += u64::from(!yes);
                }
            }
        }
        for (total, c) in row.counts.iter_mut().zip(&mine) {
            total.add(c);
        }
        let counts = mine[0];
        // A scene without a positive draws no pose: it has no balanced accuracy of its own.
        if !drawn.is_empty() {
            row.per_scene.push(SceneBalanced {
                scene: id,
                name: info.name.clone(),
                counts,
                unread_positives,
                unread_missed,
            });
        }
        progress(done + 1, scene_ids.len());
    }
    let (mut rows, scored): (Vec<Balanced>, Vec<Vec<(f32, bool)>>) = by_folder.into_values().unzip();
    for (r, scored) in rows.iter_mut().zip(&scored) {
        r.interval = Balanced::bootstrap(&r.per_scene.iter().collect::<Vec<_>>());
        r.roc_area = roc_area(scored);
    }
    if rows.len() > 1 {
        let mut all = empty("all");
        for r in &rows {
            all.scenes += r.scenes;
            all.unread_positives += r.unread_positives;
            for k in 0..BALANCED_THRESHOLDS.len() {
                all.counts[k].add(&r.counts[k]);
            }
        }
        all.interval = Balanced::bootstrap(&rows.iter().flat_map(|r| &r.per_scene).collect::<Vec<_>>());
        all.roc_area = roc_area(&scored.concat());
        rows.push(all);
    }
    Ok((rows, kept))
}

/// The balanced accuracy as a table, one row per folder.
pub fn format_balanced(rows: &[Balanced]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Balanced accuracy on poses sampled by exact geometry (SPEC §9: half the negatives within 6 px of a positive):"
    );
    let _ = writeln!(
        out,
        "| folder | scenes | poses | BA@0.5 | recall@0.5 | specificity@0.5 | hard spec.@0.5 | BA@0.9 | recall@0.9 | specificity@0.9 | BA@0.5, 95 % over scenes | ROC area | positives unread |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let (a, b) = (&r.counts[0], &r.counts[1]);
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {:.3} |",
            r.folder,
            r.scenes,
            a.tp + a.fn_ + a.tn + a.fp,
            a.balanced_accuracy(),
            a.recall(),
            a.specificity(),
            a.hard_specificity(),
            b.balanced_accuracy(),
            b.recall(),
            b.specificity(),
            r.interval.map_or("–".to_string(), |[lo, hi]| format!("{lo:.3}–{hi:.3}")),
            r.roc_area.map_or("–".to_string(), |a| format!("{a:.4}")),
            r.unread_positives as f64 / (a.tp + a.fn_).max(1) as f64,
        );
    }
    let _ = writeln!(
        out,
        "(ROC area: the chance that a positive outscores a negative, at any threshold; positives unread: the share \
         of positives with no sensor reading within {CENTRE_READ_PX} px of their centre, on parts the sensor lost)"
    );
    out
}

/// Each scene's balanced accuracy at 0.5, one row per scene, worst first: where a folder's
/// figure comes from.
pub fn format_balanced_scenes(rows: &[Balanced]) -> String {
    let mut scenes: Vec<(&str, &SceneBalanced)> =
        rows.iter().flat_map(|r| r.per_scene.iter().map(move |s| (r.folder.as_str(), s))).collect();
    scenes.sort_by(|a, b| a.1.counts.balanced_accuracy().total_cmp(&b.1.counts.balanced_accuracy()));
    let mut out = String::new();
    let _ = writeln!(out, "Balanced accuracy at 0.5 per scene, worst first:");
    let _ = writeln!(
        out,
        "| scene | name | folder | BA@0.5 | recall@0.5 | specificity@0.5 | positives | missed | missed unread |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for (folder, s) in scenes {
        let c = &s.counts;
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {} | {} | {} |",
            s.scene,
            s.name,
            folder,
            c.balanced_accuracy(),
            c.recall(),
            c.specificity(),
            c.tp + c.fn_,
            c.fn_,
            s.unread_missed,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn roc_area_is_the_chance_a_correct_grasp_outscores_a_wrong_one() {
        use super::roc_area;
        assert_eq!(roc_area(&[(0.9, true), (0.8, true), (0.2, false)]), Some(1.0));
        assert_eq!(roc_area(&[(0.1, true), (0.8, false), (0.9, false)]), Some(0.0));
        assert_eq!(roc_area(&[(0.5, true), (0.5, false)]), Some(0.5));
        // One of two correct ones beats the wrong one, the other ties with it.
        assert_eq!(roc_area(&[(0.9, true), (0.4, true), (0.4, false)]), Some(0.75));
        assert_eq!(roc_area(&[(0.9, true)]), None);
    }

    #[test]
    fn the_balanced_interval_resamples_scenes() {
        use super::{Balanced, BalancedCounts, SceneBalanced};
        let scene = |tp, fn_, tn, fp| SceneBalanced {
            counts: BalancedCounts { threshold: 0.5, tp, fn_, tn, fp, ..Default::default() },
            ..Default::default()
        };
        assert_eq!(Balanced::bootstrap(&[&scene(9, 1, 8, 2)]), None);
        // Alike scenes leave nothing to resample.
        let [lo, hi] = Balanced::bootstrap(&[&scene(9, 1, 8, 2), &scene(9, 1, 8, 2)]).unwrap();
        assert!((lo - 0.85).abs() < 1e-12 && (hi - 0.85).abs() < 1e-12, "{lo} {hi}");
        // A perfect and a hopeless scene: the interval reaches from near one to near the other.
        let (good, bad) = (scene(10, 0, 10, 0), scene(0, 10, 0, 10));
        let [lo, hi] = Balanced::bootstrap(&[&good, &bad, &good]).unwrap();
        assert!(lo < 0.5 && hi == 1.0, "{lo} {hi}");
    }

    #[test]
    fn the_best_order_puts_correct_grasps_first_and_keeps_each_group_in_order() {
        let order = super::right_first(&[1, 2, 3, 4, 5], &[false, true, false, true, true]);
        assert_eq!(order, vec![2, 4, 5, 1, 3]);
    }

    use super::*;

    /// A scene whose Table 3.1 counts at 0.9 are `tp`, `fp`, `fn_`, `tn` (Table 3.2: all right).
    fn scene(id: i64, tp: u64, fp: u64, fn_: u64, tn: u64) -> SceneCounts {
        let c = Counts { tp, fp, tn, fn_, fp_error_deg: 10.0 * fp as f64 };
        let neg = Counts { tn: 100, ..Default::default() };
        SceneCounts { scene: id, positive: [c; 3], negative: [neg; 3] }
    }

    fn report(scenes: Vec<SceneCounts>) -> Report {
        Report { per_scene: scenes, ..Default::default() }
    }

    #[test]
    fn per_scene_counts_sum_to_the_tables() {
        let mut r = Report::default();
        let a = [Counts { tp: 3, fp: 1, ..Default::default() }; 3];
        let b = [Counts { tn: 5, fn_: 2, ..Default::default() }; 3];
        r.add(7, true, &a);
        r.add(7, false, &b);
        r.add(9, true, &a);
        assert_eq!(r.per_scene.iter().map(|s| s.scene).collect::<Vec<_>>(), [7, 9]);
        assert_eq!(r.per_scene[0].positive[2].tp, 3);
        assert_eq!(r.per_scene[0].negative[2].tn, 5);
        assert_eq!(r.positive[2].tp, 6);
        assert_eq!(r.patches, (2, 1));
    }

    #[test]
    fn identical_scenes_give_a_point_interval() {
        let r = report((0..10).map(|i| scene(i, 60, 40, 20, 80)).collect());
        let i = r.interval_09(None).expect("scenes");
        assert_eq!(i.precision, [0.6, 0.6]);
        assert_eq!(i.recall, [0.75, 0.75]);
        assert_eq!(i.accuracy, [0.7, 0.7]);
        assert_eq!(i.negative_accuracy, [1.0, 1.0]);
        assert_eq!(i.beats_thesis, None);
        assert!(report(Vec::new()).interval_09(None).is_none());
    }

    #[test]
    fn differing_scenes_widen_the_interval_and_the_thesis_is_beaten_only_as_often_as_resampled() {
        // Half the scenes at precision 0.9, half at 0.5: the pooled 0.7 lies inside a wide interval.
        let r = report(
            (0..20).map(|i| if i % 2 == 0 { scene(i, 90, 10, 10, 90) } else { scene(i, 50, 50, 10, 90) }).collect(),
        );
        let i = r.interval_09(Some([0.7, 0.5, 0.5, 30.0, 0.9])).expect("scenes");
        assert!(i.precision[0] < 0.66 && i.precision[1] > 0.74, "{:?}", i.precision);
        assert!(i.precision[0] > 0.5 && i.precision[1] < 0.9, "{:?}", i.precision);
        // Recall, accuracy, error and negatives always beat this row; precision 0.7 about half the time.
        let b = i.beats_thesis.expect("a thesis row");
        assert!(b > 0.3 && b < 0.7, "{b}");
        let easy = r.interval_09(Some([0.4, 0.5, 0.5, 30.0, 0.9])).expect("scenes");
        assert_eq!(easy.beats_thesis, Some(1.0));
        let hard = r.interval_09(Some([0.95, 0.5, 0.5, 30.0, 0.9])).expect("scenes");
        assert_eq!(hard.beats_thesis, Some(0.0));
    }
}
