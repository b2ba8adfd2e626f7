//! The HTTP API's bodies as types: what the handlers read and answer, and what the CLI prints
//! with `--json` (`grasplab classify`, `grasplab multigrasp`).
//!
//! Each answer serializes to the JSON the API sent when it built its answers as `json!` values.
//! Those values kept their members in a sorted map, so the members here are declared in
//! alphabetical order: a struct serializes its fields in declaration order, and the answers keep
//! their bytes. Members whose value is a library type ([`SceneInfo`], [`LabelJson`]) serialize
//! in that type's declaration order, as `GET /api/scenes/{id}` always did.
//!
//! Scores are `f32` in the library; the answers carry them widened to `f64` (as `json!` did), so
//! a score prints with the digits of the widened value, e.g. `0.8999999761581421`.

use serde::{Deserialize, Serialize};

use crate::geometry::GraspPose;
use crate::labels::{LabelClass, LabelJson};
use crate::multigrasp::{Geometry, Method};
use crate::store::{SceneInfo, SceneStatus, StoredLabel};

// ---- Scenes -------------------------------------------------------------------------------

/// `GET /api/scenes`: the scene tree, folder by folder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneTree {
    /// The folders, in the store's scene order.
    pub folders: Vec<Folder>,
}

/// One folder of the scene tree.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Folder {
    /// The folder's name.
    pub name: String,
    /// Its scenes.
    pub scenes: Vec<SceneInfo>,
}

impl SceneTree {
    /// Groups scenes (sorted by folder, as the store lists them) into folders; a run of scenes
    /// with the same folder makes one folder.
    pub fn from_scenes(scenes: Vec<SceneInfo>) -> Self {
        let mut folders: Vec<Folder> = Vec::new();
        for scene in scenes {
            match folders.last_mut() {
                Some(f) if f.name == scene.folder => f.scenes.push(scene),
                _ => folders.push(Folder { name: scene.folder.clone(), scenes: vec![scene] }),
            }
        }
        Self { folders }
    }
}

/// One scene: the answer of `GET /api/scenes/{id}`, `PUT /api/scenes/{id}/status` and of an
/// upload (`POST /api/scenes`, 201 with `Location`).
pub type Scene = SceneInfo;

/// Body of `PUT /api/scenes/{id}/status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusBody {
    /// `unlabeled`, `in_progress` or `done`.
    pub status: SceneStatus,
}

// ---- Labels -------------------------------------------------------------------------------

/// A scene's labels with their version: the answer of `GET` and `PUT /api/scenes/{id}/labels`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelSet {
    /// The labels, with ids and derived centre, size and angle.
    pub labels: Vec<LabelJson>,
    /// The version to send with the next `PUT`.
    pub version: i64,
}

impl LabelSet {
    /// The set as stored.
    pub fn new(version: i64, stored: &[StoredLabel]) -> Self {
        Self { labels: stored.iter().map(|(id, l)| l.to_json(Some(*id))).collect(), version }
    }
}

/// The answer of `POST /api/scenes/{id}/labels/import`: how many labels the file added, and
/// the scene's whole set after it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportedLabels {
    /// Labels the file added.
    pub imported: usize,
    /// Every label of the scene.
    pub labels: Vec<LabelJson>,
    /// The new version.
    pub version: i64,
}

impl ImportedLabels {
    /// `imported` labels added, giving `set`.
    pub fn new(imported: usize, set: LabelSet) -> Self {
        Self { imported, labels: set.labels, version: set.version }
    }
}

/// Body of `PUT /api/scenes/{id}/labels`: the version the client loaded and the new set.
///
/// The server reads it member by member rather than through serde, so that a bad label is
/// answered with its index (`label_index`) and what is wrong with it; other members of a label
/// (`id`, `center`, … as `GET` answers them) are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelsPut {
    /// The new labels.
    pub labels: Vec<LabelInput>,
    /// The label version the client loaded (compare-and-swap: 409 when stale).
    pub version: i64,
}

/// One label as a client sends it: a class and the rectangle's four corners in order.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LabelInput {
    /// `positive` or `negative`.
    pub class: LabelClass,
    /// The corners `[x, y]` in image pixels.
    pub points: [[f64; 2]; 4],
}

// ---- Sessions -----------------------------------------------------------------------------

/// What a credential may do; each scope includes the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scope {
    /// /classify, /multigrasp, the model list.
    Infer,
    /// Also scenes and labels.
    Annotate,
    /// Also deleting scenes and reloading models.
    Admin,
}

