//! The `grasplab` command line: a thin layer over the library.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use grasplab::gripper::Gripper;
use grasplab::ground_truth::{self, DEFAULT_ANGLE_STEP};
use grasplab::imaging::{self, Limits};
use grasplab::web;

/// Label grasps on IR-depth images, build training data, and serve grasp scores.
#[derive(Parser)]
#[command(name = "grasplab", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the ground-truth processor (SPEC §3) on one depth image.
    Gt(GtArgs),
    /// Serve the annotator and the API.
    Serve(ServeArgs),
    /// Load a folder of scenes (images + labels) into a store.
    Import(ImportArgs),
    /// Render synthetic bin scenes with exact labels.
    Synth(SynthArgs),
    /// Export training and validation patches from a store's labelled scenes (SPEC §5).
    Dataset(DatasetArgs),
    /// Evaluate a model through tract on held-out scenes: the thesis's Tables 3.1 and 3.2.
    Eval(EvalArgs),
    /// Score grasp poses on an image pair (what `POST /classify` does).
    Classify(ClassifyArgs),
    /// Find grasps all over an image pair (SPEC §8; what `POST /multigrasp` does).
    Multigrasp(MultigraspArgs),
    /// Copy a store with SQLite's online backup (safe while the server runs).
    Backup(BackupArgs),
    /// Run an ONNX model through tract on numpy inputs (patches [P, C, 224, 224], poses [P, N, 3]).
    ScoreNpy(ScoreNpyArgs),
}

/// The images, camera and model of an inference command.
#[derive(Args)]
struct FrameArgs {
    /// Depth image: 16-bit PNG of units, or .npy.
    #[arg(long)]
    depth: PathBuf,
    /// IR image (8- or 16-bit PNG); required by IR models.
    #[arg(long)]
    ir: Option<PathBuf>,
    /// Metres per depth unit.
    #[arg(long, default_value_t = 0.001)]
    depth_scale: f64,
    /// Focal length in pixels.
    #[arg(long, default_value_t = 475.0)]
    fx: f64,
    /// Model name (MODELS/NAME.onnx with its card).
    #[arg(long, default_value = "grasp-ir-depth")]
    model: String,
    /// Models folder.
    #[arg(long, default_value = "./models")]
    models: PathBuf,
}

#[derive(Args)]
struct ClassifyArgs {
    #[command(flatten)]
    frame: FrameArgs,
    /// JSON file of poses `[{"x", "y", "theta"}]` (pixels, radians).
    #[arg(long)]
    poses: PathBuf,
}

