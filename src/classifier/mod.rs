//! The grasp classifiers: ONNX models with their cards, run through tract (SPEC §6).
//!
//! Tensors in, scores out: a model takes one patch as a flat `[C, 224, 224]` slice (channels in
//! the model's order, each normalised to [0, 255]) and poses `(x, y, θ)` in patch pixels and
//! radians, and returns their success probabilities. Cutting patches from images is `patch`'s
//! work; which patches to cut is the caller's (`scoring`, `multigrasp`). The split of the ONNX
//! graph into trunk, pose and joint plans is in [`onnx`]. Plans are built for one patch at a
//! time (`P = 1`): a fixed-size plan is tract's fastest set-up, and callers run patches in
//! parallel on their own threads.
//!
//! Where a model comes from is its [`Source`]: the shipped models are compiled into the binary
//! ([`EMBEDDED`]), so it needs no files to serve; a models folder adds or overrides them by name
//! ([`Registry::load`]). A model's network may also run elsewhere ([`Remote`], e.g. an Open
//! Inference Protocol server): the model then keeps its card and channels here and sends each
//! patch with its poses there.

mod onnx;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

pub use onnx::FIXED_POSE_COUNTS;

use crate::patch::{Channel, DepthNorm, INPUT_SIZE};

/// A model compiled into the binary: its ONNX file and card, by name.
#[derive(Debug, Clone, Copy)]
pub struct Embedded {
    /// The model's name (the files' stem).
    pub name: &'static str,
    /// `NAME.onnx`.
    pub onnx: &'static [u8],
    /// `NAME.json`, the card.
    pub card: &'static [u8],
}

/// The shipped models, compiled in from `models/` at build time: the default model set.
pub const EMBEDDED: &[Embedded] = &[
    Embedded {
        name: "grasp-depth",
        onnx: include_bytes!("../../models/grasp-depth.onnx"),
        card: include_bytes!("../../models/grasp-depth.json"),
    },
    Embedded {
        name: "grasp-ir-depth",
        onnx: include_bytes!("../../models/grasp-ir-depth.onnx"),
        card: include_bytes!("../../models/grasp-ir-depth.json"),
    },
];

/// The test-time turn counts a model may be scored with ([`Model::turns`]): the patch alone,
/// it and its half turn, or all four quarter turns.
pub const TURN_COUNTS: [usize; 3] = [1, 2, 4];

/// `v` as a test-time turn count: the one of [`TURN_COUNTS`] it equals, else `None` (a
/// fraction, a negative or a non-finite number included). Cards, flags and requests all check
/// with it, each saying in its own words what was wrong.
pub fn turn_count(v: f64) -> Option<usize> {
    TURN_COUNTS.iter().copied().find(|&t| t as f64 == v)
}

/// Where a model's files came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// Compiled into the binary ([`EMBEDDED`]).
    Embedded,
    /// Read from this `.onnx` file (its card beside it).
    Path(PathBuf),
}

impl Source {
    /// `embedded`, or the file's path: what `/api/models` shows.
    pub fn describe(&self) -> String {
        match self {
            Self::Embedded => "embedded".into(),
            Self::Path(p) => p.display().to_string(),
        }
    }
}

/// A network run elsewhere: an Open Inference Protocol v2 server holding the same model
/// (`grasplab serve --backend`). It answers what [`Model::score_batch`] answers.
pub trait Remote: Send + Sync {
    /// Success probabilities `[P, N]` of `poses` (`[P, N, 3]`) on `patches` (`[P, C, 224, 224]`),
    /// all flat, from the remote model `model`.
    fn score_batch(
        &self,
        model: &str,
        channels: usize,
        patches: &[f32],
        poses: &[f32],
        n: usize,
    ) -> Result<Vec<f32>, RemoteError>;

    /// Where the network runs (its URL), for `/api/models` and logs.
    fn location(&self) -> String;
}

/// Why a remote network did not answer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RemoteError {
    /// It could not be reached or did not answer in time.
    #[error("the inference backend is unavailable: {0}")]
    Unavailable(String),
    /// It answered, but not with scores of the request.
    #[error("the inference backend answered badly: {0}")]
    BadAnswer(String),
}

