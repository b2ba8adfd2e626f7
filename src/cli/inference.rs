//! `grasplab classify`, `grasplab multigrasp` and `grasplab score-npy`: what the inference
//! endpoints do, on files.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, ValueEnum};
use grasplab::imaging;
use grasplab::multigrasp::{self, DEFAULT_NMS_DEG, DEFAULT_TOP_K, HolePolicy, Method, Options, Params};
use grasplab::patch::INPUT_SIZE;
use grasplab::web::wire::{self, Scores, Timings};

use super::args::{ShotArgs, load_model};
use super::{CliError, Context, read, write};

/// Flags of `grasplab classify`.
#[derive(Args)]
pub struct ClassifyArgs {
    #[command(flatten)]
    shot: ShotArgs,
    /// JSON file of poses `[{"x", "y", "theta"}]` (pixels, radians).
    #[arg(long)]
    poses: PathBuf,
}

/// Runs `grasplab classify`.
pub fn classify(a: ClassifyArgs) -> Result<(), CliError> {
    let l = a.shot.load()?;
    let text = String::from_utf8(read(&a.poses)?).context(format!("{} is not UTF-8", a.poses.display()))?;
    let (w, h) = (l.shot().depth.width, l.shot().depth.height);
    let poses = grasplab::poses::parse_request_poses(&text, w, h, usize::MAX).context(a.poses.display())?;
    let scores = grasplab::scoring::classify(&l.model, &l.shot(), &poses).plain()?;
    println!("{}", serde_json::to_string(&Scores::new(&l.model.name, &poses, &scores)).context("cannot encode")?);
    Ok(())
}

/// `--method`.
#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Exact-geometry candidates on the sensor depth, ranked by the network.
    Exact,
    /// SPEC §8 as the thesis does it.
    Thesis,
}

