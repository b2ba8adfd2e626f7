//! Flags shared by several commands, each with its conversion into the library's type. Every
//! default is the library's own constant.

use std::path::{Path, PathBuf};

use clap::Args;
use grasplab::camera::{Camera, DEFAULT_DEPTH_SCALE, DEFAULT_FX};
use grasplab::classifier::{DEFAULT_MODEL, Model, Registry};
use grasplab::gripper::Gripper;
use grasplab::imaging::{self, DepthImage, IrImage, Limits};
use grasplab::patch::Shot;
use grasplab::store::{DEFAULT_DATA_DIR, Store};

use super::{CliError, Context, read};

/// The camera of the images (SPEC §1–§2).
#[derive(Args)]
pub struct CameraArgs {
    /// Metres per depth unit.
    #[arg(long, default_value_t = DEFAULT_DEPTH_SCALE)]
    pub depth_scale: f64,
    /// Focal length in pixels.
    #[arg(long, default_value_t = DEFAULT_FX)]
    pub fx: f64,
}

impl From<&CameraArgs> for Camera {
    fn from(a: &CameraArgs) -> Self {
        Camera { fx: a.fx, depth_scale: a.depth_scale }
    }
}

/// Gripper lengths in metres (SPEC §2).
#[derive(Args)]
pub struct GripperArgs {
    /// Distance between the plate centres.
    #[arg(long, default_value_t = Gripper::DEFAULT.plate_distance)]
    plate_distance: f64,
    /// Plate width along the jaw axis.
    #[arg(long, default_value_t = Gripper::DEFAULT.plate_width)]
    plate_width: f64,
    /// Plate thickness along the closing axis.
    #[arg(long, default_value_t = Gripper::DEFAULT.plate_thickness)]
    plate_thickness: f64,
    /// Minimum depth margin under each plate.
    #[arg(long, default_value_t = Gripper::DEFAULT.epsilon)]
    epsilon: f64,
    /// Maximum opening.
    #[arg(long, default_value_t = Gripper::DEFAULT.stroke)]
    stroke: f64,
}

impl From<&GripperArgs> for Gripper {
    fn from(a: &GripperArgs) -> Self {
        Gripper {
            plate_distance: a.plate_distance,
            plate_width: a.plate_width,
            plate_thickness: a.plate_thickness,
            epsilon: a.epsilon,
            stroke: a.stroke,
        }
    }
}

/// The store a command reads or writes.
#[derive(Args)]
pub struct DataArgs {
    /// Data folder of the store.
    #[arg(long, env = "GRASPLAB_DATA", default_value = DEFAULT_DATA_DIR)]
    pub data: PathBuf,
}

impl DataArgs {
    /// Opens (creating if needed) the store.
    pub fn open(&self) -> Result<Store, CliError> {
        Store::open_dir(&self.data).plain()
    }
}

/// A models folder over the compiled-in models.
#[derive(Args)]
pub struct ModelsArgs {
    /// Models folder (e.g. ./models of a checkout): its NAME.onnx + NAME.json add to or replace
    /// the models compiled into the binary, by name.
    #[arg(long, env = "GRASPLAB_MODELS")]
    pub models: Option<PathBuf>,
}

/// A models folder and the test-time turns of the model a command scores with.
#[derive(Args)]
pub struct ScoringModelArgs {
    #[command(flatten)]
    models: ModelsArgs,
    /// Score each patch at this many quarter turns and average (1, 2 or 4; default: the
    /// model card's `test_time_turns`, else 1).
    #[arg(long, value_parser = parse_turns)]
    turns: Option<usize>,
}

impl ScoringModelArgs {
    /// Loads the model `name` ([`ModelsArgs::load`]) with `--turns` over its card's.
    pub fn load(&self, name: &str) -> Result<Model, CliError> {
        let mut model = self.models.load(name)?;
        if let Some(t) = self.turns {
            model.turns = t;
        }
        Ok(model)
    }
}

/// A `--turns` value: one of [`grasplab::classifier::TURN_COUNTS`].
fn parse_turns(s: &str) -> Result<usize, String> {
    let counts = grasplab::classifier::TURN_COUNTS;
    s.parse::<f64>()
        .ok()
        .and_then(grasplab::classifier::turn_count)
        .ok_or_else(|| format!("{s:?} is not one of {counts:?}"))
}

impl ModelsArgs {
    /// Loads the model `name`: `MODELS/NAME.onnx` with its card if the folder has it, else the
    /// compiled-in one.
    pub fn load(&self, name: &str) -> Result<Model, CliError> {
        Registry::one(self.models.as_deref(), name).plain()
    }
}

/// Loads one model file, or the registry's reason it failed.
pub fn load_model(onnx: &Path) -> Result<Model, CliError> {
    Model::load(onnx).plain()
}

/// The images, camera and model of an inference command.
#[derive(Args)]
pub struct ShotArgs {
    /// Depth image: 16-bit PNG of units, or .npy.
    #[arg(long)]
    depth: PathBuf,
    /// IR image (8- or 16-bit PNG); required by IR models.
    #[arg(long)]
    ir: Option<PathBuf>,
    #[command(flatten)]
    camera: CameraArgs,
    /// Model name (compiled in, or MODELS/NAME.onnx with its card).
    #[arg(long, default_value = DEFAULT_MODEL)]
    model: String,
    #[command(flatten)]
    models: ScoringModelArgs,
}

/// What [`ShotArgs`] loads: the model and the decoded images.
pub struct Loaded {
    /// The model.
    pub model: Model,
    depth: DepthImage,
    ir: Option<IrImage>,
    fx: f64,
}

impl ShotArgs {
    /// Loads the model and decodes the images (with the size check of an upload).
    pub fn load(&self) -> Result<Loaded, CliError> {
        let model = self.models.load(&self.model)?;
        if model.needs_ir() && self.ir.is_none() {
            return Err(CliError::msg(format!("model {} reads IR: give --ir", model.name)));
        }
        let ir_bytes = self.ir.as_deref().map(read).transpose()?;
        let depth_scale = self.camera.depth_scale;
        let (depth, ir) =
            imaging::decode_depth_ir(&read(&self.depth)?, ir_bytes.as_deref(), depth_scale, Limits::default())
                .context({
                    let ir = self.ir.as_ref().map(|p| format!(", --ir {}", p.display())).unwrap_or_default();
                    format!("--depth {}{ir}", self.depth.display())
                })?;
        Ok(Loaded { model, depth, ir, fx: self.camera.fx })
    }
}

impl Loaded {
    /// The shot the library works on, with the default gripper.
    pub fn shot(&self) -> Shot<'_> {
        Shot { depth: &self.depth, ir: self.ir.as_ref(), fx: self.fx, gripper: Gripper::default() }
    }
}
