//! `grasplab dataset` and `grasplab eval`: training data out of a store, and a model measured
//! on its held-out scenes.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use grasplab::dataset::{self, LabelRule, Options, Selection};
use grasplab::evaluate::{self, Detector};
use grasplab::exact::Tolerance;
use grasplab::gripper::Gripper;
use grasplab::imaging::{self, Limits};
use grasplab::multigrasp::{self, HolePolicy, Method, Ranking};
use grasplab::patch::{DepthNorm, Shot};
use grasplab::progress::Progress;

use super::args::{CameraArgs, DataArgs, ScoringModelArgs};
use super::{CliError, Context, read, write};

/// The split of scenes into training and validation (as `dataset` and `eval` share it).
#[derive(Args)]
struct SplitArgs {
    /// Fraction of scenes held out for validation.
    #[arg(long, default_value_t = Options::default().val_fraction)]
    val_fraction: f64,
    /// Seed of the split and of the random patches.
    #[arg(long, default_value_t = Options::default().seed)]
    seed: u64,
}

impl SplitArgs {
    fn check(&self) -> Result<(), CliError> {
        if !(0.0..1.0).contains(&self.val_fraction) {
            return Err(CliError::msg(format!("--val-fraction must be in [0, 1), got {}", self.val_fraction)));
        }
        Ok(())
    }
}

/// Which folders' scenes take part (as `dataset` and `eval` share it).
#[derive(Args)]
struct SelectionArgs {
    /// Only scenes in these folders, comma-separated. A name selects a folder that is the name,
    /// lies under it, or ends in it (`links` selects `synth/links`).
    #[arg(long, value_delimiter = ',')]
    folders: Vec<String>,
    /// Leave out the scenes of this folder (repeatable; named as for --folders), e.g. to train
    /// without one family. The split is drawn before, so held-out scenes stay held out.
    #[arg(long = "exclude-folder")]
    exclude_folder: Vec<String>,
}

impl From<&SelectionArgs> for Selection {
    fn from(a: &SelectionArgs) -> Self {
        Selection { folders: a.folders.clone(), exclude: a.exclude_folder.clone() }
    }
}

/// Flags of `grasplab dataset`.
#[derive(Args)]
pub struct DatasetArgs {
    #[command(flatten)]
    data: DataArgs,
    /// Output folder (index.json, train/, val/).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    split: SplitArgs,
    /// Poses kept per patch.
    #[arg(long, default_value_t = Options::default().max_poses)]
    max_poses: usize,
    /// Background patches per scene with a noise-free depth: anywhere in the image (beyond
    /// SPEC §5; 0 = none).
    #[arg(long, default_value_t = Options::default().background)]
    background: usize,
    /// Centred patches per scene with a noise-free depth (exact rule): each sized and centred on
    /// one pose as `/classify` cuts it, the poses drawn as the classifier's balanced accuracy
    /// draws them (0 = none).
    #[arg(long, default_value_t = Options::default().centred)]
    centred: usize,
    /// Proposed patches per scene with a noise-free depth (exact rule): each centred on a pose
    /// the processor finds positive on the sensor depth, classed by exact geometry.
    #[arg(long, default_value_t = Options::default().proposed)]
    proposed: usize,
    /// How poses of scenes with a noise-free depth are classed: `exact` (default: SPEC §3 on
    /// the noise-free depth within --within-px / --within-deg, every pose) or `spec5` (SPEC §5's
    /// ±π/12 label rule, the export as it was). Scenes without one always use SPEC §5.
    #[arg(long, value_parser = ["exact", "spec5"])]
    label_rule: Option<String>,
    /// Tolerance of the exact rule, pixels.
    #[arg(long, default_value_t = Tolerance::default().px)]
    within_px: f64,
    /// Tolerance of the exact rule, degrees.
    #[arg(long, default_value_t = Tolerance::default().deg)]
    within_deg: f64,
    /// Also export the scenes without labels that have a noise-free depth (e.g. another
    /// renderer's, imported without labels): their background, centred and proposed patches,
    /// classed by exact geometry (exact rule only).
    #[arg(long)]
    unlabelled: bool,
    /// Also write each patch's depth channel cut from the noise-free depth
    /// (`patches_noise_free.npy`), for training that pairs the sensor's depth with the truth.
    #[arg(long)]
    noise_free_pairs: bool,
    #[command(flatten)]
    selection: SelectionArgs,
    /// How the patches' depth is normalised: `relative-40mm` (default: metric, relative to the
    /// crop centre) or `min-max` (SPEC §5, per patch).
    #[arg(long, default_value = Options::default().depth_norm.name(), value_parser = ["relative-40mm", "min-max"])]
    depth_norm: String,
}

impl TryFrom<&DatasetArgs> for Options {
    type Error = CliError;

