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

use rayon::prelude::*;
use tract_onnx::prelude::*;

use crate::geometry::GraspPose;
use crate::gripper::Gripper;
use crate::imaging::{DepthImage, IrImage};
use crate::patch::{Crop, INPUT_SIZE, center_depth, extract, patch_side};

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
        /// The request field at fault (`ir`, `depth`, `patches`).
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

type Plan = Arc<TypedSimplePlan>;

/// What the trunk computed for one patch: the tensors where the ONNX graph's pose-independent part
/// feeds its pose-dependent part (the per-patch half of the first fully connected layer, SPEC §6).
/// Computed once per patch and reused for any number of pose batches (thesis 3.8).
#[derive(Clone)]
pub struct Features {
    values: TVec<TValue>,
}

impl std::fmt::Debug for Features {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Features").field("tensors", &self.values.len()).finish()
    }
}

/// One loaded model: its card and its optimised plans.
///
/// The ONNX graph is split mechanically at the tensors that depend on `patches` but not on
/// `poses` and feed nodes that depend on `poses`: the trunk plan computes them once per patch,
/// the head plan takes them with a batch of poses. Both are tract plans of the one ONNX file;
/// the unsplit plan is kept too, as the definition the split is checked against.
pub struct Model {
    /// The model's name (file stem).
    pub name: String,
    /// The card (`models/NAME.json`), as written by training.
    pub card: serde_json::Value,
    /// Input channels in order, e.g. `["ir", "depth"]`.
    pub channels: Vec<String>,
    trunk: Plan,
    head: Plan,
    full: Plan,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model").field("name", &self.name).field("channels", &self.channels).finish()
    }
}

/// The trunk graph (patches → frontier) and the head graph (frontier + poses → success) of a model.
struct Split {
    trunk: tract_onnx::pb::ModelProto,
    head: tract_onnx::pb::ModelProto,
}

fn float_input(name: &str) -> tract_onnx::pb::ValueInfoProto {
    use tract_onnx::pb;
    pb::ValueInfoProto {
        name: name.to_string(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor { elem_type: 1, shape: None })),
        }),
        doc_string: String::new(),
    }
}

/// Splits the graph between its `patches`-only part and its `poses`-dependent part.
fn split(proto: &tract_onnx::pb::ModelProto) -> Result<Split, String> {
    use std::collections::HashSet;
    let graph = proto.graph.as_ref().ok_or("no graph")?;
    let (patches, poses) = ("patches", "poses");
    for name in [patches, poses] {
        if !graph.input.iter().any(|i| i.name == name) {
            return Err(format!("no input named {name}"));
        }
    }
    // ONNX lists nodes in topological order, so one pass propagates both dependencies.
    let mut on_patches: HashSet<&str> = HashSet::from([patches]);
    let mut on_poses: HashSet<&str> = HashSet::from([poses]);
    let mut frontier: Vec<String> = Vec::new();
    let mut head_nodes = Vec::new();
    let mut trunk_nodes = Vec::new();
    for node in &graph.node {
        let p = node.input.iter().any(|i| on_patches.contains(i.as_str()));
        let q = node.input.iter().any(|i| on_poses.contains(i.as_str()));
        for o in &node.output {
            if p {
                on_patches.insert(o);
            }
            if q {
                on_poses.insert(o);
            }
        }
        if q {
            for i in &node.input {
                if on_patches.contains(i.as_str()) && !on_poses.contains(i.as_str()) && !frontier.contains(i) {
                    frontier.push(i.clone());
                }
            }
            head_nodes.push(node.clone());
        } else if p {
            trunk_nodes.push(node.clone());
        } else {
            // Constants and the like: either side may need them.
            trunk_nodes.push(node.clone());
            head_nodes.push(node.clone());
        }
    }
    if frontier.is_empty() {
        return Err("the poses never meet the patches' features".into());
    }
    let initializer_inputs: Vec<_> =
        graph.input.iter().filter(|i| i.name != patches && i.name != poses).cloned().collect();
    let mut trunk = proto.clone();
    let mut head = proto.clone();
    if let Some(g) = trunk.graph.as_mut() {
        g.node = trunk_nodes;
        g.input = graph.input.iter().filter(|i| i.name == patches).cloned().chain(initializer_inputs.clone()).collect();
        g.output = frontier.iter().map(|n| float_input(n)).collect();
        g.value_info.clear();
    }
    if let Some(g) = head.graph.as_mut() {
        g.node = head_nodes;
        g.input = frontier
            .iter()
            .map(|n| float_input(n))
            .chain(graph.input.iter().filter(|i| i.name == poses).cloned())
            .chain(initializer_inputs)
            .collect();
        g.value_info.clear();
    }
    Ok(Split { trunk, head })
}