/// The model `/classify`, `/multigrasp` and the CLI use unless told otherwise.
pub const DEFAULT_MODEL: &str = "grasp-ir-depth";

/// A pose `(x, y, θ)` in patch pixels and radians, as the network reads it.
pub type PatchPose = (f32, f32, f32);

/// Errors of the classifier layer.
#[derive(Debug, Clone, thiserror::Error)]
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
    /// The remote network ([`Remote`]) failed.
    #[error("model {name}: {error}")]
    Remote {
        /// The model's name.
        name: String,
        /// What went wrong there.
        error: RemoteError,
    },
}

/// What the trunk computed for one patch: the tensors where the ONNX graph's patch-only part
/// feeds the part that also depends on poses (the per-patch half of the first fully connected
/// layer, SPEC §6). Computed once per patch and reused for any number of pose batches (thesis 3.8).
/// For a remote network, the trunk runs there: the features are the patch itself.
#[derive(Clone)]
pub struct Features {
    values: TVec<TValue>,
    patch: Option<Arc<Vec<f32>>>,
}

impl std::fmt::Debug for Features {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Features").field("tensors", &self.values.len()).field("remote", &self.patch.is_some()).finish()
    }
}

/// What the pose-only part of the graph computed for a batch of poses (their encoding and the
/// per-pose half of the first fully connected layer). Poses given in the same patch coordinates
/// on many patches — multigrasp's grid — are encoded once for all of them.
/// For a remote network, the poses themselves.
#[derive(Clone)]
pub struct EncodedPoses {
    values: TVec<TValue>,
    poses: Vec<f32>,
    len: usize,
    /// A joint plan with these poses built in ([`Model::encode_shared`]).
    baked: Option<onnx::Plan>,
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

/// Where a model's network runs.
enum Engine {
    /// Here, through tract.
    Local(Box<onnx::Plans>),
    /// On a remote server.
    Remote(Arc<dyn Remote>),
}

/// One loaded model: its card and its optimised plans ([`onnx`]), or the remote server that
/// runs its network.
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
    /// Where its files came from.
    pub source: Source,
    /// Quarter turns each patch is scored at, the scores averaged (the card's `test_time_turns`;
    /// 1, the patch as cut, when the card does not say). The network was trained on patches
    /// turned by k·π/2 with their poses (`training/`), so each turn is another view of the same
    /// grasp; `scoring` averages them.
    pub turns: usize,
    engine: Engine,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("name", &self.name)
            .field("channels", &self.channels)
            .field("source", &self.source)
            .field("backend", &self.backend())
            .finish()
    }
}

/// What a card says: its JSON, channels, depth normalisation and test-time turns.
type CardInfo = (serde_json::Value, Vec<Channel>, DepthNorm, usize);

/// A card's JSON, channels, depth normalisation and test-time turns; `card_path` names it in errors.
fn parse_card(text: &[u8], card_path: &Path) -> Result<CardInfo, ClassifierError> {
    let card_err = |detail: String| ClassifierError::Card { path: card_path.to_path_buf(), detail };
    let card: serde_json::Value = serde_json::from_slice(text).map_err(|e| card_err(e.to_string()))?;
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
    let turns = match card.get("test_time_turns") {
        None => 1,
        Some(v) => match v.as_f64().and_then(turn_count) {
            Some(t) => t,
            None => return Err(card_err(format!("test_time_turns {v} must be one of {TURN_COUNTS:?}"))),
        },
    };
    Ok((card, channels, depth_norm, turns))
}

impl Model {
    /// Loads `NAME.onnx` and its card `NAME.json` beside it and builds the plans.
    pub fn load(onnx: &Path) -> Result<Self, ClassifierError> {
        let name = onnx.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let card_path = onnx.with_extension("json");
        let text = std::fs::read(&card_path)
            .map_err(|e| ClassifierError::Card { path: card_path.clone(), detail: e.to_string() })?;
        let (card, channels, depth_norm, turns) = parse_card(&text, &card_path)?;
        let bytes =
            std::fs::read(onnx).map_err(|e| ClassifierError::Load { name: name.clone(), detail: e.to_string() })?;
        let plans = onnx::Plans::load(&bytes, channels.len())
            .map_err(|detail| ClassifierError::Load { name: name.clone(), detail })?;
        Ok(Self {
            name,
            card,
            channels,
            depth_norm,
            turns,
            source: Source::Path(onnx.to_path_buf()),
            engine: Engine::Local(Box::new(plans)),
        })
    }