    fn try_from(a: &DatasetArgs) -> Result<Self, CliError> {
        a.split.check()?;
        if !(a.within_px.is_finite() && a.within_px >= 0.0 && a.within_deg.is_finite() && a.within_deg >= 0.0) {
            return Err(CliError::msg("--within-px and --within-deg must be finite and ≥ 0"));
        }
        Ok(Options {
            val_fraction: a.split.val_fraction,
            seed: a.split.seed,
            max_poses: a.max_poses,
            background: a.background,
            centred: a.centred,
            proposed: a.proposed,
            rule: a.label_rule.as_deref().and_then(LabelRule::from_name).unwrap_or_default(),
            tolerance: Tolerance { px: a.within_px, deg: a.within_deg },
            selection: Selection::from(&a.selection),
            depth_norm: DepthNorm::from_name(&a.depth_norm).unwrap_or_default(),
            unlabelled: a.unlabelled,
            noise_free_pairs: a.noise_free_pairs,
            ..Default::default()
        })
    }
}

/// Runs `grasplab dataset`.
pub fn dataset(a: DatasetArgs) -> Result<(), CliError> {
    let opts = Options::try_from(&a)?;
    let store = a.data.open()?;
    let mut bar: Option<Progress> = None;
    let s = dataset::export(&store, &a.out, &opts, |d, t| {
        bar.get_or_insert_with(|| Progress::new("scenes", t)).set(d);
    })
    .plain()?;
    if let Some(bar) = bar {
        bar.finish();
    }
    println!(
        "train: {} scenes, {} patches, {} poses; val: {} scenes, {} patches, {} poses → {}",
        s.train_scenes.len(),
        s.train.0,
        s.train.1,
        s.val_scenes.len(),
        s.val.0,
        s.val.1,
        a.out.display()
    );
    Ok(())
}

/// Flags of `grasplab eval`.
#[derive(Args)]
pub struct EvalArgs {
    #[command(flatten)]
    data: DataArgs,
    /// Model name (a file MODELS/NAME.onnx with its card NAME.json).
    #[arg(long)]
    model: String,
    #[command(flatten)]
    models: ScoringModelArgs,
    /// Every labelled scene (for a store never trained on), not only the validation split.
    #[arg(long)]
    all: bool,
    // The split's validation fraction and seed, as given to `dataset`.
    #[command(flatten)]
    split: SplitArgs,
    #[command(flatten)]
    selection: SelectionArgs,
    /// Poses per scene with a noise-free depth for the balanced accuracy on poses sampled by
    /// exact geometry (half positive; 0 = skip it).
    #[arg(long, default_value_t = evaluate::DEFAULT_BALANCED_POSES)]
    balanced_poses: usize,
    /// Also print the balanced accuracy of each scene, worst first.
    #[arg(long)]
    per_scene: bool,
    /// Also write every pose of the balanced accuracy as JSON lines, a scene a line
    /// (`{scene, folder, name, poses: [{x, y, theta, score, positive, hard, robustness, unread}]}`),
    /// to see which were missed and where.
    #[arg(long)]
    poses_json: Option<PathBuf>,
    /// Score the balanced accuracy's poses on the noise-free depth in place of the sensor's (the
    /// IR stays the sensor's): the same poses, so what changes is what the sensor costs, and what
    /// is left is what the parts' shapes cost. The thesis's tables and detection read the sensor
    /// depth, so this needs --no-tables and excludes --multigrasp.
    #[arg(long, requires = "no_tables", conflicts_with = "multigrasp")]
    noise_free_depth: bool,
    /// Also write the report as JSON (the tables' counts, and `balanced`: one row per folder).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also measure grasp detection against the exact geometry of scenes with a noise-free
    /// depth (synthetic): P@1, P@5, P@10, precision and coverage per method (SPEC §9).
    #[arg(long)]
    multigrasp: bool,
    /// With --multigrasp, also write the default method's grasps of every scene as JSON lines
    /// (`{scene, folder, name, grasps: [{x, y, theta, score, correct}]}`, best first), to see
    /// which were wrong and where.
    #[arg(long, requires = "multigrasp")]
    grasps_json: Option<PathBuf>,
    /// Skip the thesis's tables (both protocols), e.g. to measure detection alone.
    #[arg(long)]
    no_tables: bool,
    /// Instead of the store, measure detection on this real depth frame: the share of the 10
    /// best grasps that lie on an object (needs --background-depth).
    #[arg(long, requires = "background_depth")]
    frame: Option<PathBuf>,
    /// The empty bin of --frame, the same camera and units.
    #[arg(long, requires = "frame")]
    background_depth: Option<PathBuf>,
    /// The camera of --frame.
    #[command(flatten)]
    camera: CameraArgs,
}