/// Flags of `grasplab multigrasp`.
#[derive(Args)]
pub struct MultigraspArgs {
    #[command(flatten)]
    shot: ShotArgs,
    /// How grasps are found.
    #[arg(long, value_enum, default_value_t = MethodArg::Exact)]
    method: MethodArg,
    /// At most this many grasps (default 20 for exact; thesis: all).
    #[arg(long, help = format!("At most this many grasps [exact: {DEFAULT_TOP_K}; thesis: all]"))]
    top_k: Option<usize>,
    /// Non-maximum suppression radius in pixels (default: the plate distance at the grasp's depth).
    #[arg(long)]
    nms_px: Option<f64>,
    /// Grasps further apart in angle than this are not suppressed.
    #[arg(long, help = format!("Grasps further apart in angle than this (degrees) are not suppressed [{DEFAULT_NMS_DEG}]"))]
    nms_deg: Option<f64>,
    /// What a plate pixel without a depth reading counts as: `free`, `unknown`, or the largest
    /// share of a plate's pixels that may lack a reading (default 0.3).
    #[arg(long, value_parser = parse_holes)]
    holes: Option<HolePolicy>,
    /// The exact method's edge margin in pixels: poses that stay positive with the centre's
    /// depth taken as the farthest within it come first (0: by robustness alone).
    #[arg(long, default_value_t = multigrasp::DEFAULT_EDGE_MARGIN_PX)]
    edge_margin: u32,
    /// The exact method's least part area in mm²: the poses of parts whose graspable centres
    /// cover less come after those of larger parts (0: every part in the same rounds).
    #[arg(long, default_value_t = multigrasp::DEFAULT_MIN_PART_AREA_MM2)]
    min_part_area_mm2: f64,
    /// Principal point x in pixels (default: the image centre).
    #[arg(long)]
    cx: Option<f64>,
    /// Principal point y in pixels (default: the image centre).
    #[arg(long)]
    cy: Option<f64>,
    /// Success probability a pose needs to count (thesis; exact: the least score returned).
    #[arg(long)]
    threshold: Option<f32>,
    /// Distance between patch centres in pixels.
    #[arg(long, default_value_t = Params::default().stride)]
    stride: u32,
    /// Offset of the first patch centre in pixels.
    #[arg(long, default_value_t = Params::default().padding)]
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

/// `--holes` as the library reads it.
fn parse_holes(v: &str) -> Result<HolePolicy, String> {
    HolePolicy::from_name(v).ok_or_else(|| format!("{v:?} is not free, unknown or a share from 0 to 1"))
}

impl MultigraspArgs {
    /// The detection options, checked against an image of `width`×`height`.
    fn options(&self, width: u32, height: u32) -> Result<Options, CliError> {
        let d = Params::default();
        let params = Params {
            threshold: self.threshold.unwrap_or(d.threshold),
            stride: self.stride,
            padding: self.padding,
            reevaluate: !self.no_reevaluate,
        };
        let params = params.validate().map_err(|e| CliError::msg(format!("--{}: {e}", e.field)))?;
        let method = match self.method {
            MethodArg::Exact => Method::Exact,
            MethodArg::Thesis => Method::Thesis,
        };
        let holes = self.holes.unwrap_or(multigrasp::DEFAULT_HOLES);
        let opts = Options {
            method,
            params,
            min_score: self.threshold,
            top_k: self.top_k,
            nms_px: self.nms_px,
            nms_deg: self.nms_deg,
            holes,
            cx: self.cx,
            cy: self.cy,
            edge_margin: self.edge_margin,
            min_part_area_mm2: self.min_part_area_mm2,
            ..Options::default()
        };
        opts.validate(width, height).map_err(|e| CliError::msg(format!("--{}: {e}", e.field.replace('_', "-"))))
    }
}

/// Runs `grasplab multigrasp`.
pub fn multigrasp(a: MultigraspArgs) -> Result<(), CliError> {
    a.options(u32::MAX, u32::MAX)?;
    let started = Instant::now();
    let l = a.shot.load()?;
    let decoded = Instant::now();
    let shot = l.shot();
    let opts = a.options(shot.depth.width, shot.depth.height)?;
    let out = multigrasp::run(&l.model, &shot, &opts).plain()?;
    let timings = Timings::between(started, decoded, Instant::now());
    if a.json {
        let answer = wire::Multigrasp::new(&l.model.name, &out, timings);
        println!("{}", serde_json::to_string(&answer).context("cannot encode")?);
    } else {
        println!(
            "{} grasps from {} patches ({} poses) in {:.0} ms",
            out.grasps.len(),
            out.patches,
            out.poses_evaluated,
            timings.inference
        );
        println!(
            "{:>8} {:>8} {:>7} {:>6} {:>8} {:>8} {:>8}",
            "x", "y", "θ (°)", "score", "depth m", "width px", "geometry"
        );
        for g in &out.grasps {
            let geometry = match g.geometry.status {
                multigrasp::GeometryStatus::Clear => "clear",
                multigrasp::GeometryStatus::Blocked => "blocked",
            };
            println!(
                "{:>8.1} {:>8.1} {:>7.1} {:>6.3} {:>8.3} {:>8.1} {geometry:>8}",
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
        let (patches, count) = multigrasp::patches(&l.model, &shot, &opts.params).plain()?;
        let bytes: Vec<u8> = patches.iter().flat_map(|v| v.to_le_bytes()).collect();
        let shape = [count, l.model.channels.len(), INPUT_SIZE, INPUT_SIZE];
        write(path, &imaging::npy_bytes("<f4", &shape, &bytes))?;
    }
    if let Some(p) = &a.overlay {
        write(p, &imaging::png_rgb8(multigrasp::draw(&shot, &out.grasps)).plain()?)?;
    }
    Ok(())
}

/// Flags of `grasplab score-npy`.
#[derive(Args)]
pub struct ScoreNpyArgs {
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

/// Runs `grasplab score-npy`.
pub fn score_npy(a: ScoreNpyArgs) -> Result<(), CliError> {
    let model = load_model(&a.model)?;
    let (ps, patches) = imaging::read_npy_f32(&read(&a.patches)?).context(a.patches.display())?;
    let (qs, poses) = imaging::read_npy_f32(&read(&a.poses)?).context(a.poses.display())?;
    let c = model.channels.len();
    let fits = ps.len() == 4 && ps[1] == c && ps[2] == INPUT_SIZE && ps[3] == INPUT_SIZE;
    if !fits || qs.len() != 3 || qs[0] != ps[0] || qs[2] != 3 {
        return Err(CliError::msg(format!("shapes {ps:?} and {qs:?} do not fit [P, {c}, 224, 224] and [P, N, 3]")));
    }
    let (p, n) = (ps[0], qs[1]);
    let out = model.score_batch(&patches, &poses, n).plain()?;
    let bytes: Vec<u8> = out.iter().flat_map(|v| v.to_le_bytes()).collect();
    write(&a.out, &imaging::npy_bytes("<f4", &[p, n], &bytes))
}
