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
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into()),
        )
        .init();
    let config = web::Config {
        bind: a.bind,
        data: a.data,
        models: a.models,
        demo: !a.no_demo,
        max_body: a.max_body_mib * 1024 * 1024,
        limits: Limits { max_width: a.max_size, max_height: a.max_size },
    };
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Gt(a) => run_gt(a),
        Command::Serve(a) => run_serve(a),
        Command::Import(a) => run_import(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