/// The detectors `eval` compares: the baseline, the thesis's method, and the exact method's
/// rankings and hole policies.
fn detectors() -> Vec<(String, Detector)> {
    let exact = |ranking: Ranking, holes: HolePolicy| multigrasp::Options { ranking, holes, ..Default::default() };
    let thesis = multigrasp::Options { method: Method::Thesis, ..Default::default() };
    let default = multigrasp::DEFAULT_HOLES;
    vec![
        ("ground truth on sensor depth (baseline)".into(), Detector::GroundTruthOnSensor),
        ("thesis (SPEC §8, threshold 0.5)".into(), Detector::Multigrasp(thesis)),
        (
            format!(
                "exact (default): rank network × robustness, holes share ≤ 0.3, edge margin {} px, parts ≥ {} mm² first",
                multigrasp::DEFAULT_EDGE_MARGIN_PX,
                multigrasp::DEFAULT_MIN_PART_AREA_MM2
            ),
            Detector::Multigrasp(exact(Ranking::Product, default)),
        ),
        (
            "exact (default), its grasps in the best order (the ceiling of any ranking)".into(),
            Detector::BestOrder(exact(Ranking::Product, default)),
        ),
        ("exact, rank network, holes share ≤ 0.3".into(), Detector::Multigrasp(exact(Ranking::Network, default))),
        ("exact, rank robustness, holes share ≤ 0.3".into(), Detector::Multigrasp(exact(Ranking::Geometry, default))),
        ("exact, holes free".into(), Detector::Multigrasp(exact(Ranking::Product, HolePolicy::Free))),
        ("exact, holes unknown".into(), Detector::Multigrasp(exact(Ranking::Product, HolePolicy::Unknown))),
        ("exact, holes share ≤ 0.15".into(), Detector::Multigrasp(exact(Ranking::Product, HolePolicy::Share(0.15)))),
        (
            "exact, no edge margin".into(),
            Detector::Multigrasp(multigrasp::Options { edge_margin: 0, ..exact(Ranking::Product, default) }),
        ),
        (
            "exact, small parts in the same rounds".into(),
            Detector::Multigrasp(multigrasp::Options { min_part_area_mm2: 0.0, ..exact(Ranking::Product, default) }),
        ),
    ]
}

/// The 10 best grasps of each detector on a real frame: how many lie on an object.
fn eval_frame(a: &EvalArgs, frame: &std::path::Path, background: &std::path::Path) -> Result<(), CliError> {
    let model = a.models.load(&a.model)?;
    let decode = |p: &std::path::Path| -> Result<imaging::DepthImage, CliError> {
        imaging::decode_depth(&read(p)?, a.camera.depth_scale, Limits::default()).context(p.display())
    };
    let (depth, empty) = (decode(frame)?, decode(background)?);
    imaging::check_same_size("background", empty.width, empty.height, &depth).plain()?;
    if model.needs_ir() {
        return Err(CliError::msg(format!("model {} reads IR; a depth frame needs a depth-only model", model.name)));
    }
    let shot = Shot { depth: &depth, ir: None, fx: a.camera.fx, gripper: Gripper::default() };
    println!("{}: the 10 best grasps on an object (≥ 15 mm nearer than the empty bin):", frame.display());
    for (name, detector) in detectors().into_iter().filter(|(_, d)| !d.needs_reference()) {
        let started = Instant::now();
        let grasps = detector.find(&model, &shot, 1).plain()?;
        let (on, of) = evaluate::on_objects(&shot, &empty, &grasps, 10);
        println!("  {name}: {on} of {of} ({:.0} ms)", started.elapsed().as_secs_f64() * 1e3);
    }
    Ok(())
}

/// Writes `items` to `path` as JSON lines, one item a line.
fn write_json_lines<T: serde::Serialize>(path: &std::path::Path, items: &[T]) -> Result<(), CliError> {
    let mut lines = String::new();
    for item in items {
        lines += &serde_json::to_string(item).context("cannot encode the JSON lines")?;
        lines.push('\n');
    }
    write(path, lines.as_bytes())
}

