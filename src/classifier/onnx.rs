//! The served ONNX graph, split into tract plans (SPEC §6, thesis 3.8).
//!
//! The graph is split mechanically by what each tensor depends on: `patches` only (the trunk),
//! `poses` only (the pose encoding and the per-pose half of the first fully connected layer),
//! or both (the joint part, fed by the tensors where the first two meet it). All three are
//! tract plans of the one ONNX file; the unsplit plan is kept as the definition the split is
//! checked against. The pose and joint plans come once with a symbolic pose count and once for
//! each of [`FIXED_POSE_COUNTS`].

use std::collections::HashSet;
use std::sync::{Arc, Mutex};

use tract_onnx::pb;
use tract_onnx::prelude::*;

use crate::patch::INPUT_SIZE;

/// One optimised, runnable tract plan.
pub(super) type Plan = Arc<TypedSimplePlan>;

/// Pose counts that also get plans of fixed size — multigrasp's 36 re-evaluated angles and its
/// 5×5×36 grid (SPEC §8), and half that grid (`scoring::classify` scores 900 poses of one patch
/// as two halves): tract plans a known shape better than a symbolic one (measured: the joint
/// part over 900 poses 0.49 → 0.33 ms).
pub const FIXED_POSE_COUNTS: [usize; 3] = [36, 450, 900];

/// The pose and joint plans for one pose count.
pub(super) struct PosePlans {
    /// The pose-only part.
    pub poses: Plan,
    /// The joint part.
    pub joint: Plan,
}

/// Every plan of one model.
pub(super) struct Plans {
    /// The patch-only part: run once per patch.
    pub trunk: Plan,
    /// Pose and joint plans for any pose count.
    pub symbolic: PosePlans,
    /// Pose and joint plans for each of [`FIXED_POSE_COUNTS`], in that order.
    pub fixed: Vec<PosePlans>,
    /// The unsplit graph.
    pub full: Plan,
    /// The joint graph and the facts of its patch-side inputs, for [`Plans::bake`].
    joint: pb::ModelProto,
    patch_facts: Vec<TypedFact>,
    /// The joint graph's pose-side inputs, in order (the pose part's outputs).
    pose_inputs: Vec<String>,
    /// Joint plans with one pose batch's encoding built in, by the poses' bits, newest last.
    baked: Mutex<Vec<(Vec<u32>, Plan)>>,
}

/// How many pose batches keep a baked joint plan ([`Plans::bake`]); the oldest goes first.
const BAKED_KEPT: usize = 4;

impl Plans {
    /// The pose and joint plans for `n` poses: fixed-size where there is one.
    pub fn for_count(&self, n: usize) -> &PosePlans {
        FIXED_POSE_COUNTS.iter().position(|&k| k == n).and_then(|i| self.fixed.get(i)).unwrap_or(&self.symbolic)
    }

    /// Loads the ONNX file `onnx` (its bytes) for patches of `channels` channels and builds
    /// every plan. Errors are tract's messages.
    pub fn load(onnx: &[u8], channels: usize) -> Result<Self, String> {
        let fw = tract_onnx::onnx();
        let proto = fw.proto_model_for_read(&mut std::io::Cursor::new(onnx)).map_err(message)?;
        let patch_fact = || -> InferenceFact { f32::fact([1, channels, INPUT_SIZE, INPUT_SIZE]).into() };
        let pose_fact = |n: TDim| -> InferenceFact { f32::fact([1.to_dim(), n, 3.to_dim()]).into() };

        let full = plan(&fw, &proto, |m| Ok(vec![patch_fact(), pose_fact(m.symbols.sym("N").into())]))?;
        let parts = split(&proto)?;
        let trunk_typed = typed(&fw, &parts.trunk, |_| Ok(vec![patch_fact()]))?;
        let patch_facts = output_facts(&trunk_typed).map_err(message)?;
        let trunk = runnable(trunk_typed)?;

        // The pose and joint plans for `count` poses (`None`: symbolic N in each graph's symbols).
        let pose_plans = |count: Option<usize>| -> Result<PosePlans, String> {
            let dim = |symbols: &SymbolScope| -> TDim { count.map_or_else(|| symbols.sym("N").into(), |n| n.to_dim()) };
            let poses_typed = typed(&fw, &parts.poses, |m| Ok(vec![pose_fact(dim(&m.symbols))]))?;
            let pose_facts = output_facts(&poses_typed).map_err(message)?;
            let joint = plan(&fw, &parts.joint, |m| {
                let n = dim(&m.symbols);
                Ok(patch_facts.iter().chain(&pose_facts).map(|f| with_symbol(f, &n)).collect())
            })?;
            Ok(PosePlans { poses: runnable(poses_typed)?, joint })
        };
        let symbolic = pose_plans(None)?;
        let fixed = FIXED_POSE_COUNTS.iter().map(|&n| pose_plans(Some(n))).collect::<Result<_, _>>()?;
        Ok(Self {
            trunk,
            symbolic,
            fixed,
            full,
            joint: parts.joint,
            patch_facts,
            pose_inputs: parts.pose_inputs,
            baked: Mutex::new(Vec::new()),
        })
    }