/// Body of `POST /api/session`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SignIn {
    /// An API token's secret.
    pub token: String,
}

/// The answer of `POST /api/session`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Session {
    /// The CSRF token to send as `X-CSRF-Token` (`null` on an open server).
    pub csrf: Option<String>,
    /// The token's name (`null` on an open server).
    pub name: Option<String>,
    /// Whether the server is open (no tokens configured).
    pub open: bool,
    /// The session's scope (`admin` on an open server).
    pub scope: Scope,
}

// ---- Classify -----------------------------------------------------------------------------

/// Body of `POST /api/scenes/{id}/classify`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneClassify {
    /// Model name (default `grasp-ir-depth`).
    #[serde(default)]
    pub model: Option<String>,
    /// `[{"x", "y", "theta"}]` in image pixels and radians; kept as JSON so that the pose parser
    /// names the pose and member that is wrong.
    pub poses: serde_json::Value,
    /// Test-time turns: 1, 2 or 4 (default the model card's, else 1).
    #[serde(default)]
    pub turns: Option<f64>,
}

/// The answer of `/classify` and `/api/scenes/{id}/classify`: `{model, scores}` (also what
/// `grasplab classify` prints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// The model that scored.
    pub model: String,
    /// One per requested pose, in request order.
    pub scores: Vec<PoseScore>,
}

/// One scored pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseScore {
    /// Success probability (the model's `f32`, widened).
    pub score: f64,
    /// Closing-axis angle in radians.
    pub theta: f64,
    /// Centre x in pixels.
    pub x: f64,
    /// Centre y in pixels.
    pub y: f64,
}

impl Scores {
    /// Pairs poses with their scores (as many as the shorter of the two).
    pub fn new(model: &str, poses: &[GraspPose], scores: &[f32]) -> Self {
        let scores = poses
            .iter()
            .zip(scores)
            .map(|(p, &s)| PoseScore { score: f64::from(s), theta: p.theta, x: p.x, y: p.y })
            .collect();
        Self { model: model.to_string(), scores }
    }
}

// ---- Multigrasp ---------------------------------------------------------------------------

/// Body of `POST /api/scenes/{id}/multigrasp`; every member is optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneMultigrasp {
    /// Model name (default `grasp-ir-depth`).
    #[serde(default)]
    pub model: Option<String>,
    /// Score a grasp must reach, in [0, 1].
    #[serde(default)]
    pub threshold: Option<f64>,
    /// ROI spacing in pixels (a whole number).
    #[serde(default)]
    pub stride: Option<f64>,
    /// Border left out in pixels (a whole number).
    #[serde(default)]
    pub padding: Option<f64>,
    /// Whether to re-evaluate the averaged grasp of each patch.
    #[serde(default)]
    pub reevaluate: Option<bool>,
    /// `exact` (default) or `thesis`.
    #[serde(default)]
    pub method: Option<String>,
    /// At most this many grasps (1 to 1000).
    #[serde(default)]
    pub top_k: Option<f64>,
    /// Non-maximum suppression radius in pixels.
    #[serde(default)]
    pub nms_px: Option<f64>,
    /// Angles further apart than this many degrees are not suppressed.
    #[serde(default)]
    pub nms_deg: Option<f64>,
    /// What a missing depth reading under a plate counts as: `free` or `unknown`.
    #[serde(default)]
    pub holes: Option<String>,
    /// Principal point x in pixels (default the image centre).
    #[serde(default)]
    pub cx: Option<f64>,
    /// Principal point y in pixels (default the image centre).
    #[serde(default)]
    pub cy: Option<f64>,
    /// Test-time turns of the exact method's scores: 1, 2 or 4 (default the model card's).
    #[serde(default)]
    pub turns: Option<f64>,
    /// The exact method's edge margin in whole pixels, 0 to 8 (default 2).
    #[serde(default)]
    pub edge_margin: Option<f64>,
    /// The exact method's least part area in mm², 0 to 10 000 (default 25): the poses of
    /// smaller parts come after those of larger ones.
    #[serde(default)]
    pub min_part_area_mm2: Option<f64>,
}

/// The JSON answer of `/multigrasp` and `/api/scenes/{id}/multigrasp` (also what
/// `grasplab multigrasp --json` prints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Multigrasp {
    /// Grasps, best first.
    pub grasps: Vec<Grasp>,
    /// The method that found them.
    pub method: Method,
    /// The model that scored.
    pub model: String,
    /// Patches evaluated.
    pub patches: usize,
    /// Poses scored, re-evaluations included.
    pub poses_evaluated: usize,
    /// Where the time went, in milliseconds.
    pub timings_ms: Timings,
}