impl Model {
    /// Loads `NAME.onnx` and its card `NAME.json` beside it and builds the plans.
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
        let onnx_fw = tract_onnx::onnx();
        let proto = onnx_fw.proto_model_for_path(onnx).map_err(load)?;
        let c = channels.len();
        let patch_fact: InferenceFact = f32::fact([1, c, INPUT_SIZE, INPUT_SIZE]).into();

        let mut full = onnx_fw.model_for_proto_model(&proto).map_err(load)?;
        let n: TDim = full.symbols.sym("N").into();
        let pose_fact: InferenceFact = f32::fact([1.to_dim(), n, 3.to_dim()]).into();
        full.set_input_fact(0, patch_fact.clone()).and_then(|_| full.set_input_fact(1, pose_fact)).map_err(load)?;
        let full = full.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;

        let parts = split(&proto).map_err(|detail| ClassifierError::Load { name: name.clone(), detail })?;
        let mut trunk = onnx_fw.model_for_proto_model(&parts.trunk).map_err(load)?;
        trunk.set_input_fact(0, patch_fact).map_err(load)?;
        let trunk = trunk.into_typed().map_err(load)?;
        let frontier: Vec<TypedFact> = (0..trunk.outputs.len())
            .map(|i| trunk.output_fact(i).cloned())
            .collect::<TractResult<_>>()
            .map_err(load)?;
        let trunk = trunk.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;

        let mut head = onnx_fw.model_for_proto_model(&parts.head).map_err(load)?;
        let n: TDim = head.symbols.sym("N").into();
        for (i, fact) in frontier.iter().enumerate() {
            head.set_input_fact(i, InferenceFact::from(fact.clone())).map_err(load)?;
        }
        head.set_input_fact(frontier.len(), f32::fact([1.to_dim(), n, 3.to_dim()]).into()).map_err(load)?;
        let head = head.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;
        Ok(Self { name, card, channels, trunk, head, full })
    }

    /// Whether the model reads the IR channel.
    pub fn needs_ir(&self) -> bool {
        self.channels.iter().any(|c| c == "ir")
    }

    fn run_err(&self, detail: String) -> ClassifierError {
        ClassifierError::Run { name: self.name.clone(), detail }
    }

    fn patch_tensor(&self, channels: &[&[f32]]) -> Result<Tensor, ClassifierError> {
        let size = INPUT_SIZE * INPUT_SIZE;
        if channels.len() != self.channels.len() || channels.iter().any(|c| c.len() != size) {
            return Err(ClassifierError::Input {
                name: self.name.clone(),
                field: "patches",
                detail: format!("expected {} channels of {INPUT_SIZE}×{INPUT_SIZE}", self.channels.len()),
            });
        }
        let mut data = Vec::with_capacity(channels.len() * size);
        for c in channels {
            data.extend_from_slice(c);
        }
        tract_ndarray::Array4::from_shape_vec((1, channels.len(), INPUT_SIZE, INPUT_SIZE), data)
            .map(Tensor::from)
            .map_err(|e| self.run_err(e.to_string()))
    }

    fn pose_tensor(&self, poses: &[(f32, f32, f32)]) -> Result<Tensor, ClassifierError> {
        let flat: Vec<f32> = poses.iter().flat_map(|&(x, y, t)| [x, y, t]).collect();
        tract_ndarray::Array3::from_shape_vec((1, poses.len(), 3), flat)
            .map(Tensor::from)
            .map_err(|e| self.run_err(e.to_string()))
    }

    fn scores(&self, out: TVec<TValue>) -> Result<Vec<f32>, ClassifierError> {
        let first = out.first().ok_or_else(|| self.run_err("no output".into()))?;
        let view = first.to_plain_array_view::<f32>().map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(view.iter().copied().collect())
    }

    /// Runs the trunk on one patch given as its channels (each `INPUT_SIZE`² values in
    /// [0, 255], in the model's order).
    pub fn features(&self, channels: &[&[f32]]) -> Result<Features, ClassifierError> {
        let patch = self.patch_tensor(channels)?;
        let values = self.trunk.run(tvec!(patch.into())).map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(Features { values })
    }

    /// Success probabilities of `poses` `(x, y, θ)` in patch coordinates on the patch whose
    /// trunk gave `features`.
    pub fn score_features(&self, features: &Features, poses: &[(f32, f32, f32)]) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let mut inputs = features.values.clone();
        inputs.push(self.pose_tensor(poses)?.into());
        let out = self.head.run(inputs).map_err(|e| self.run_err(format!("{e:#}")))?;
        self.scores(out)
    }

    /// Success probabilities of `poses` `(x, y, θ)` in patch coordinates on one patch: the
    /// trunk once, then every pose.
    pub fn score(&self, channels: &[&[f32]], poses: &[(f32, f32, f32)]) -> Result<Vec<f32>, ClassifierError> {
        let features = self.features(channels)?;
        self.score_features(&features, poses)
    }

    /// The same scores from the unsplit ONNX graph: the definition [`Model::score`] is checked
    /// against.
    pub fn score_unsplit(&self, channels: &[&[f32]], poses: &[(f32, f32, f32)]) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let patch = self.patch_tensor(channels)?;
        let out = self
            .full
            .run(tvec!(patch.into(), self.pose_tensor(poses)?.into()))
            .map_err(|e| self.run_err(format!("{e:#}")))?;
        self.scores(out)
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