#[derive(Args)]
struct MultigraspArgs {
    #[command(flatten)]
    frame: FrameArgs,
    /// Success probability a pose needs to count.
    #[arg(long, default_value_t = 0.5)]
    threshold: f32,
    /// Distance between patch centres in pixels.
    #[arg(long, default_value_t = 40)]
    stride: u32,
    /// Offset of the first patch centre in pixels.
    #[arg(long, default_value_t = 20)]
    padding: u32,
    /// Skip the re-evaluation of 36 angles at each average position.
    #[arg(long)]
    no_reevaluate: bool,
    /// Print the grasps as JSON (as the server answers) instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the IR (or depth) image with the grasps drawn.
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Also write the network inputs of every patch as float32 .npy [P, C, 224, 224] (for
    /// running the same patches through another runtime, e.g. benches/peer/).
    #[arg(long)]
    save_patches: Option<PathBuf>,
}

#[derive(Args)]
struct EvalArgs {
    /// Data folder of the store.
    #[arg(long, env = "GRASPLAB_DATA", default_value = "./grasplab-data")]
    data: PathBuf,
    /// Model name (a file MODELS/NAME.onnx with its card NAME.json).
    #[arg(long)]
    model: String,
    /// Models folder.
    #[arg(long, default_value = "./models")]
    models: PathBuf,
    /// Every labelled scene (for a store never trained on), not only the validation split.
    #[arg(long)]
    all: bool,
    /// The split's validation fraction (as given to `dataset`).
    #[arg(long, default_value_t = 0.15)]
    val_fraction: f64,
    /// The split's and the patches' seed (as given to `dataset`).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the report as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also measure multigrasp against the exact geometry of scenes with a noise-free depth
    /// (synthetic): the fraction of returned grasps graspable within 2 px and 10°, at 0.5 and 0.7.
    #[arg(long)]
    multigrasp: bool,
}

#[derive(Args)]
struct BackupArgs {
    /// Data folder of the store.
    #[arg(long, env = "GRASPLAB_DATA", default_value = "./grasplab-data")]
    data: PathBuf,
    /// The backup file to write (must not exist). Restore: stop the server, copy it to
    /// DATA/grasplab.sqlite (removing any grasplab.sqlite-wal and -shm beside it), start.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct ScoreNpyArgs {
    /// The .onnx file (its card beside it).
    #[arg(long)]
    model: PathBuf,
    /// float32 [P, C, 224, 224].
    #[arg(long)]
    patches: PathBuf,
    /// float32 [P, N, 3].
    #[arg(long)]
    poses: PathBuf,
    /// Output float32 [P, N].
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct DatasetArgs {
    /// Data folder of the store.
    #[arg(long, env = "GRASPLAB_DATA", default_value = "./grasplab-data")]
    data: PathBuf,
    /// Output folder (index.json, train/, val/).
    #[arg(long)]
    out: PathBuf,
    /// Fraction of scenes held out for validation.
    #[arg(long, default_value_t = 0.15)]
    val_fraction: f64,
    /// Seed of the split and of the random patches.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Poses kept per patch.
    #[arg(long, default_value_t = 128)]
    max_poses: usize,
    /// Background patches per training scene with a noise-free depth: anywhere in the image,
    /// poses classed by exact ground truth (beyond SPEC §5; 0 = none).
    #[arg(long, default_value_t = 0)]
    background: usize,
}

#[derive(Args)]
struct SynthArgs {
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Number of scenes.
    #[arg(long, default_value_t = 12)]
    scenes: usize,
    /// Seed; the same seed gives the same scenes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
}

#[derive(Args)]
struct ServeArgs {
    /// Listen address.
    #[arg(long, env = "GRASPLAB_BIND", default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    /// Data folder (holds grasplab.sqlite).
    #[arg(long, env = "GRASPLAB_DATA", default_value = "./grasplab-data")]
    data: PathBuf,
    /// Models folder.
    #[arg(long, default_value = "./models")]
    models: PathBuf,
    /// Do not seed a new data folder with synthetic demo scenes.
    #[arg(long)]
    no_demo: bool,
    /// Largest accepted request body in MiB.
    #[arg(long, default_value_t = 32)]
    max_body_mib: usize,
    /// Largest accepted image width or height.
    #[arg(long, default_value_t = 4096)]
    max_size: u32,
    /// Inference jobs run at once (each spreads its patches over every core).
    #[arg(long, env = "GRASPLAB_WORKERS", default_value_t = 2)]
    workers: usize,
    /// Inference jobs that may wait for a worker; past that, 503 + Retry-After.
    #[arg(long, env = "GRASPLAB_QUEUE", default_value_t = 16)]
    queue: usize,
    /// Most poses in one classify request.
    #[arg(long, default_value_t = 10_000)]
    max_poses: usize,
    /// API tokens: a TOML file of `[[token]]` tables with `name`, `secret` and `scopes`
    /// (`infer`, `annotate`, `admin`). Without it only a loopback address may be served.
    #[arg(long, env = "GRASPLAB_TOKENS")]
    tokens: Option<PathBuf>,
    /// Seconds a request may take before it is answered 503.
    #[arg(long, default_value_t = 60)]
    request_timeout_s: u64,
    /// Seconds in-flight requests get to finish after SIGTERM.
    #[arg(long, default_value_t = 30)]
    drain_timeout_s: u64,
    /// Log lines as `text` or `json`.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    log_format: String,
}

#[derive(Args)]
struct ImportArgs {
    /// Folder with NAME.depth.png (or .npy) and optional NAME.ir.png, NAME.rgb.png|jpg,
    /// NAME.labels.json (thesis), NAMEcpos.txt/NAMEcneg.txt (Cornell), NAME.json (metadata).
    dir: PathBuf,
    /// Data folder of the store.
    #[arg(long, env = "GRASPLAB_DATA", default_value = "./grasplab-data")]
    data: PathBuf,
    /// Folder in the scene tree (default: the directory's name).
    #[arg(long)]
    folder: Option<String>,
    /// Metres per depth unit, unless NAME.json says otherwise.
    #[arg(long, default_value_t = 0.001)]
    depth_scale: f64,
    /// Focal length, unless NAME.json says otherwise.
    #[arg(long, default_value_t = 475.0)]
    fx: f64,
}

/// Gripper lengths in metres (SPEC §2).
#[derive(Args)]
struct GripperArgs {
    /// Distance between the plate centres.
    #[arg(long, default_value_t = 0.02)]
    plate_distance: f64,
    /// Plate width along the jaw axis.
    #[arg(long, default_value_t = 0.02)]
    plate_width: f64,
    /// Plate thickness along the closing axis.
    #[arg(long, default_value_t = 0.005)]
    plate_thickness: f64,
    /// Minimum depth margin under each plate.
    #[arg(long, default_value_t = 0.01)]
    epsilon: f64,
    /// Maximum opening.
    #[arg(long, default_value_t = 0.04)]
    stroke: f64,
}

impl GripperArgs {
    fn gripper(&self) -> Gripper {
        Gripper {
            plate_distance: self.plate_distance,
            plate_width: self.plate_width,
            plate_thickness: self.plate_thickness,
            epsilon: self.epsilon,
            stroke: self.stroke,
        }
    }
}

#[derive(Args)]
struct GtArgs {
    /// Depth image: 16-bit PNG of units, or .npy (float metres or uint16 units).
    #[arg(long)]
    depth: PathBuf,
    /// Metres per depth unit.
    #[arg(long, default_value_t = 0.001)]
    depth_scale: f64,
    /// Focal length in pixels.
    #[arg(long, default_value_t = 475.0)]
    fx: f64,
    /// Angle step in radians (default 1/(10π): 99 angles).
    #[arg(long, default_value_t = DEFAULT_ANGLE_STEP)]
    angle_step: f64,
    #[command(flatten)]
    gripper: GripperArgs,
    /// Write the mask (8-bit PNG, 255 = graspable).
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Write the overlay (depth as grey, graspable pixels green).
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Write the positive angles as a uint8 .npy `[H, W, ceil(n/8)]` of packed bits
    /// (`numpy.unpackbits(a, axis=2, bitorder="little")[..., :n]`).
    #[arg(long)]
    angles: Option<PathBuf>,
    /// Largest accepted width or height.
    #[arg(long, default_value_t = 4096)]
    max_size: u32,
}

fn read(path: &PathBuf) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

fn write(path: &PathBuf, bytes: &[u8]) -> Result<(), String> {
    std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn run_gt(a: GtArgs) -> Result<(), String> {
    let limits = Limits { max_width: a.max_size, max_height: a.max_size };
    let bytes = read(&a.depth)?;
    let depth =
        imaging::decode_depth(&bytes, a.depth_scale, limits).map_err(|e| format!("{}: {e}", a.depth.display()))?;
    let params = ground_truth::Params { gripper: a.gripper.gripper(), fx: a.fx, angle_step: a.angle_step };
    let start = Instant::now();
    let gt = ground_truth::compute(&depth, &params, a.angles.is_some()).map_err(|e| e.to_string())?;
    let elapsed = start.elapsed();
    let s = |e: imaging::ImagingError| e.to_string();
    if let Some(p) = &a.mask {
        write(p, &imaging::png_gray8(gt.width, gt.height, gt.mask_u8()).map_err(s)?)?;
    }
    if let Some(p) = &a.overlay {
        write(p, &imaging::png_rgb8(imaging::overlay(&depth, &gt.mask)).map_err(s)?)?;
    }
    if let Some(p) = &a.angles {
        let data = gt.packed_angle_bytes().unwrap_or_default();
        let shape = [gt.height as usize, gt.width as usize, gt.angles.len().div_ceil(8)];
        write(p, &imaging::npy_bytes("|u1", &shape, &data))?;
    }
    let total = gt.mask.len();
    println!(
        "{}×{}: {} of {} pixels graspable ({:.2} %) over {} angles in {:.1} ms",
        gt.width,
        gt.height,
        gt.count(),
        total,
        100.0 * gt.count() as f64 / total as f64,
        gt.angles.len(),
        elapsed.as_secs_f64() * 1e3
    );
    Ok(())
}

fn run_serve(a: ServeArgs) -> Result<(), String> {
    // Logs go to stderr; stdout carries only the "serving" line, for scripts.
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into());
    if a.log_format == "json" {
        tracing_subscriber::fmt().json().with_env_filter(filter).with_writer(std::io::stderr).init();
    } else {
        tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    }
    let tokens = match &a.tokens {
        Some(p) => web::auth::read_tokens(p).map_err(|e| e.to_string())?,
        None => Vec::new(),
    };
    let config = web::Config {
        bind: a.bind,
        data: a.data,
        models: a.models,
        demo: !a.no_demo,
        max_body: a.max_body_mib * 1024 * 1024,
        limits: Limits { max_width: a.max_size, max_height: a.max_size },
        workers: a.workers,
        queue: a.queue,
        max_poses: a.max_poses,
        tokens,
        request_timeout: std::time::Duration::from_secs(a.request_timeout_s),
        drain_timeout: std::time::Duration::from_secs(a.drain_timeout_s),
    };
    config.check_access()?;
    tracing::info!(?config, "starting");
    let rt = tokio::runtime::Runtime::new().map_err(|e| e.to_string())?;
    rt.block_on(async move {
        let state = web::AppState::open(config.clone()).map_err(|e| e.to_string())?;
        let listener = tokio::net::TcpListener::bind(config.bind)
            .await
            .map_err(|e| format!("cannot listen on {}: {e}", config.bind))?;
        println!("grasplab serving http://{}", listener.local_addr().map_err(|e| e.to_string())?);
        web::serve(listener, state, web::shutdown_signal()).await.map_err(|e| e.to_string())
    })
}

fn run_import(a: ImportArgs) -> Result<(), String> {
    let store = grasplab::store::Store::open_dir(&a.data).map_err(|e| e.to_string())?;
    let folder = a.folder.clone().unwrap_or_else(|| {
        a.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "imported".into())
    });
    let defaults = grasplab::camera::Camera { fx: a.fx, depth_scale: a.depth_scale };
    let scenes = grasplab::import::read_dir(&a.dir, &folder, defaults).map_err(|e| e.to_string())?;
    if scenes.is_empty() {
        return Err(format!("{} holds no NAME.depth.png or NAME.depth.npy", a.dir.display()));
    }
    for (name, input) in scenes {
        let new = grasplab::ingest::prepare(input, Limits::default()).map_err(|e| format!("{name}: {e}"))?;
        let scene = store.insert_scene(&new).map_err(|e| format!("{name}: {e}"))?;
        grasplab::ingest::run_ground_truth(&store, scene.id).map_err(|e| format!("{name}: {e}"))?;
        println!("imported {name} as scene {} ({} labels)", scene.id, scene.label_count);
    }
    Ok(())
}

fn run_synth(a: SynthArgs) -> Result<(), String> {
    if a.width < 64 || a.height < 64 || a.width > 4096 || a.height > 4096 {
        return Err(format!("size {}×{} must be between 64 and 4096 on each side", a.width, a.height));
    }
    let params = grasplab::synth::SynthParams { width: a.width, height: a.height, ..Default::default() };
    let start = Instant::now();
    grasplab::synth::generate(&a.out, a.scenes, a.seed, &params, |name, scene| {
        let pos = scene.labels.iter().filter(|l| l.class == grasplab::labels::LabelClass::Positive).count();
        println!("{name}: {pos} positive, {} negative labels", scene.labels.len() - pos);
    })
    .map_err(|e| format!("{}: {e}", a.out.display()))?;
    println!("{} scenes in {} ({:.1} s)", a.scenes, a.out.display(), start.elapsed().as_secs_f64());
    Ok(())
}

/// Draws a one-line progress bar on stderr.
fn progress_bar(done: usize, total: usize, started: Instant) {
    let width = 30;
    let filled = (done * width).checked_div(total).unwrap_or(width);
    eprint!(
        "\r[{}{}] {done}/{total} scenes, {:.0} s",
        "#".repeat(filled),
        " ".repeat(width - filled),
        started.elapsed().as_secs_f64()
    );
    if done == total {
        eprintln!();
    }
}

fn run_dataset(a: DatasetArgs) -> Result<(), String> {
    if !(0.0..1.0).contains(&a.val_fraction) {
        return Err(format!("--val-fraction must be in [0, 1), got {}", a.val_fraction));
    }
    let store = grasplab::store::Store::open_dir(&a.data).map_err(|e| e.to_string())?;
    let opts = grasplab::dataset::Options {
        val_fraction: a.val_fraction,
        seed: a.seed,
        max_poses: a.max_poses,
        background: a.background,
        ..Default::default()
    };
    let started = Instant::now();
    let s = grasplab::dataset::export(&store, &a.out, &opts, |d, t| progress_bar(d, t, started))
        .map_err(|e| e.to_string())?;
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

fn run_eval(a: EvalArgs) -> Result<(), String> {
    let store = grasplab::store::Store::open_dir(&a.data).map_err(|e| e.to_string())?;
    let model =
        grasplab::classifier::Model::load(&a.models.join(format!("{}.onnx", a.model))).map_err(|e| e.to_string())?;
    let labelled: Vec<i64> =
        store.scenes().map_err(|e| e.to_string())?.into_iter().filter(|s| s.label_count > 0).map(|s| s.id).collect();
    let scenes = if a.all { labelled } else { grasplab::dataset::split_scenes(&labelled, a.val_fraction, a.seed).1 };
    if scenes.is_empty() {
        return Err(format!("{} has no labelled scene to evaluate", a.data.display()));
    }
    let opts = grasplab::dataset::Options { seed: a.seed, ..Default::default() };
    let started = Instant::now();
    let report = grasplab::evaluate::evaluate(&store, &model, &scenes, &opts).map_err(|e| e.to_string())?;
    println!("{}", grasplab::evaluate::format_tables(&a.model, &report));
    println!("({:.1} s)", started.elapsed().as_secs_f64());
    if a.multigrasp {
        let q =
            grasplab::evaluate::multigrasp_quality(&store, &model, &scenes, &[0.5, 0.7]).map_err(|e| e.to_string())?;
        println!("Multigrasp on {} scenes, against the noise-free depth (SPEC §3, within 2 px and 10°):", scenes.len());
        for g in &q {
            println!(
                "  threshold {:.1}: {} grasps returned, {} graspable ({:.1} %)",
                g.threshold,
                g.returned,
                g.graspable,
                100.0 * g.fraction()
            );
        }
    }
    if let Some(p) = &a.json {
        write(p, serde_json::to_string_pretty(&report).unwrap_or_default().as_bytes())?;
    }
    Ok(())
}

/// Decoded images and the model of an inference command.
struct Loaded {
    model: grasplab::classifier::Model,
    depth: imaging::DepthImage,
    ir: Option<imaging::IrImage>,
    fx: f64,
}

fn load_frame(a: &FrameArgs) -> Result<Loaded, String> {
    let model =
        grasplab::classifier::Model::load(&a.models.join(format!("{}.onnx", a.model))).map_err(|e| e.to_string())?;
    let limits = Limits::default();
    if model.needs_ir() && a.ir.is_none() {
        return Err(format!("model {} reads IR: give --ir", model.name));
    }
    let ir_bytes = a.ir.as_ref().map(read).transpose()?;
    let (depth, ir) =
        imaging::decode_depth_ir(&read(&a.depth)?, ir_bytes.as_deref(), a.depth_scale, limits).map_err(|e| {
            let ir = a.ir.as_ref().map(|p| format!(", --ir {}", p.display())).unwrap_or_default();
            format!("{e} (--depth {}{ir})", a.depth.display())
        })?;
    Ok(Loaded { model, depth, ir, fx: a.fx })
}

impl Loaded {
    fn frame(&self) -> grasplab::classifier::Frame<'_> {
        grasplab::classifier::Frame {
            depth: &self.depth,
            ir: self.ir.as_ref(),
            fx: self.fx,
            gripper: Gripper::default(),
        }
    }
}

fn run_classify(a: ClassifyArgs) -> Result<(), String> {
    let l = load_frame(&a.frame)?;
    let text = String::from_utf8(read(&a.poses)?).map_err(|_| format!("{} is not UTF-8", a.poses.display()))?;
    let poses = grasplab::poses::parse_request_poses(&text, l.depth.width, l.depth.height, usize::MAX)
        .map_err(|e| format!("{}: {e}", a.poses.display()))?;
    let scores = grasplab::classifier::classify(&l.model, &l.frame(), &poses).map_err(|e| e.to_string())?;
    println!("{}", web::scores_json(&l.model.name, &poses, &scores));
    Ok(())
}

fn run_multigrasp(a: MultigraspArgs) -> Result<(), String> {
    let l = load_frame(&a.frame)?;
    let params = grasplab::multigrasp::Params {
        threshold: a.threshold,
        stride: a.stride,
        padding: a.padding,
        reevaluate: !a.no_reevaluate,
    };
    let started = Instant::now();
    let frame = l.frame();
    let out = grasplab::multigrasp::run(&l.model, &frame, &params).map_err(|e| e.to_string())?;
    let ms = started.elapsed().as_secs_f64() * 1e3;
    if a.json {
        let body = serde_json::json!({
            "model": l.model.name, "grasps": out.grasps, "patches": out.patches,
            "poses_evaluated": out.poses_evaluated, "timings_ms": {"inference": ms},
        });
        println!("{body}");
    } else {
        println!(
            "{} grasps from {} patches ({} poses) in {ms:.0} ms",
            out.grasps.len(),
            out.patches,
            out.poses_evaluated
        );
        println!("{:>8} {:>8} {:>7} {:>6} {:>8} {:>8}", "x", "y", "θ (°)", "score", "depth m", "width px");
        for g in &out.grasps {
            println!(
                "{:>8.1} {:>8.1} {:>7.1} {:>6.3} {:>8.3} {:>8.1}",
                g.x,
                g.y,
                g.theta.to_degrees(),
                g.score,
                g.depth_m,
                g.width_px
            );
        }
    }
    if let Some(path) = &a.save_patches {
        let crops = grasplab::multigrasp::crops(&frame, &params);
        let mut bytes = Vec::new();
        for crop in &crops {
            for channel in l.model.channels_for(&frame, crop).map_err(|e| e.to_string())? {
                bytes.extend(channel.iter().flat_map(|v| v.to_le_bytes()));
            }
        }
        let shape = [crops.len(), l.model.channels.len(), grasplab::patch::INPUT_SIZE, grasplab::patch::INPUT_SIZE];
        write(path, &imaging::npy_bytes("<f4", &shape, &bytes))?;
    }
    if let Some(p) = &a.overlay {
        let img = grasplab::multigrasp::draw(&frame, &out.grasps);
        write(p, &imaging::png_rgb8(img).map_err(|e| e.to_string())?)?;
    }
    Ok(())
}

fn run_score_npy(a: ScoreNpyArgs) -> Result<(), String> {
    let model = grasplab::classifier::Model::load(&a.model).map_err(|e| e.to_string())?;
    let (ps, patches) = imaging::read_npy_f32(&read(&a.patches)?).map_err(|e| e.to_string())?;
    let (qs, poses) = imaging::read_npy_f32(&read(&a.poses)?).map_err(|e| e.to_string())?;
    let size = grasplab::patch::INPUT_SIZE * grasplab::patch::INPUT_SIZE;
    let c = model.channels.len();
    if ps.len() != 4 || ps[1] != c || ps[2] * ps[3] != size || qs.len() != 3 || qs[0] != ps[0] || qs[2] != 3 {
        return Err(format!("shapes {ps:?} and {qs:?} do not fit [P, {c}, 224, 224] and [P, N, 3]"));
    }
    let (p, n) = (ps[0], qs[1]);
    let mut out = Vec::with_capacity(p * n);
    for i in 0..p {
        let chans: Vec<&[f32]> = (0..c).map(|k| &patches[(i * c + k) * size..(i * c + k + 1) * size]).collect();
        let q: Vec<(f32, f32, f32)> = poses[i * n * 3..(i + 1) * n * 3].chunks(3).map(|v| (v[0], v[1], v[2])).collect();
        out.extend(model.score(&chans, &q).map_err(|e| e.to_string())?);
    }
    let bytes: Vec<u8> = out.iter().flat_map(|v| v.to_le_bytes()).collect();
    write(&a.out, &imaging::npy_bytes("<f4", &[p, n], &bytes))
}

fn main() -> ExitCode {
    // With no arguments, serve: `cargo run --release` is the two-command start.
    let cli = if std::env::args_os().len() <= 1 { Cli::parse_from(["grasplab", "serve"]) } else { Cli::parse() };
    let result = match cli.command {
        Command::Gt(a) => run_gt(a),
        Command::Serve(a) => run_serve(a),
        Command::Import(a) => run_import(a),
        Command::Synth(a) => run_synth(a),
        Command::Dataset(a) => run_dataset(a),
        Command::Eval(a) => run_eval(a),
        Command::Classify(a) => run_classify(a),
        Command::Multigrasp(a) => run_multigrasp(a),
        Command::Backup(a) => {
            let started = Instant::now();
            grasplab::store::backup(&a.data, &a.out).map_err(|e| e.to_string()).map(|()| {
                println!(
                    "backed up {} to {} ({:.1} s)",
                    a.data.display(),
                    a.out.display(),
                    started.elapsed().as_secs_f64()
                )
            })
        }
        Command::ScoreNpy(a) => run_score_npy(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
