//! The grasp classifiers: ONNX models with their cards, run through tract (SPEC §6;
//! ARCHITECTURE: `classifier`).
//!
//! A model takes `patches [P, C, 224, 224]` (channels normalised per patch to [0, 255]) and
//! `poses [P, N, 3]` (x, y in patch pixels, θ radians) and returns `success [P, N]`; the trunk
//! runs once per patch inside the model. Plans are built for one patch at a time (`P = 1`,
//! `N` symbolic): a fixed-size plan is tract's fastest set-up, and callers run patches in
//! parallel on their own threads.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

use crate::patch::INPUT_SIZE;

/// Errors of the classifier layer.
#[derive(Debug, thiserror::Error)]
pub enum ClassifierError {
    /// The card next to a model is missing or malformed.
    #[error("model card {path}: {detail}")]
    Card {
        /// The card's path.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// tract could not load or plan the model.
    #[error("model {name}: {detail}")]
    Load {
        /// The model's name.
        name: String,
        /// tract's message.
        detail: String,
    },
    /// Inputs do not fit the model.
    #[error("model {name}: {detail}")]
    Input {
        /// The model's name.
        name: String,
        /// What does not fit.
        detail: String,
    },
    /// Running the plan failed.
    #[error("model {name} failed to run: {detail}")]
    Run {
        /// The model's name.
        name: String,
        /// tract's message.
        detail: String,
    },
}

type Plan = Arc<TypedSimplePlan>;

/// One loaded model: its card and its optimised plan.
pub struct Model {
    /// The model's name (file stem).
    pub name: String,
    /// The card (`models/NAME.json`), as written by training.
    pub card: serde_json::Value,
    /// Input channels in order, e.g. `["ir", "depth"]`.
    pub channels: Vec<String>,
    plan: Plan,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model").field("name", &self.name).field("channels", &self.channels).finish()
    }
}

impl Model {
    /// Loads `NAME.onnx` and its card `NAME.json` beside it and builds the plan.
    pub fn load(onnx: &Path) -> Result<Self, ClassifierError> {
        let name = onnx.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let card_path = onnx.with_extension("json");
        let card_err = |detail: String| ClassifierError::Card { path: card_path.clone(), detail };
        let text = std::fs::read_to_string(&card_path).map_err(|e| card_err(e.to_string()))?;
        let card: serde_json::Value = serde_json::from_str(&text).map_err(|e| card_err(e.to_string()))?;
        let channels: Vec<String> = card["channels"]
            .as_array()
            .ok_or_else(|| card_err("no channels list".into()))?
            .iter()
            .filter_map(|c| c.as_str().map(String::from))
            .collect();
        if channels.is_empty() || channels.iter().any(|c| c != "ir" && c != "depth") {
            return Err(card_err(format!("channels {channels:?} must be ir and/or depth")));
        }
        let load = |e: TractError| ClassifierError::Load { name: name.clone(), detail: format!("{e:#}") };
        let mut model = tract_onnx::onnx().model_for_path(onnx).map_err(load)?;
        let n: TDim = model.symbols.sym("N").into();
        let c = channels.len();
        model
            .set_input_fact(0, f32::fact([1, c, INPUT_SIZE, INPUT_SIZE]).into())
            .and_then(|_| model.set_input_fact(1, f32::fact([1.to_dim(), n, 3.to_dim()]).into()))
            .map_err(load)?;
        let plan = model.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;
        Ok(Self { name, card, channels, plan })
    }

    /// Whether the model reads the IR channel.
    pub fn needs_ir(&self) -> bool {
        self.channels.iter().any(|c| c == "ir")
    }

    /// Success probabilities of `poses` `(x, y, θ)` in patch coordinates on one patch given
    /// as its channels (each `INPUT_SIZE`² values in [0, 255], in the model's order).
    pub fn score(&self, channels: &[&[f32]], poses: &[(f32, f32, f32)]) -> Result<Vec<f32>, ClassifierError> {
        let size = INPUT_SIZE * INPUT_SIZE;
        if channels.len() != self.channels.len() || channels.iter().any(|c| c.len() != size) {
            return Err(ClassifierError::Input {
                name: self.name.clone(),
                detail: format!("expected {} channels of {INPUT_SIZE}×{INPUT_SIZE}", self.channels.len()),
            });
        }
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let mut data = Vec::with_capacity(channels.len() * size);
        for c in channels {
            data.extend_from_slice(c);
        }
        let run = |detail: String| ClassifierError::Run { name: self.name.clone(), detail };
        let patches = tract_ndarray::Array4::from_shape_vec((1, channels.len(), INPUT_SIZE, INPUT_SIZE), data)
            .map_err(|e| run(e.to_string()))?;
        let flat: Vec<f32> = poses.iter().flat_map(|&(x, y, t)| [x, y, t]).collect();
        let poses_t =
            tract_ndarray::Array3::from_shape_vec((1, poses.len(), 3), flat).map_err(|e| run(e.to_string()))?;
        let out = self
            .plan
            .run(tvec!(Tensor::from(patches).into(), Tensor::from(poses_t).into()))
            .map_err(|e| run(format!("{e:#}")))?;
        let view = out[0].to_plain_array_view::<f32>().map_err(|e| run(format!("{e:#}")))?;
        Ok(view.iter().copied().collect())
    }
}

/// Every model of a folder, or why it failed to load: one bad file never hides the others.
#[derive(Debug, Default)]
pub struct Registry {
    /// By name.
    pub models: BTreeMap<String, Result<Arc<Model>, String>>,
}

impl Registry {
    /// Loads every `*.onnx` of `dir` (a missing folder gives an empty registry).
    pub fn load_dir(dir: &Path) -> Self {
        let mut models = BTreeMap::new();
        let Ok(entries) = std::fs::read_dir(dir) else { return Self { models } };
        let mut paths: Vec<PathBuf> =
            entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "onnx")).collect();
        paths.sort();
        for p in paths {
            let name = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            models.insert(name, Model::load(&p).map(Arc::new).map_err(|e| e.to_string()));
        }
        Self { models }
    }

    /// A loaded model by name.
    pub fn get(&self, name: &str) -> Option<Arc<Model>> {
        self.models.get(name).and_then(|m| m.as_ref().ok().cloned())
    }
}
