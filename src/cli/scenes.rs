//! `grasplab import` and `grasplab synth`: scenes from a folder into a store, and synthetic
//! scenes into a folder.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use grasplab::camera::Camera;
use grasplab::demo::DEMO_SCENES;
use grasplab::imaging::Limits;
use grasplab::labels::LabelClass;
use grasplab::progress::Progress;
use grasplab::synth::{Edges, Family, Holes, Sensor, SynthParams};

use super::args::{CameraArgs, DataArgs};
use super::{CliError, Context};

/// Flags of `grasplab import`.
#[derive(Args)]
pub struct ImportArgs {
    /// Folder with NAME.depth.png (or .npy) and optional NAME.ir.png, NAME.rgb.png|jpg,
    /// NAME.labels.json (thesis), NAMEcpos.txt/NAMEcneg.txt (Cornell), NAME.json (metadata).
    dir: PathBuf,
    #[command(flatten)]
    data: DataArgs,
    /// Folder in the scene tree (default: the directory's name).
    #[arg(long)]
    folder: Option<String>,
    // The depth scale and focal length, unless NAME.json says otherwise.
    #[command(flatten)]
    camera: CameraArgs,
}

/// Runs `grasplab import`.
pub fn import(a: ImportArgs) -> Result<(), CliError> {
    let store = a.data.open()?;
    let folder = a.folder.clone().unwrap_or_else(|| {
        a.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "imported".into())
    });
    let scenes = grasplab::import::read_dir(&a.dir, &folder, Camera::from(&a.camera)).plain()?;
    if scenes.is_empty() {
        return Err(CliError::msg(format!("{} holds no NAME.depth.png or NAME.depth.npy", a.dir.display())));
    }
    for (name, input) in scenes {
        let new = grasplab::ingest::prepare(input, Limits::default()).context(&name)?;
        let scene = store.insert_scene(&new).context(&name)?;
        grasplab::ingest::run_ground_truth(&store, scene.id).context(&name)?;
        println!("imported {name} as scene {} ({} labels)", scene.id, scene.label_count);
    }
    Ok(())
}

/// The seed `grasplab synth` renders with unless told otherwise.
const DEFAULT_SEED: u64 = 1;
/// The smallest and largest side `grasplab synth` renders.
const SIDES: std::ops::RangeInclusive<u32> = 64..=4096;

/// Flags of `grasplab synth`.
#[derive(Args)]
pub struct SynthArgs {
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Number of scenes.
    #[arg(long, default_value_t = DEMO_SCENES)]
    scenes: usize,
    /// Seed; the same seed gives the same scenes.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    seed: u64,
    /// Image width.
    #[arg(long, default_value_t = SynthParams::default().width)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = SynthParams::default().height)]
    height: u32,
    /// The world family to render (classic, links, frames, rods, cylinders, rings, fins,
    /// brackets, mixed, clutter, leaning), or `mix` for one drawn per scene from the first nine.
    #[arg(long, default_value = MIX, value_parser = parse_family)]
    family: FamilyChoice,
    /// How the randomised worlds lose readings besides the stereo shadow: `structured` (coherent
    /// patches on dark surfaces, bands along depth edges, more blobs) or `speckle` (pixel by
    /// pixel, the scenes the shipped models were trained on).
    #[arg(long, default_value = "structured", value_parser = parse_holes)]
    holes: Holes,
    /// How the randomised worlds' depth edges look: `window` (as a block matcher reports them:
    /// the side with more texture in a 3–9 px window spreads over the other) or `sharp` (each
    /// pixel its own surface, the scenes the shipped models were trained on).
    #[arg(long, default_value = "window", value_parser = parse_edges)]
    edges: Edges,
    /// Which depth sensor the randomised worlds are seen through: `rules` (where a stereo
    /// camera loses readings, written down; `--holes` and `--edges` shape it), `matched` (depth
    /// found by block matching of two rendered IR images, census or ZNCC per scene, holes and edges wherever
    /// matching fails) or `both` (one or the other per scene).
    #[arg(long, default_value = "rules", value_parser = parse_sensor)]
    sensor: Sensor,
    /// Also write a contact sheet of the families (one scene each: IR | depth | RGB) to this PNG.
    #[arg(long)]
    contact_sheet: Option<PathBuf>,
}

/// What `--family` names: one family, or the mix (`None`).
type FamilyChoice = Option<Family>;

/// The `--family` value that draws a family per scene.
const MIX: &str = "mix";

fn parse_family(s: &str) -> Result<FamilyChoice, String> {
    if s == MIX {
        return Ok(None);
    }
    Family::from_name(s).map(Some).ok_or_else(|| {
        let names: Vec<_> = Family::ALL.iter().map(|f| f.name()).collect();
        format!("unknown family {s:?}: one of {}, or {MIX}", names.join(", "))
    })
}

/// The choice named `s` among `all` (name, value), or an error naming `what` and the choices.
fn parse_named<T: Copy>(all: &[(&str, T)], what: &str, s: &str) -> Result<T, String> {
    all.iter().find(|(name, _)| *name == s).map(|&(_, v)| v).ok_or_else(|| {
        let names: Vec<_> = all.iter().map(|(n, _)| *n).collect();
        format!("unknown {what} {s:?}: one of {}", names.join(", "))
    })
}

fn parse_holes(s: &str) -> Result<Holes, String> {
    parse_named(&Holes::ALL, "hole layout", s)
}

fn parse_edges(s: &str) -> Result<Edges, String> {
    parse_named(&Edges::ALL, "edge model", s)
}

fn parse_sensor(s: &str) -> Result<Sensor, String> {
    parse_named(&Sensor::ALL, "sensor", s)
}

impl TryFrom<&SynthArgs> for SynthParams {
    type Error = CliError;

    fn try_from(a: &SynthArgs) -> Result<Self, CliError> {
        if !SIDES.contains(&a.width) || !SIDES.contains(&a.height) {
            return Err(CliError::msg(format!(
                "size {}×{} must be between {} and {} on each side",
                a.width,
                a.height,
                SIDES.start(),
                SIDES.end()
            )));
        }
        Ok(SynthParams {
            width: a.width,
            height: a.height,
            family: a.family,
            holes: a.holes,
            edges: a.edges,
            sensor: a.sensor,
            ..Default::default()
        })
    }
}

/// Runs `grasplab synth`.
pub fn synth(a: SynthArgs) -> Result<(), CliError> {
    let params = SynthParams::try_from(&a)?;
    let start = Instant::now();
    let mut bar = Progress::new("scenes", a.scenes);
    grasplab::synth::generate(&a.out, a.scenes, a.seed, &params, |name, scene| {
        let pos = scene.labels.iter().filter(|l| l.class == LabelClass::Positive).count();
        println!("{name} ({}): {pos} positive, {} negative labels", scene.family, scene.labels.len() - pos);
        bar.inc();
    })
    .context(a.out.display())?;
    bar.finish();
    println!("{} scenes in {} ({:.1} s)", a.scenes, a.out.display(), start.elapsed().as_secs_f64());
    if let Some(path) = &a.contact_sheet {
        let sheet = grasplab::synth::contact_sheet(a.seed, &params);
        let png = grasplab::imaging::png_rgb8(sheet).context(path.display())?;
        std::fs::write(path, png).context(path.display())?;
        println!("contact sheet of {} families in {}", Family::ALL.len(), path.display());
    }
    Ok(())
}