    /// The kept joint plan with the pose batch `key` (its poses' bits) built in, if one was
    /// built ([`Plans::bake`]).
    pub fn baked(&self, key: &[u32]) -> Option<Plan> {
        // A panic elsewhere while holding the lock leaves the list as it was: still usable.
        let kept = self.baked.lock().unwrap_or_else(|e| e.into_inner());
        kept.iter().find(|(k, _)| k == key).map(|(_, plan)| plan.clone())
    }

    /// A joint plan for one pose batch scored on many patches (multigrasp's grid): the pose
    /// part's outputs for it, `encoded`, become constants of the joint graph, which tract then
    /// prepares once instead of packing them on every patch (measured: the joint part over 900
    /// poses 1.12 → 0.96 ms). Kept under `key` for the next [`BAKED_KEPT`] pose batches. Two
    /// first calls at once may both build it; both plans are the same.
    pub fn bake(&self, key: Vec<u32>, encoded: &[TValue]) -> Result<Plan, String> {
        if encoded.len() != self.pose_inputs.len() {
            return Err(format!("{} pose tensors for {} joint inputs", encoded.len(), self.pose_inputs.len()));
        }
        let mut proto = self.joint.clone();
        if let Some(g) = proto.graph.as_mut() {
            g.input.retain(|i| !self.pose_inputs.contains(&i.name));
            for (name, value) in self.pose_inputs.iter().zip(encoded) {
                g.initializer.push(pb::TensorProto {
                    name: name.clone(),
                    dims: value.shape().iter().map(|&d| d as i64).collect(),
                    data_type: 1,
                    float_data: value.to_plain_array_view::<f32>().map_err(message)?.iter().copied().collect(),
                    ..Default::default()
                });
            }
        }
        let plan =
            plan(&tract_onnx::onnx(), &proto, |_| Ok(self.patch_facts.iter().map(|f| f.clone().into()).collect()))?;
        let mut kept = self.baked.lock().unwrap_or_else(|e| e.into_inner());
        if !kept.iter().any(|(k, _)| *k == key) {
            if kept.len() >= BAKED_KEPT {
                kept.remove(0);
            }
            kept.push((key, plan.clone()));
        }
        Ok(plan)
    }
}

fn message(e: TractError) -> String {
    format!("{e:#}")
}

/// The one chain from a graph to a typed model: load the proto, set the input facts that
/// `facts` gives for it, type it.
fn typed(
    fw: &tract_onnx::Onnx,
    proto: &pb::ModelProto,
    facts: impl FnOnce(&InferenceModel) -> TractResult<Vec<InferenceFact>>,
) -> Result<TypedModel, String> {
    let mut model = fw.model_for_proto_model(proto).map_err(message)?;
    for (i, fact) in facts(&model).map_err(message)?.into_iter().enumerate() {
        model.set_input_fact(i, fact).map_err(message)?;
    }
    model.into_typed().map_err(message)
}

/// Optimises a typed model into a plan.
fn runnable(model: TypedModel) -> Result<Plan, String> {
    model.into_optimized().and_then(|m| m.into_runnable()).map_err(message)
}

/// [`typed`] then [`runnable`].
fn plan(
    fw: &tract_onnx::Onnx,
    proto: &pb::ModelProto,
    facts: impl FnOnce(&InferenceModel) -> TractResult<Vec<InferenceFact>>,
) -> Result<Plan, String> {
    runnable(typed(fw, proto, facts)?)
}

/// The three graphs of a model: patches-only, poses-only, and joint.
struct Split {
    trunk: pb::ModelProto,
    poses: pb::ModelProto,
    joint: pb::ModelProto,
    /// The joint graph's inputs from the pose part, in order.
    pose_inputs: Vec<String>,
}