    /// Builds a compiled-in model's plans.
    pub fn embedded(e: &Embedded) -> Result<Self, ClassifierError> {
        let (card, channels, depth_norm, turns) =
            parse_card(e.card, Path::new(&format!("(embedded) {}.json", e.name)))?;
        let plans = onnx::Plans::load(e.onnx, channels.len())
            .map_err(|detail| ClassifierError::Load { name: e.name.to_string(), detail })?;
        Ok(Self {
            name: e.name.to_string(),
            card,
            channels,
            depth_norm,
            turns,
            source: Source::Embedded,
            engine: Engine::Local(Box::new(plans)),
        })
    }

    /// The model whose card is this one's and whose network runs on `remote` (no plans are
    /// built here).
    pub fn with_remote(&self, remote: Arc<dyn Remote>) -> Self {
        Self {
            name: self.name.clone(),
            card: self.card.clone(),
            channels: self.channels.clone(),
            depth_norm: self.depth_norm,
            turns: self.turns,
            source: self.source.clone(),
            engine: Engine::Remote(remote),
        }
    }

    /// A model from a card alone, its network on `remote`.
    pub fn remote_from_card(
        name: &str,
        card: &[u8],
        source: Source,
        remote: Arc<dyn Remote>,
    ) -> Result<Self, ClassifierError> {
        let (card, channels, depth_norm, turns) = parse_card(card, Path::new(&format!("{name}.json")))?;
        Ok(Self { name: name.to_string(), card, channels, depth_norm, turns, source, engine: Engine::Remote(remote) })
    }

    /// Where the network runs when not here: the remote server's location.
    pub fn backend(&self) -> Option<String> {
        match &self.engine {
            Engine::Local(_) => None,
            Engine::Remote(r) => Some(r.location()),
        }
    }

    /// Whether the network runs here through tract (not on a remote inference server).
    pub fn is_local(&self) -> bool {
        self.plans().is_some()
    }

    fn plans(&self) -> Option<&onnx::Plans> {
        match &self.engine {
            Engine::Local(p) => Some(p),
            Engine::Remote(_) => None,
        }
    }

    fn remote_err(&self, error: RemoteError) -> ClassifierError {
        ClassifierError::Remote { name: self.name.clone(), error }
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
        let Some(plans) = self.plans() else {
            if patch.len() != self.patch_len() {
                return Err(self.input_err("patches", format!("expected {} values", self.patch_len())));
            }
            return Ok(Features { values: TVec::new(), patch: Some(Arc::new(patch.to_vec())) });
        };
        let patch = self.patch_tensor(patch)?;
        let values = plans.trunk.run(tvec!(patch.into())).map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(Features { values, patch: None })
    }

    /// Runs the pose-only part of the graph on poses in patch coordinates.
    pub fn encode(&self, poses: &[PatchPose]) -> Result<EncodedPoses, ClassifierError> {
        let Some(plans) = self.plans().filter(|_| !poses.is_empty()) else {
            let flat = if self.plans().is_none() {
                poses.iter().flat_map(|&(x, y, t)| [x, y, t]).collect()
            } else {
                Vec::new()
            };
            return Ok(EncodedPoses { values: TVec::new(), poses: flat, len: poses.len(), baked: None });
        };
        let plan = &plans.for_count(poses.len()).poses;
        let values = plan.run(tvec!(self.pose_tensor(poses)?.into())).map_err(|e| self.run_err(format!("{e:#}")))?;
        Ok(EncodedPoses { values, poses: Vec::new(), len: poses.len(), baked: None })
    }

