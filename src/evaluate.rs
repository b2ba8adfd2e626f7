//! Evaluation of a served model on labelled scenes: the thesis's Tables 3.1 and 3.2
//! (SPEC §7), computed through tract on exactly the patches and poses of SPEC §5.

use std::fmt::Write as _;

use rayon::prelude::*;

use crate::classifier::Model;
use crate::dataset::{self, DatasetError, Options, Sample};
use crate::geometry::angle_diff;
use crate::rng::Rng;
use crate::store::Store;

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

/// Scores every pose of a sample, handing the model the channels it reads.
fn score_sample(model: &Model, s: &Sample) -> Result<Vec<f32>, crate::classifier::ClassifierError> {
    let size = crate::patch::INPUT_SIZE * crate::patch::INPUT_SIZE;
    let ir: Vec<f32> = s.pixels[..size].iter().map(|&v| v as f32).collect();
    let depth: Vec<f32> = s.pixels[size..].iter().map(|&v| v as f32).collect();
    let channels: Vec<&[f32]> =
        model.channels.iter().map(|c| if c == "ir" { ir.as_slice() } else { depth.as_slice() }).collect();
    let poses: Vec<(f32, f32, f32)> = s.poses.iter().map(|&(x, y, t, _)| (x, y, t)).collect();
    model.score(&channels, &poses)
}

/// Evaluates `model` on the given scenes of `store`, with every grid pose of every patch.
pub fn evaluate(store: &Store, model: &Model, scene_ids: &[i64], opts: &Options) -> Result<Report, DatasetError> {
    let mut report = Report { scenes: scene_ids.to_vec(), ..Default::default() };
    let opts = Options { max_poses: usize::MAX, ..opts.clone() };
    for &id in scene_ids {
        let scene = store.scene(id)?;
        let images = dataset::load_images(store, &scene)?;
        let (_, labels) = store.labels(id)?;
        let mut rng = Rng::new(opts.seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xE7A1);
        let samples: Vec<Sample> = labels
            .iter()
            .flat_map(|(_, l)| dataset::label_samples(&images, scene.fx, id, l, &opts, &mut rng))
            .collect();
        let counted: Vec<Result<(bool, [Counts; 3]), DatasetError>> = samples
            .par_iter()
            .map(|s| {
                let probs =
                    score_sample(model, s).map_err(|e| DatasetError::Scene { scene: id, detail: e.to_string() })?;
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

/// The tolerance of "truly graspable" in multigrasp's quality measure (issue: within 2 px and
/// 10°), also what background training patches are classed by (`dataset`).
pub const GRASPABLE_WITHIN_PX: f64 = 2.0;
/// See [`GRASPABLE_WITHIN_PX`].
pub const GRASPABLE_WITHIN_DEG: f64 = 10.0;

/// Whether a grasp is truly graspable: some pixel within `px` pixels and some angle within
/// `deg` degrees (1° steps) is positive under SPEC §3 on `clean` (the noise-free depth).
pub fn truly_graspable(
    clean: &crate::imaging::DepthImage,
    params: &crate::ground_truth::Params,
    g: &crate::multigrasp::Grasp,
    px: f64,
    deg: f64,
) -> bool {
    graspable_near(clean, params, g.x, g.y, g.theta, px, deg)
}

/// Whether the pose `(x, y, θ)` in image pixels is positive under SPEC §3 on `clean` at some
/// pixel within `px` pixels and some angle within `deg` degrees (1° steps).
pub fn graspable_near(
    clean: &crate::imaging::DepthImage,
    params: &crate::ground_truth::Params,
    gx: f64,
    gy: f64,
    gtheta: f64,
    px: f64,
    deg: f64,
) -> bool {
    let r = px.ceil() as i64;
    let (cx, cy) = (gx.round() as i64, gy.round() as i64);
    let steps = deg.floor() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (cx + dx, cy + dy);
            let near = ((x as f64 - gx).powi(2) + (y as f64 - gy).powi(2)).sqrt() <= px;
            if !near || x < 0 || y < 0 || x >= clean.width as i64 || y >= clean.height as i64 {
                continue;
            }
            for k in -steps..=steps {
                let theta = gtheta + (k as f64).to_radians();
                if crate::ground_truth::pose_positive(clean, params, x as u32, y as u32, theta) {
                    return true;
                }
            }
        }
    }
    false
}

/// Multigrasp's quality against exact geometry (issue: within 2 px and 10°): on each scene that
/// has a noise-free depth (`depth_clean`, synthetic scenes), runs multigrasp at each threshold
/// and checks every returned grasp with [`truly_graspable`].
pub fn multigrasp_quality(
    store: &Store,
    model: &Model,
    scene_ids: &[i64],
    thresholds: &[f64],
) -> Result<Vec<GraspQuality>, DatasetError> {
    let mut out: Vec<GraspQuality> =
        thresholds.iter().map(|&t| GraspQuality { threshold: t, ..Default::default() }).collect();
    for &id in scene_ids {
        let info = store.scene(id)?;
        let Some(clean) = dataset::load_clean(store, &info)? else { continue };
        let images = dataset::load_images(store, &info)?;
        let frame = crate::classifier::Frame {
            depth: &images.depth,
            ir: images.ir.as_ref(),
            fx: info.fx,
            gripper: crate::gripper::Gripper::default(),
        };
        let gt = crate::ground_truth::Params { fx: info.fx, ..Default::default() };
        for q in out.iter_mut() {
            let params = crate::multigrasp::Params { threshold: q.threshold as f32, ..Default::default() };
            let found = crate::multigrasp::run(model, &frame, &params)
                .map_err(|e| DatasetError::Scene { scene: id, detail: e.to_string() })?;
            q.returned += found.grasps.len();
            q.graspable += found
                .grasps
                .par_iter()
                .filter(|g| truly_graspable(&clean, &gt, g, GRASPABLE_WITHIN_PX, GRASPABLE_WITHIN_DEG))
                .count();
        }
    }
    Ok(out)
}