/// The images and camera one request is about: what sizes and fills the patches (SPEC §5).
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// The depth image.
    pub depth: &'a DepthImage,
    /// The IR image, required by models that read IR.
    pub ir: Option<&'a IrImage>,
    /// Focal length in pixels.
    pub fx: f64,
    /// The gripper whose stroke sizes the patches.
    pub gripper: Gripper,
}

impl Frame<'_> {
    /// The SPEC §5 crop for a patch around `(x, y)`: side `fx·2·stroke/z` from the depth there,
    /// slid inside the image by the cropper.
    pub fn crop_at(&self, x: f64, y: f64) -> Option<Crop> {
        let z = center_depth(self.depth, x, y)?;
        let side = patch_side(self.fx, self.gripper.stroke, z);
        Some(Crop::inside(x, y, side, self.depth.width, self.depth.height))
    }
}

impl Model {
    /// The network input of `crop` in this model's channel order.
    pub fn channels_for(&self, frame: &Frame, crop: &Crop) -> Result<Vec<Vec<f32>>, ClassifierError> {
        let ir = if self.needs_ir() {
            Some(frame.ir.ok_or_else(|| ClassifierError::Input {
                name: self.name.clone(),
                field: "ir",
                detail: "this model reads IR: the ir image is required".into(),
            })?)
        } else {
            None
        };
        Ok(extract(frame.depth, ir, crop))
    }

    /// Runs the trunk on the patch of `crop`.
    pub fn features_for(&self, frame: &Frame, crop: &Crop) -> Result<Features, ClassifierError> {
        let channels = self.channels_for(frame, crop)?;
        let refs: Vec<&[f32]> = channels.iter().map(Vec::as_slice).collect();
        self.features(&refs)
    }
}

/// Scores grasp poses given in image pixels (SPEC §5–§6): each pose gets the patch sized by the
/// depth at its centre and slid inside the image, is mapped into patch coordinates, and poses
/// that share a patch share one trunk run. Patches run in parallel on rayon's pool.
pub fn classify(model: &Model, frame: &Frame, poses: &[GraspPose]) -> Result<Vec<f32>, ClassifierError> {
    // Group poses by their exact crop: the same centre (at any angles) gives the same patch.
    let mut groups: BTreeMap<[u64; 3], (Crop, Vec<usize>)> = BTreeMap::new();
    for (i, p) in poses.iter().enumerate() {
        let crop = frame.crop_at(p.x, p.y).ok_or_else(|| ClassifierError::Input {
            name: model.name.clone(),
            field: "depth",
            detail: "the depth image has no reading at all".into(),
        })?;
        let key = [crop.cx.to_bits(), crop.cy.to_bits(), crop.side.to_bits()];
        groups.entry(key).or_insert_with(|| (crop, Vec::new())).1.push(i);
    }
    let groups: Vec<(Crop, Vec<usize>)> = groups.into_values().collect();
    let results: Vec<Result<Vec<f32>, ClassifierError>> = groups
        .par_iter()
        .map(|(crop, members)| {
            let features = model.features_for(frame, crop)?;
            let local: Vec<(f32, f32, f32)> = members
                .iter()
                .map(|&i| {
                    let (u, v) = crop.to_patch(poses[i].x, poses[i].y);
                    (u as f32, v as f32, poses[i].theta as f32)
                })
                .collect();
            model.score_features(&features, &local)
        })
        .collect();
    let mut scores = vec![0.0f32; poses.len()];
    for ((_, members), result) in groups.iter().zip(results) {
        for (&i, s) in members.iter().zip(result?) {
            scores[i] = s;
        }
    }
    Ok(scores)
}