    /// [`Model::encode`] for poses that many patches share (multigrasp's grid): for a local
    /// network their encoding is also built into a joint plan of their own, kept for the next
    /// calls with the same poses, so each patch then costs its trunk and a joint part with
    /// constant pose tensors. The first call for a pose batch pays for that plan.
    pub fn encode_shared(&self, poses: &[PatchPose]) -> Result<EncodedPoses, ClassifierError> {
        let Some(plans) = self.plans().filter(|_| !poses.is_empty()) else {
            return self.encode(poses);
        };
        let key: Vec<u32> = poses.iter().flat_map(|&(x, y, t)| [x.to_bits(), y.to_bits(), t.to_bits()]).collect();
        let plan = match plans.baked(&key) {
            Some(plan) => plan,
            None => plans.bake(key, &self.encode(poses)?.values).map_err(|e| self.run_err(e))?,
        };
        Ok(EncodedPoses { values: TVec::new(), poses: Vec::new(), len: poses.len(), baked: Some(plan) })
    }

    /// Success probabilities of encoded poses on the patch whose trunk gave `features`.
    pub fn score_encoded(&self, features: &Features, poses: &EncodedPoses) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let plans = match (&self.engine, &features.patch) {
            (Engine::Local(plans), None) => plans,
            (Engine::Remote(remote), Some(patch)) => {
                let scores = remote
                    .score_batch(&self.name, self.channels.len(), patch, &poses.poses, poses.len)
                    .map_err(|e| self.remote_err(e))?;
                return self.check_count(scores, poses.len);
            }
            _ => return Err(self.run_err("features and poses of another model")),
        };
        let inputs: TVec<TValue> = features.values.iter().chain(&poses.values).cloned().collect();
        let plan = poses.baked.as_ref().unwrap_or(&plans.for_count(poses.len).joint);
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
        if let Engine::Remote(remote) = &self.engine {
            let scores = remote
                .score_batch(&self.name, self.channels.len(), patches, poses, n)
                .map_err(|e| self.remote_err(e))?;
            return self.check_count(scores, p * n);
        }
        let mut out = Vec::with_capacity(p * n);
        for (patch, q) in patches.chunks_exact(size).zip(poses.chunks_exact((n * 3).max(1))) {
            let q: Vec<PatchPose> = q.chunks_exact(3).map(|v| (v[0], v[1], v[2])).collect();
            out.extend(self.score(patch, &q)?);
        }
        Ok(out)
    }

    /// A remote answer of `expected` scores, or why it is not one.
    fn check_count(&self, scores: Vec<f32>, expected: usize) -> Result<Vec<f32>, ClassifierError> {
        if scores.len() != expected {
            let detail = format!("{} scores for {expected} poses", scores.len());
            return Err(self.remote_err(RemoteError::BadAnswer(detail)));
        }
        Ok(scores)
    }

    /// The same scores from the unsplit ONNX graph: the definition [`Model::score`] is checked
    /// against. A remote model answers them through the remote server.
    pub fn score_unsplit(&self, patch: &[f32], poses: &[PatchPose]) -> Result<Vec<f32>, ClassifierError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let Some(plans) = self.plans() else {
            let flat: Vec<f32> = poses.iter().flat_map(|&(x, y, t)| [x, y, t]).collect();
            return self.score_batch(patch, &flat, poses.len());
        };
        let inputs = tvec!(self.patch_tensor(patch)?.into(), self.pose_tensor(poses)?.into());
        let out = plans.full.run(inputs).map_err(|e| self.run_err(format!("{e:#}")))?;
        self.scores(out)
    }
}

/// Every model of a set, or why it failed to load: one bad file never hides the others.
#[derive(Debug, Default, Clone)]
pub struct Registry {
    /// By name.
    pub models: BTreeMap<String, Result<Arc<Model>, ClassifierError>>,
}

/// The compiled-in models, planned once per process (their bytes never change).
static EMBEDDED_MODELS: std::sync::OnceLock<Registry> = std::sync::OnceLock::new();

/// The `*.onnx` files of `dir`, sorted (a missing folder has none).
fn onnx_files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut paths: Vec<PathBuf> =
        entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "onnx")).collect();
    paths.sort();
    paths
}

