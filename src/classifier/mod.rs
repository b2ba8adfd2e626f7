//! The grasp classifiers: ONNX models with their cards, run through tract (SPEC §6).
//!
//! Tensors in, scores out: a model takes one patch as a flat `[C, 224, 224]` slice (channels in
//! the model's order, each normalised to [0, 255]) and poses `(x, y, θ)` in patch pixels and
//! radians, and returns their success probabilities. Cutting patches from images is `patch`'s
//! work; which patches to cut is the caller's (`scoring`, `multigrasp`). The split of the ONNX
//! graph into trunk, pose and joint plans is in [`onnx`]. Plans are built for one patch at a
//! time (`P = 1`): a fixed-size plan is tract's fastest set-up, and callers run patches in
//! parallel on their own threads.

mod onnx;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

pub use onnx::FIXED_POSE_COUNTS;

use crate::patch::{Channel, DepthNorm, INPUT_SIZE};

/// The models folder unless told otherwise.
pub const DEFAULT_MODELS_DIR: &str = "./models";

/// The model `/classify`, `/multigrasp` and the CLI use unless told otherwise.
pub const DEFAULT_MODEL: &str = "grasp-ir-depth";

/// A pose `(x, y, θ)` in patch pixels and radians, as the network reads it.
pub type PatchPose = (f32, f32, f32);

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
        /// The input at fault (`patches`, `poses`).
        field: &'static str,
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

/// What the trunk computed for one patch: the tensors where the ONNX graph's patch-only part
/// feeds the part that also depends on poses (the per-patch half of the first fully connected
/// layer, SPEC §6). Computed once per patch and reused for any number of pose batches (thesis 3.8).
#[derive(Clone)]
pub struct Features {
    values: TVec<TValue>,
}

impl std::fmt::Debug for Features {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Features").field("tensors", &self.values.len()).finish()
    }
}

/// What the pose-only part of the graph computed for a batch of poses (their encoding and the
/// per-pose half of the first fully connected layer). Poses given in the same patch coordinates
/// on many patches — multigrasp's grid — are encoded once for all of them.
#[derive(Clone)]
pub struct EncodedPoses {
    values: TVec<TValue>,
    len: usize,
}

impl EncodedPoses {
    /// How many poses.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl std::fmt::Debug for EncodedPoses {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EncodedPoses").field("poses", &self.len).finish()
    }
}

/// One loaded model: its card and its optimised plans ([`onnx`]).
pub struct Model {
    /// The model's name (file stem).
    pub name: String,
    /// The card (`models/NAME.json`), as written by training.
    pub card: serde_json::Value,
    /// Input channels in order, e.g. IR then depth.
    pub channels: Vec<Channel>,
    /// How its patches' depth is normalised (the card's `depth_normalisation`; min-max, SPEC
    /// §5, when the card does not say).
    pub depth_norm: DepthNorm,
    plans: onnx::Plans,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model").field("name", &self.name).field("channels", &self.channels).finish()
    }
}

impl Model {
    /// Loads `NAME.onnx` and its card `NAME.json` beside it and builds the plans.
    pub fn load(onnx: &Path) -> Result<Self, ClassifierError> {
        let name = onnx.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let card_path = onnx.with_extension("json");
        let card_err = |detail: String| ClassifierError::Card { path: card_path.clone(), detail };
        let text = std::fs::read_to_string(&card_path).map_err(|e| card_err(e.to_string()))?;
        let card: serde_json::Value = serde_json::from_str(&text).map_err(|e| card_err(e.to_string()))?;
        let names: Vec<&str> = card["channels"]
            .as_array()
            .ok_or_else(|| card_err("no channels list".into()))?
            .iter()
            .filter_map(|c| c.as_str())
            .collect();
        let channels: Option<Vec<Channel>> = names.iter().map(|c| Channel::from_name(c)).collect();
        let channels = match channels {
            Some(c) if !c.is_empty() => c,
            _ => return Err(card_err(format!("channels {names:?} must be ir and/or depth"))),
        };
        let depth_norm = match card.get("depth_normalisation").and_then(|v| v.as_str()) {
            None => DepthNorm::MinMax,
            Some(n) => DepthNorm::from_name(n)
                .ok_or_else(|| card_err(format!("depth_normalisation {n:?} must be min-max or relative-40mm")))?,
        };
        let plans = onnx::Plans::load(onnx, channels.len())
            .map_err(|detail| ClassifierError::Load { name: name.clone(), detail })?;
        Ok(Self { name, card, channels, depth_norm, plans })
    }

    /// Whether the model reads the IR channel.
    pub fn needs_ir(&self) -> bool {
        self.channels.contains(&Channel::Ir)
    }

    /// Values in one patch: `C·224·224`.
    pub fn patch_len(&self) -> usize {
        self.channels.len() * INPUT_SIZE * INPUT_SIZE
    }

    fn run_err(&self, e: impl std::fmt::Display) -> ClassifierError {
        ClassifierError::Run { name: self.name.clone(), detail: e.to_string() }
    }

    fn input_err(&self, field: &'static str, detail: String) -> ClassifierError {
        ClassifierError::Input { name: self.name.clone(), field, detail }
    }