impl Multigrasp {
    /// The answer for `model`'s outcome.
    pub fn new(model: &str, outcome: &crate::multigrasp::Outcome, timings_ms: Timings) -> Self {
        Self {
            grasps: outcome.grasps.iter().map(Grasp::from).collect(),
            method: outcome.method,
            model: model.to_string(),
            patches: outcome.patches,
            poses_evaluated: outcome.poses_evaluated,
            timings_ms,
        }
    }
}

/// One grasp of a multigrasp answer, in image coordinates, with what explains it
/// (`multigrasp::Grasp`; members in alphabetical order, as the answer always had them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// The closing axis as a unit vector in the camera frame.
    pub closing_axis: [f64; 3],
    /// Depth at the grasp centre in metres (what a robot descends to; 0 where unknown).
    pub depth_m: f64,
    /// What the exact check says on the sensor depth.
    pub geometry: Geometry,
    /// The centre in the camera frame, metres.
    pub position_m: [f64; 3],
    /// The network's success probability of the pose (the model's `f32`, widened).
    pub score: f64,
    /// Closing-axis angle in radians, in [0, π).
    pub theta: f64,
    /// Plate centre distance in metres.
    pub width_m: f64,
    /// Plate centre distance in pixels at that depth.
    pub width_px: f64,
    /// Centre x in pixels.
    pub x: f64,
    /// Centre y in pixels.
    pub y: f64,
}

impl From<&crate::multigrasp::Grasp> for Grasp {
    fn from(g: &crate::multigrasp::Grasp) -> Self {
        Self {
            closing_axis: g.closing_axis,
            depth_m: g.depth_m,
            geometry: g.geometry,
            position_m: g.position_m,
            score: f64::from(g.score),
            theta: g.theta,
            width_m: g.width_m,
            width_px: g.width_px,
            x: g.x,
            y: g.y,
        }
    }
}

/// Times of a multigrasp answer in milliseconds. The server sends all three; the CLI, which
/// decodes before it starts the clock, prints only `inference` (the others are left out).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Decoding the images.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decode: Option<f64>,
    /// Running the model over the patches.
    pub inference: f64,
    /// Both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total: Option<f64>,
}

impl Timings {
    /// The times of a request started at `started`, decoded at `decoded`, done at `done`.
    pub fn between(started: std::time::Instant, decoded: std::time::Instant, done: std::time::Instant) -> Self {
        let ms = |a: std::time::Instant, b: std::time::Instant| (b - a).as_secs_f64() * 1e3;
        Self { decode: Some(ms(started, decoded)), inference: ms(decoded, done), total: Some(ms(started, done)) }
    }
}

#[cfg(test)]
mod tests {
    //! Each answer against the `json!` value it replaced: the same bytes where the members are
    //! all ours, the same JSON value where a library type sits inside.

    use serde_json::json;

    use super::*;
    use crate::labels::{self, Label};

    #[test]
    fn scores_are_the_bytes_of_the_old_json() {
        let poses = [GraspPose { x: 40.0, y: 30.5, theta: 1.0 }, GraspPose { x: 1.0, y: 2.0, theta: 0.0 }];
        let scores = [0.9f32, 0.123_456_79];
        let old: Vec<serde_json::Value> =
            poses.iter().zip(&scores).map(|(p, s)| json!({"x": p.x, "y": p.y, "theta": p.theta, "score": s})).collect();
        let old = json!({"model": "grasp-depth", "scores": old});
        let new = Scores::new("grasp-depth", &poses, &scores);
        assert_eq!(serde_json::to_string(&new).unwrap(), old.to_string());
        let back: Scores = serde_json::from_value(old).unwrap();
        assert_eq!(back, new);
    }

