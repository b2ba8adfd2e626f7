//! `grasplab classify`, `grasplab multigrasp` and `grasplab score-npy`: what the inference
//! endpoints do, on files.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use grasplab::imaging;
use grasplab::multigrasp::{self, Params};
use grasplab::patch::INPUT_SIZE;
use grasplab::web::{self, Timings};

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
    println!("{}", web::scores_json(&l.model.name, &poses, &scores));
    Ok(())
}

/// Flags of `grasplab multigrasp`.
#[derive(Args)]
pub struct MultigraspArgs {
    #[command(flatten)]
    shot: ShotArgs,
    /// Success probability a pose needs to count.
    #[arg(long, default_value_t = Params::default().threshold)]
    threshold: f32,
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

impl TryFrom<&MultigraspArgs> for Params {
    type Error = CliError;

    fn try_from(a: &MultigraspArgs) -> Result<Self, CliError> {
        let p = Params { threshold: a.threshold, stride: a.stride, padding: a.padding, reevaluate: !a.no_reevaluate };
        p.validate().map_err(|e| CliError::msg(format!("--{}: {e}", e.field)))
    }
}

/// Runs `grasplab multigrasp`.
pub fn multigrasp(a: MultigraspArgs) -> Result<(), CliError> {
    let params = Params::try_from(&a)?;
    let started = Instant::now();
    let l = a.shot.load()?;
    let decoded = Instant::now();
    let shot = l.shot();
    let out = multigrasp::run(&l.model, &shot, &params).plain()?;
    let timings = Timings::between(started, decoded, Instant::now());
    if a.json {
        println!("{}", web::multigrasp_json(&l.model.name, &out, timings));
    } else {
        println!(
            "{} grasps from {} patches ({} poses) in {:.0} ms",
            out.grasps.len(),
            out.patches,
            out.poses_evaluated,
            timings.inference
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
        let (patches, count) = multigrasp::patches(&l.model, &shot, &params).plain()?;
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