    fn patch_tensor(&self, patch: &[f32]) -> Result<Tensor, ClassifierError> {
        if patch.len() != self.patch_len() {
            let c = self.channels.len();
            return Err(self.input_err("patches", format!("expected {c} channels of {INPUT_SIZE}×{INPUT_SIZE}")));
        }
        tract_ndarray::Array4::from_shape_vec((1, self.channels.len(), INPUT_SIZE, INPUT_SIZE), patch.to_vec())
            .map(Tensor::from)
            .map_err(|e| self.run_err(e))
    }

    fn pose_tensor(&self, poses: &[PatchPose]) -> Result<Tensor, ClassifierError> {
        let flat: Vec<f32> = poses.iter().flat_map(|&(x, y, t)| [x, y, t]).collect();
        tract_ndarray::Array3::from_shape_vec((1, poses.len(), 3), flat).map(Tensor::from).map_err(|e| self.run_err(e))
    }

    fn scores(&self, out: TVec<TValue>) -> Result<Vec<f32>, ClassifierError> {
        let first = out.first().ok_or_else(|| self.run_err("no output"))?;
        let view = first.to_plain_array_view::<f32>().map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(view.iter().copied().collect())
    }

    /// Runs the trunk on one patch (`[C, 224, 224]` flat, see the module docs).
    pub fn features(&self, patch: &[f32]) -> Result<Features, ClassifierError> {
        let patch = self.patch_tensor(patch)?;
        let values = self.plans.trunk.run(tvec!(patch.into())).map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(Features { values })
    }

    /// Runs the pose-only part of the graph on poses in patch coordinates.
    pub fn encode(&self, poses: &[PatchPose]) -> Result<EncodedPoses, ClassifierError> {
        if poses.is_empty() {
            return Ok(EncodedPoses { values: TVec::new(), len: 0 });
        }
        let plan = &self.plans.for_count(poses.len()).poses;
        let values = plan.run(tvec!(self.pose_tensor(poses)?.into())).map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(EncodedPoses { values, len: poses.len() })
    }

    /// Success probabilities of encoded poses on the patch whose trunk gave `features`.
    pub fn score_encoded(&self, features: &Features, poses: &EncodedPoses) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let inputs: TVec<TValue> = features.values.iter().chain(&poses.values).cloned().collect();
        let plan = &self.plans.for_count(poses.len).joint;
        let out = plan.run(inputs).map_err(|e| self.run_err(format!("{e:#}")))?;
        self.scores(out)
    }

    /// Success probabilities of `poses` on the patch whose trunk gave `features`.
    pub fn score_features(&self, features: &Features, poses: &[PatchPose]) -> Result<Vec<f32>, ClassifierError> {
        self.score_encoded(features, &self.encode(poses)?)
    }

    /// Success probabilities of `poses` on one patch. The trunk and the pose encoding are
    /// independent halves of the graph (SPEC §6): they run side by side, which on an idle
    /// second core is most of one patch's latency.
    pub fn score(&self, patch: &[f32], poses: &[PatchPose]) -> Result<Vec<f32>, ClassifierError> {
        let (features, encoded) = rayon::join(|| self.features(patch), || self.encode(poses));
        self.score_encoded(&features?, &encoded?)
    }

    /// The network as the ONNX file declares it: `patches [P, C, 224, 224]` and
    /// `poses [P, N, 3]`, both flat, give `success [P, N]`, flat.
    pub fn score_batch(&self, patches: &[f32], poses: &[f32], n: usize) -> Result<Vec<f32>, ClassifierError> {
        let size = self.patch_len();
        if !patches.len().is_multiple_of(size) {
            return Err(self.input_err("patches", format!("{} values are not whole patches of {size}", patches.len())));
        }
        let p = patches.len() / size;
        if poses.len() != p * n * 3 {
            return Err(self.input_err("poses", format!("{} values do not fit [{p}, {n}, 3]", poses.len())));
        }
        let mut out = Vec::with_capacity(p * n);
        for (patch, q) in patches.chunks_exact(size).zip(poses.chunks_exact((n * 3).max(1))) {
            let q: Vec<PatchPose> = q.chunks_exact(3).map(|v| (v[0], v[1], v[2])).collect();
            out.extend(self.score(patch, &q)?);
        }
        Ok(out)
    }

    /// The same scores from the unsplit ONNX graph: the definition [`Model::score`] is checked
    /// against.
    pub fn score_unsplit(&self, patch: &[f32], poses: &[PatchPose]) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let inputs = tvec!(self.patch_tensor(patch)?.into(), self.pose_tensor(poses)?.into());
        let out = self.plans.full.run(inputs).map_err(|e| self.run_err(format!("{e:#}")))?;
        self.scores(out)
    }
}

/// Every model of a folder, or why it failed to load: one bad file never hides the others.
#[derive(Debug, Default)]
pub struct Registry {
    /// By name.
    pub models: BTreeMap<String, Result<Arc<Model>, ClassifierError>>,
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
            models.insert(name, Model::load(&p).map(Arc::new));
        }
        Self { models }
    }
}
