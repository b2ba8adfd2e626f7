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

/// Pose counts that also get plans of fixed size — multigrasp's 36 re-evaluated angles and its
/// 5×5×36 grid (SPEC §8): tract plans a known shape better than a symbolic one (measured: the
/// joint part over 900 poses 0.49 → 0.33 ms).
pub const FIXED_POSE_COUNTS: [usize; 2] = [36, 900];

/// The pose and joint plans for one fixed pose count.
struct Fixed {
    n: usize,
    poses: Plan,
    joint: Plan,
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

/// One loaded model: its card and its optimised plans.
///
/// The ONNX graph is split mechanically by what each tensor depends on: `patches` only (the
/// trunk plan), `poses` only (the pose plan), or both (the joint plan, fed by the tensors where
/// the first two meet it). All three are tract plans of the one ONNX file; the unsplit plan is
/// kept as the definition the split is checked against. The pose and joint plans come once with
/// a symbolic pose count and once for each of [`FIXED_POSE_COUNTS`].
pub struct Model {
    /// The model's name (file stem).
    pub name: String,
    /// The card (`models/NAME.json`), as written by training.
    pub card: serde_json::Value,
    /// Input channels in order, e.g. `["ir", "depth"]`.
    pub channels: Vec<String>,
    trunk: Plan,
    poses: Plan,
    joint: Plan,
    fixed: Vec<Fixed>,
    full: Plan,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model").field("name", &self.name).field("channels", &self.channels).finish()
    }
}

/// The three graphs of a model: patches-only, poses-only, and joint.
struct Split {
    trunk: tract_onnx::pb::ModelProto,
    poses: tract_onnx::pb::ModelProto,
    joint: tract_onnx::pb::ModelProto,
}

fn float_value(name: &str) -> tract_onnx::pb::ValueInfoProto {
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

/// Splits the graph into its `patches`-only, `poses`-only and joint parts.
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
    let (mut trunk_nodes, mut pose_nodes, mut joint_nodes) = (Vec::new(), Vec::new(), Vec::new());
    let (mut patch_side, mut pose_side): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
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
        match (p, q) {
            (true, true) => {
                for i in &node.input {
                    let (ip, iq) = (on_patches.contains(i.as_str()), on_poses.contains(i.as_str()));
                    if ip && !iq && !patch_side.contains(i) {
                        patch_side.push(i.clone());
                    }
                    if iq && !ip && !pose_side.contains(i) {
                        pose_side.push(i.clone());
                    }
                }
                joint_nodes.push(node.clone());
            }
            (true, false) => trunk_nodes.push(node.clone()),
            (false, true) => pose_nodes.push(node.clone()),
            // Constants and the like: any part may need them.
            (false, false) => {
                trunk_nodes.push(node.clone());
                pose_nodes.push(node.clone());
                joint_nodes.push(node.clone());
            }
        }
    }
    if patch_side.is_empty() || pose_side.is_empty() {
        return Err("the poses never meet the patches' features".into());
    }
    let consts: Vec<_> = graph.input.iter().filter(|i| i.name != patches && i.name != poses).cloned().collect();
    let named = |n: &str| graph.input.iter().filter(|i| i.name == n).cloned().collect::<Vec<_>>();
    let part = |nodes, inputs: Vec<tract_onnx::pb::ValueInfoProto>, outputs: Option<&[String]>| {
        let mut m = proto.clone();
        if let Some(g) = m.graph.as_mut() {
            g.node = nodes;
            g.input = inputs.into_iter().chain(consts.iter().cloned()).collect();
            if let Some(outs) = outputs {
                g.output = outs.iter().map(|n| float_value(n)).collect();
            }
            g.value_info.clear();
        }
        m
    };
    let trunk = part(trunk_nodes, named(patches), Some(&patch_side));
    let pose = part(pose_nodes, named(poses), Some(&pose_side));
    let joint_inputs = patch_side.iter().chain(&pose_side).map(|n| float_value(n)).collect();
    let joint = part(joint_nodes, joint_inputs, None);
    Ok(Split { trunk, poses: pose, joint })
}

/// A fact with every symbolic dimension replaced by `n` (the pose count, the only symbol).
fn with_symbol(fact: &TypedFact, n: &TDim) -> InferenceFact {
    let dims: Vec<TDim> = fact.shape.iter().map(|d| if d.to_i64().is_ok() { d.clone() } else { n.clone() }).collect();
    InferenceFact::dt_shape(fact.datum_type, dims)
}