fn stem(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

/// The ONNX files of the served set (the compiled-in ones, then `dir`'s by name), with their
/// sources and bytes, sorted by name: what `grasplab export-triton` writes out.
pub fn onnx_files_of(dir: Option<&Path>) -> Result<BTreeMap<String, (Source, Vec<u8>)>, ClassifierError> {
    let mut files: BTreeMap<String, (Source, Vec<u8>)> =
        EMBEDDED.iter().map(|e| (e.name.to_string(), (Source::Embedded, e.onnx.to_vec()))).collect();
    for p in dir.map(onnx_files).unwrap_or_default() {
        let name = stem(&p);
        let bytes =
            std::fs::read(&p).map_err(|e| ClassifierError::Load { name: name.clone(), detail: e.to_string() })?;
        files.insert(name, (Source::Path(p), bytes));
    }
    Ok(files)
}

/// The Triton `config.pbtxt` of the ONNX file `onnx` served as `name` (onnxruntime, every input
/// and output of the graph, its symbolic dimensions as -1).
pub fn triton_config(name: &str, onnx: &[u8]) -> Result<String, ClassifierError> {
    onnx::triton_config(name, onnx).map_err(|detail| ClassifierError::Load { name: name.to_string(), detail })
}

impl Registry {
    /// Loads every `*.onnx` of `dir` (a missing folder gives an empty registry).
    pub fn load_dir(dir: &Path) -> Self {
        let models = onnx_files(dir).into_iter().map(|p| (stem(&p), Model::load(&p).map(Arc::new))).collect();
        Self { models }
    }

    /// The compiled-in models ([`EMBEDDED`]), planned on the first call (both at once).
    pub fn embedded() -> &'static Registry {
        EMBEDDED_MODELS.get_or_init(|| {
            use rayon::prelude::*;
            let models = EMBEDDED.par_iter().map(|e| (e.name.to_string(), Model::embedded(e).map(Arc::new))).collect();
            Registry { models }
        })
    }

    /// The served set: the compiled-in models, then every model of `dir` (if given), which
    /// adds to them or replaces one of the same name.
    pub fn load(dir: Option<&Path>) -> Self {
        let mut set = Self::embedded().clone();
        if let Some(dir) = dir {
            set.models.extend(Self::load_dir(dir).models);
        }
        set
    }

    /// The same set with every network on `remote`: only the cards are read (no plans are
    /// built), the compiled-in ones and those of `dir`.
    pub fn remote(dir: Option<&Path>, remote: &Arc<dyn Remote>) -> Self {
        let mut models: BTreeMap<String, Result<Arc<Model>, ClassifierError>> = EMBEDDED
            .iter()
            .map(|e| {
                (
                    e.name.to_string(),
                    Model::remote_from_card(e.name, e.card, Source::Embedded, remote.clone()).map(Arc::new),
                )
            })
            .collect();
        for p in dir.map(onnx_files).unwrap_or_default() {
            let name = stem(&p);
            let card_path = p.with_extension("json");
            let model = std::fs::read(&card_path)
                .map_err(|e| ClassifierError::Card { path: card_path.clone(), detail: e.to_string() })
                .and_then(|card| Model::remote_from_card(&name, &card, Source::Path(p.clone()), remote.clone()));
            models.insert(name, model.map(Arc::new));
        }
        Self { models }
    }

    /// The model `name`: a file `dir/NAME.onnx` if `dir` is given and has one, else the
    /// compiled-in one (planned alone).
    pub fn one(dir: Option<&Path>, name: &str) -> Result<Model, ClassifierError> {
        if let Some(path) = dir.map(|d| d.join(format!("{name}.onnx"))).filter(|p| p.exists()) {
            return Model::load(&path);
        }
        match EMBEDDED.iter().find(|e| e.name == name) {
            Some(e) => Model::embedded(e),
            None => {
                let mut known: Vec<String> = EMBEDDED.iter().map(|e| e.name.to_string()).collect();
                known.extend(dir.map(onnx_files).unwrap_or_default().iter().map(|p| stem(p)));
                let detail = format!("no such model (there are {known:?})");
                Err(ClassifierError::Load { name: name.to_string(), detail })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turn_count_is_one_of_the_counts_exactly() {
        for t in TURN_COUNTS {
            assert_eq!(turn_count(t as f64), Some(t));
        }
        for v in [0.0, 3.0, 8.0, 1.5, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(turn_count(v), None, "{v}");
        }
    }
}