fn float_value(name: &str) -> pb::ValueInfoProto {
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
fn split(proto: &pb::ModelProto) -> Result<Split, String> {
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
    let part = |nodes, inputs: Vec<pb::ValueInfoProto>, outputs: Option<&[String]>| {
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
    Ok(Split { trunk, poses: pose, joint, pose_inputs: pose_side })
}

/// A fact with every symbolic dimension replaced by `n` (the pose count, the only symbol).
fn with_symbol(fact: &TypedFact, n: &TDim) -> InferenceFact {
    let dims: Vec<TDim> = fact.shape.iter().map(|d| if d.to_i64().is_ok() { d.clone() } else { n.clone() }).collect();
    InferenceFact::dt_shape(fact.datum_type, dims)
}

fn output_facts(model: &TypedModel) -> TractResult<Vec<TypedFact>> {
    (0..model.outputs.len()).map(|i| model.output_fact(i).cloned()).collect()
}

/// A Triton `config.pbtxt` for the ONNX file `onnx` served as `name` by onnxruntime: every
/// graph input and output with its datatype and dimensions, symbolic ones (`P`, `N`) as -1.
/// `max_batch_size: 0`: the first dimension is the model's own `P`, not a Triton batch.
pub fn triton_config(name: &str, onnx: &[u8]) -> Result<String, String> {
    use std::fmt::Write;
    let proto = tract_onnx::onnx().proto_model_for_read(&mut std::io::Cursor::new(onnx)).map_err(message)?;
    let graph = proto.graph.as_ref().ok_or("no graph")?;
    let initialisers: HashSet<&str> = graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let section = |values: &[pb::ValueInfoProto]| -> Result<String, String> {
        let mut out = Vec::new();
        for v in values.iter().filter(|v| !initialisers.contains(v.name.as_str())) {
            let Some(pb::type_proto::Value::TensorType(t)) = v.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
                return Err(format!("{} is not a tensor", v.name));
            };
            let datatype = match t.elem_type {
                1 => "TYPE_FP32",
                2 => "TYPE_UINT8",
                4 => "TYPE_UINT16",
                6 => "TYPE_INT32",
                7 => "TYPE_INT64",
                9 => "TYPE_BOOL",
                11 => "TYPE_FP64",
                other => return Err(format!("{}: ONNX element type {other} has no Triton datatype here", v.name)),
            };
            let dims: Vec<String> = t
                .shape
                .as_ref()
                .ok_or_else(|| format!("{} has no shape", v.name))?
                .dim
                .iter()
                .map(|d| match d.value {
                    Some(pb::tensor_shape_proto::dimension::Value::DimValue(n)) if n > 0 => n.to_string(),
                    _ => "-1".to_string(),
                })
                .collect();
            out.push(format!(
                "  {{\n    name: \"{}\"\n    data_type: {datatype}\n    dims: [ {} ]\n  }}",
                v.name,
                dims.join(", ")
            ));
        }
        Ok(out.join(",\n"))
    };
    let mut text = String::new();
    let _ = writeln!(text, "name: \"{name}\"\nplatform: \"onnxruntime_onnx\"\nmax_batch_size: 0");
    let _ = writeln!(text, "input [\n{}\n]", section(&graph.input)?);
    let _ = writeln!(text, "output [\n{}\n]", section(&graph.output)?);
    let _ = writeln!(text, "version_policy: {{ latest: {{ num_versions: 1 }} }}");
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the poses alone determine runs once per request, in the pose part: the joint part,
    /// run once per patch, computes no pose weights (no Exp, Sin or Cos), so a pose count's cost
    /// per patch is matrix products only.
    #[test]
    fn pose_weights_are_computed_once_per_request_not_per_patch() {
        for name in ["grasp-ir-depth", "grasp-depth"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models").join(format!("{name}.onnx"));
            let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let proto = tract_onnx::onnx().proto_model_for_read(&mut std::io::Cursor::new(bytes)).expect("onnx");
            let parts = split(&proto).expect("split");
            let ops = |m: &pb::ModelProto| -> Vec<String> {
                m.graph.as_ref().map(|g| g.node.iter().map(|n| n.op_type.clone()).collect()).unwrap_or_default()
            };
            let (poses, joint) = (ops(&parts.poses), ops(&parts.joint));
            assert!(poses.iter().any(|o| o == "Exp"), "{name}: the pose part encodes the poses");
            let per_patch: Vec<&String> =
                joint.iter().filter(|o| ["Exp", "Sin", "Cos"].contains(&o.as_str())).collect();
            assert!(per_patch.is_empty(), "{name}: the joint part computes pose weights per patch: {per_patch:?}");
        }
    }
}