/// Runs `grasplab eval`.
pub fn eval(a: EvalArgs) -> Result<(), CliError> {
    if let (Some(frame), Some(background)) = (&a.frame, &a.background_depth) {
        return eval_frame(&a, frame, background);
    }
    a.split.check()?;
    let store = a.data.open()?;
    let model = a.models.load(&a.model)?;
    let selection = Selection::from(&a.selection);
    let split = dataset::selected_split(&store, a.split.val_fraction, a.split.seed, &selection).plain()?;
    let scenes: Vec<i64> = if a.all { split.scenes.iter().map(|s| s.id).collect() } else { split.val };
    // The measures on exact geometry need a noise-free depth, not labels: with --all they take every
    // selected scene (those without a noise-free depth are skipped there), e.g. another renderer's.
    let exact_scenes: Vec<i64> = if a.all {
        store.scenes().plain()?.into_iter().filter(|s| selection.admits(&s.folder)).map(|s| s.id).collect()
    } else {
        scenes.clone()
    };
    if exact_scenes.is_empty() {
        return Err(CliError::msg(format!(
            "{} has no labelled scene to evaluate (--all also measures unlabelled scenes by their noise-free depth)",
            a.data.data.display()
        )));
    }
    if scenes.is_empty() && !a.no_tables {
        eprintln!("no labelled scene: the thesis's tables are skipped, the measures on exact geometry follow");
    }
    let opts = Options { seed: a.split.seed, ..Default::default() };
    let thesis = evaluate::thesis_row(&a.model);
    // The row at 0.9 over scenes, in the thesis's protocol and as served: printed and in --json.
    let (tables, [interval_09, served_interval_09]) = if a.no_tables || scenes.is_empty() {
        (evaluate::Tables::default(), [None, None])
    } else {
        let started = Instant::now();
        let tables = evaluate::evaluate(&store, &model, &scenes, &opts).plain()?;
        let intervals = [tables.thesis.interval_09(thesis), tables.served.interval_09(thesis)];
        println!("{}", evaluate::format_tables(&a.model, &tables.thesis, intervals[0].as_ref()));
        println!(
            "\nThe same tables as served: one patch's grid poses per label (at most {} positions, every angle), each \
             scored as /classify scores it, on a patch sized and centred on the pose\n",
            evaluate::SERVED_POSITIONS
        );
        println!("{}", evaluate::format_tables(&a.model, &tables.served, intervals[1].as_ref()));
        println!("({:.1} s)", started.elapsed().as_secs_f64());
        (tables, intervals)
    };
    let mut balanced = Vec::new();
    if a.balanced_poses > 0 {
        let started = Instant::now();
        let mut bar = Progress::new("scenes", exact_scenes.len());
        let opts = evaluate::BalancedOptions {
            poses_per_scene: a.balanced_poses,
            noise_free_depth: a.noise_free_depth,
            keep_poses: a.poses_json.is_some(),
            ..evaluate::BalancedOptions::new(a.split.seed)
        };
        let poses;
        (balanced, poses) =
            evaluate::balanced_accuracy(&store, &model, &exact_scenes, &opts, |d, _| bar.set(d)).plain()?;
        bar.finish();
        if let Some(p) = &a.poses_json {
            write_json_lines(p, &poses)?;
        }
        if !balanced.is_empty() {
            if a.noise_free_depth {
                println!(
                    "(scored on each scene's noise-free depth in place of its sensor depth; the IR is the sensor's)"
                );
            }
            println!("{}", evaluate::format_balanced(&balanced));
            if a.per_scene {
                println!("{}", evaluate::format_balanced_scenes(&balanced));
            }
            println!("({:.1} s)", started.elapsed().as_secs_f64());
        }
    }
    let detection = if a.multigrasp {
        let detectors = detectors();
        // The method a request gets by default.
        let default = Detector::Multigrasp(multigrasp::Options::default());
        let keep = a.grasps_json.as_ref().and_then(|_| detectors.iter().position(|(_, d)| *d == default));
        let (rows, grasps) = evaluate::detection_quality(&store, &model, &exact_scenes, &detectors, keep).plain()?;
        println!("{}", evaluate::format_detection(&rows));
        if let Some(p) = &a.grasps_json {
            write_json_lines(p, &grasps)?;
        }
        rows
    } else {
        Vec::new()
    };
    if let Some(p) = &a.json {
        /// The JSON report: the tables' fields as before, the balanced accuracy and the tables as served beside.
        #[derive(serde::Serialize)]
        struct Json<'a> {
            #[serde(flatten)]
            report: &'a evaluate::Report,
            balanced: &'a [evaluate::Balanced],
            /// Whether `balanced` was scored on the noise-free depth (`--noise-free-depth`).
            noise_free_depth: bool,
            served: &'a evaluate::Report,
            /// The row at 0.9 as scene-bootstrap intervals, in the thesis's protocol and as served.
            interval_09: Option<evaluate::Interval>,
            served_interval_09: Option<evaluate::Interval>,
            /// With --multigrasp, one row per detector.
            detection: &'a [evaluate::DetectionQuality],
        }
        let json = Json {
            report: &tables.thesis,
            balanced: &balanced,
            noise_free_depth: a.noise_free_depth,
            served: &tables.served,
            interval_09,
            served_interval_09,
            detection: &detection,
        };
        write(p, serde_json::to_string_pretty(&json).context("cannot encode the report")?.as_bytes())?;
    }
    Ok(())
}