fn output_facts(model: &TypedModel) -> TractResult<Vec<TypedFact>> {
    (0..model.outputs.len()).map(|i| model.output_fact(i).cloned()).collect()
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
        let fw = tract_onnx::onnx();
        let proto = fw.proto_model_for_path(onnx).map_err(load)?;
        let patch_fact: InferenceFact = f32::fact([1, channels.len(), INPUT_SIZE, INPUT_SIZE]).into();

        let mut full = fw.model_for_proto_model(&proto).map_err(load)?;
        let n: TDim = full.symbols.sym("N").into();
        let pose_fact: InferenceFact = f32::fact([1.to_dim(), n, 3.to_dim()]).into();
        full.set_input_fact(0, patch_fact.clone()).and_then(|_| full.set_input_fact(1, pose_fact)).map_err(load)?;
        let full = full.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;

        let parts = split(&proto).map_err(|detail| ClassifierError::Load { name: name.clone(), detail })?;
        let mut trunk = fw.model_for_proto_model(&parts.trunk).map_err(load)?;
        trunk.set_input_fact(0, patch_fact).map_err(load)?;
        let trunk = trunk.into_typed().map_err(load)?;
        let patch_facts = output_facts(&trunk).map_err(load)?;
        let trunk = trunk.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;

        // The pose and joint plans for `count` poses (`None`: symbolic N in each graph's symbols).
        let pose_plans = |count: Option<usize>| -> Result<(Plan, Plan), ClassifierError> {
            let dim = |symbols: &SymbolScope| -> TDim { count.map_or_else(|| symbols.sym("N").into(), |n| n.to_dim()) };
            let mut poses = fw.model_for_proto_model(&parts.poses).map_err(load)?;
            let n = dim(&poses.symbols);
            poses.set_input_fact(0, f32::fact([1.to_dim(), n, 3.to_dim()]).into()).map_err(load)?;
            let poses = poses.into_typed().map_err(load)?;
            let pose_facts = output_facts(&poses).map_err(load)?;
            let poses = poses.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;
            let mut joint = fw.model_for_proto_model(&parts.joint).map_err(load)?;
            let n = dim(&joint.symbols);
            for (i, fact) in patch_facts.iter().chain(&pose_facts).enumerate() {
                joint.set_input_fact(i, with_symbol(fact, &n)).map_err(load)?;
            }
            let joint = joint.into_optimized().and_then(|m| m.into_runnable()).map_err(load)?;
            Ok((poses, joint))
        };
        let (poses, joint) = pose_plans(None)?;
        let fixed = FIXED_POSE_COUNTS
            .iter()
            .map(|&n| pose_plans(Some(n)).map(|(poses, joint)| Fixed { n, poses, joint }))
            .collect::<Result<_, _>>()?;
        Ok(Self { name, card, channels, trunk, poses, joint, fixed, full })
    }

    /// Whether the model reads the IR channel.
    pub fn needs_ir(&self) -> bool {
        self.channels.iter().any(|c| c == "ir")
    }

    /// The fixed-size plans for `n` poses, if `n` is one of [`FIXED_POSE_COUNTS`].
    fn fixed(&self, n: usize) -> Option<&Fixed> {
        self.fixed.iter().find(|f| f.n == n)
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

    /// Runs the pose-only part of the graph on poses `(x, y, θ)` in patch coordinates.
    pub fn encode(&self, poses: &[(f32, f32, f32)]) -> Result<EncodedPoses, ClassifierError> {
        if poses.is_empty() {
            return Ok(EncodedPoses { values: TVec::new(), len: 0 });
        }
        let plan = self.fixed(poses.len()).map_or(&self.poses, |f| &f.poses);
        let values = plan.run(tvec!(self.pose_tensor(poses)?.into())).map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(EncodedPoses { values, len: poses.len() })
    }

    /// Success probabilities of encoded poses on the patch whose trunk gave `features`.
    pub fn score_encoded(&self, features: &Features, poses: &EncodedPoses) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let inputs: TVec<TValue> = features.values.iter().chain(&poses.values).cloned().collect();
        let plan = self.fixed(poses.len).map_or(&self.joint, |f| &f.joint);
        let out = plan.run(inputs).map_err(|e| self.run_err(format!("{e:#}")))?;
        self.scores(out)
    }

    /// Success probabilities of `poses` `(x, y, θ)` in patch coordinates on the patch whose
    /// trunk gave `features`.
    pub fn score_features(&self, features: &Features, poses: &[(f32, f32, f32)]) -> Result<Vec<f32>, ClassifierError> {
        self.score_encoded(features, &self.encode(poses)?)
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
/// that share a patch share one trunk run. Patches run in parallel on rayon's pool, and within
/// a patch its trunk and its poses' encoding.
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
            let local: Vec<(f32, f32, f32)> = members
                .iter()
                .map(|&i| {
                    let (u, v) = crop.to_patch(poses[i].x, poses[i].y);
                    (u as f32, v as f32, poses[i].theta as f32)
                })
                .collect();
            // The trunk and the pose encoding are independent halves of the graph (SPEC §6):
            // on an idle second core they overlap, which is most of one patch's latency.
            let (features, encoded) = rayon::join(|| model.features_for(frame, crop), || model.encode(&local));
            model.score_encoded(&features?, &encoded?)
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