    #[test]
    fn multigrasp_keeps_every_old_member_and_explains_each_grasp() {
        use crate::multigrasp::{GeometryStatus, Method};
        let geometry = Geometry { status: GeometryStatus::Clear, holes: Some(0.25) };
        let g = crate::multigrasp::Grasp {
            x: 12.0,
            y: 13.5,
            theta: 0.25,
            score: 0.95,
            depth_m: 0.67,
            width_px: 70.9,
            width_m: 0.1,
            geometry,
            position_m: [0.1, -0.2, 0.67],
            closing_axis: [0.25f64.cos(), 0.25f64.sin(), 0.0],
        };
        let out = crate::multigrasp::Outcome {
            method: Method::Exact,
            grasps: vec![g, g],
            patches: 165,
            poses_evaluated: 30_000,
        };
        let t = Timings { decode: Some(1.5), inference: 200.25, total: Some(201.75) };
        let new = serde_json::to_value(Multigrasp::new("grasp-ir-depth", &out, t)).unwrap();
        // The members a client had before, with the values it had (the score widened from f32).
        assert_eq!(new["model"], "grasp-ir-depth");
        assert_eq!(new["patches"], 165);
        assert_eq!(new["poses_evaluated"], 30_000);
        assert_eq!(new["timings_ms"], json!({"decode": 1.5, "inference": 200.25, "total": 201.75}));
        let first = &new["grasps"][0];
        for (key, want) in [("x", json!(12.0)), ("y", json!(13.5)), ("theta", json!(0.25)), ("depth_m", json!(0.67))] {
            assert_eq!(first[key], want, "{key}");
        }
        assert_eq!(first["score"], json!(0.95f32));
        assert_eq!((first["width_px"].clone(), first["width_m"].clone()), (json!(70.9), json!(0.1)));
        // And what it gains.
        assert_eq!(new["method"], "exact");
        assert_eq!(first["geometry"], json!({"status": "clear", "holes": 0.25}));
        assert_eq!(first["position_m"], json!([0.1, -0.2, 0.67]));
        assert_eq!(first["closing_axis"][2], 0.0);
        // The CLI's form without decode and total.
        let cli = serde_json::to_value(Multigrasp::new("m", &out, Timings { inference: 3.0, ..Timings::default() }));
        assert_eq!(cli.unwrap()["timings_ms"], json!({"inference": 3.0}));
    }

    #[test]
    fn sessions_are_the_bytes_of_the_old_json() {
        let open = Session { csrf: None, name: None, open: true, scope: Scope::Admin };
        let old = json!({"name": null, "scope": "admin", "csrf": null, "open": true});
        assert_eq!(serde_json::to_string(&open).unwrap(), old.to_string());
        let signed =
            Session { csrf: Some("c0ffee".into()), name: Some("anna".into()), open: false, scope: Scope::Annotate };
        let old = json!({"name": "anna", "scope": Scope::Annotate, "csrf": "c0ffee", "open": false});
        assert_eq!(serde_json::to_string(&signed).unwrap(), old.to_string());
    }

    #[test]
    fn label_sets_are_the_old_json() {
        let l: Label =
            labels::validate(LabelClass::Positive, [[30., 20.], [44., 20.], [44., 40.], [30., 40.]], 80, 60).unwrap();
        let stored = vec![(7, l)];
        let old_labels: Vec<_> = stored.iter().map(|(id, l)| l.to_json(Some(*id))).collect();
        let old = json!({"version": 3, "labels": old_labels});
        let set = LabelSet::new(3, &stored);
        assert_eq!(serde_json::to_value(&set).unwrap(), old);
        let mut old_import = old.clone();
        old_import["imported"] = json!(1usize);
        assert_eq!(serde_json::to_value(ImportedLabels::new(1, set)).unwrap(), old_import);
        assert_eq!(serde_json::to_value(LabelSet::new(0, &[])).unwrap().to_string(), r#"{"labels":[],"version":0}"#);
    }

    #[test]
    fn request_bodies_read_what_clients_send() {
        let put: LabelsPut = serde_json::from_value(json!({"version": 2, "labels": [
            {"id": 4, "class": "negative", "points": [[1, 1], [9, 1], [9, 9], [1, 9]], "center": [5, 5]}]}))
        .unwrap();
        assert_eq!(put.version, 2);
        assert_eq!(put.labels[0].class, LabelClass::Negative);
        let s: StatusBody = serde_json::from_value(json!({"status": "in_progress"})).unwrap();
        assert_eq!(s.status, SceneStatus::InProgress);
        let m: SceneMultigrasp = serde_json::from_value(json!({"threshold": 0.5})).unwrap();
        assert_eq!(m, SceneMultigrasp { threshold: Some(0.5), ..SceneMultigrasp::default() });
        let c: SceneClassify = serde_json::from_value(json!({"poses": []})).unwrap();
        assert_eq!(c.model, None);
    }
}
