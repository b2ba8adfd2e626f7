//! `grasplab dataset` and `grasplab eval`: training data out of a store, and a model measured
//! on its held-out scenes.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use grasplab::dataset::{self, Options};
use grasplab::evaluate::{self, MULTIGRASP_THRESHOLDS};

use super::args::{DataArgs, ModelsArgs};
use super::{CliError, Context, write};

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
    /// Background patches per training scene with a noise-free depth: anywhere in the image,
    /// poses classed by exact ground truth (beyond SPEC §5; 0 = none).
    #[arg(long, default_value_t = Options::default().background)]
    background: usize,
}

impl TryFrom<&DatasetArgs> for Options {
    type Error = CliError;

    fn try_from(a: &DatasetArgs) -> Result<Self, CliError> {
        a.split.check()?;
        Ok(Options {
            val_fraction: a.split.val_fraction,
            seed: a.split.seed,
            max_poses: a.max_poses,
            background: a.background,
            ..Default::default()
        })
    }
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

/// Runs `grasplab dataset`.
pub fn dataset(a: DatasetArgs) -> Result<(), CliError> {
    let opts = Options::try_from(&a)?;
    let store = a.data.open()?;
    let started = Instant::now();
    let s = dataset::export(&store, &a.out, &opts, |d, t| progress_bar(d, t, started)).plain()?;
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
    models: ModelsArgs,
    /// Every labelled scene (for a store never trained on), not only the validation split.
    #[arg(long)]
    all: bool,
    // The split's validation fraction and seed, as given to `dataset`.
    #[command(flatten)]
    split: SplitArgs,
    /// Also write the report as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also measure multigrasp against the exact geometry of scenes with a noise-free depth
    /// (synthetic): the fraction of returned grasps graspable within 2 px and 10°, at 0.5 and 0.7.
    #[arg(long)]
    multigrasp: bool,
}

/// Runs `grasplab eval`.
pub fn eval(a: EvalArgs) -> Result<(), CliError> {
    a.split.check()?;
    let store = a.data.open()?;
    let model = a.models.load(&a.model)?;
    let labelled: Vec<i64> = store.scenes().plain()?.into_iter().filter(|s| s.label_count > 0).map(|s| s.id).collect();
    let scenes = if a.all { labelled } else { dataset::split_scenes(&labelled, a.split.val_fraction, a.split.seed).1 };
    if scenes.is_empty() {
        return Err(CliError::msg(format!("{} has no labelled scene to evaluate", a.data.data.display())));
    }
    let opts = Options { seed: a.split.seed, ..Default::default() };
    let started = Instant::now();
    let report = evaluate::evaluate(&store, &model, &scenes, &opts).plain()?;
    println!("{}", evaluate::format_tables(&a.model, &report));
    println!("({:.1} s)", started.elapsed().as_secs_f64());
    if a.multigrasp {
        let q = evaluate::multigrasp_quality(&store, &model, &scenes, &MULTIGRASP_THRESHOLDS).plain()?;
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
        write(p, serde_json::to_string_pretty(&report).context("cannot encode the report")?.as_bytes())?;
    }
    Ok(())
}
