//! Inference handlers: `/classify`, `/multigrasp`, their stored-scene forms, and the model list.
//!
//! Each handler parses and validates, then hands one job to the bounded work queue; the job
//! decodes the images and runs the library (`classifier`, `multigrasp`) off the async runtime.

use std::sync::Arc;
use std::time::Instant;

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Multipart, Path, Query, State};
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::scenes::{number, text};
use super::{AppError, AppState};
use crate::camera::{DEFAULT_DEPTH_SCALE, DEFAULT_FX};
use crate::classifier::{self, DEFAULT_MODEL, Model};
use crate::geometry::GraspPose;
use crate::gripper::Gripper;
use crate::imaging::{self, DepthImage, IrImage, Limits};
use crate::multigrasp::{self, Params};
use crate::patch::Shot;

/// The fields of an inference request, as sent.
#[derive(Default)]
struct Fields {
    depth: Option<Bytes>,
    ir: Option<Bytes>,
    poses: Option<String>,
    model: Option<String>,
    depth_scale: Option<f64>,
    fx: Option<f64>,
    threshold: Option<f64>,
    stride: Option<f64>,
    padding: Option<f64>,
    reevaluate: Option<bool>,
}

async fn read_fields(mut multipart: Multipart, allowed: &[&str]) -> Result<Fields, AppError> {
    let mut f = Fields::default();
    while let Some(field) = multipart.next_field().await? {
        let name = field.name().unwrap_or("").to_string();
        if !allowed.contains(&name.as_str()) {
            return Err(AppError::invalid(
                "multipart",
                format!("unknown field {name:?}; expected one of {}", allowed.join(", ")),
            ));
        }
        let bytes = field.bytes().await?;
        match name.as_str() {
            "depth" => f.depth = Some(bytes),
            "ir" => f.ir = Some(bytes),
            "poses" => f.poses = Some(text("poses", &bytes)?),
            "model" => f.model = Some(text("model", &bytes)?.trim().to_string()),
            "depth_scale" => f.depth_scale = Some(number("depth_scale", &bytes)?),
            "fx" => f.fx = Some(number("fx", &bytes)?),
            "threshold" => f.threshold = Some(number("threshold", &bytes)?),
            "stride" => f.stride = Some(number("stride", &bytes)?),
            "padding" => f.padding = Some(number("padding", &bytes)?),
            "reevaluate" => {
                f.reevaluate = Some(match text("reevaluate", &bytes)?.trim() {
                    "true" | "1" => true,
                    "false" | "0" => false,
                    other => {
                        return Err(AppError::invalid("reevaluate", format!("must be true or false, got {other:?}")));
                    }
                })
            }
            _ => {}
        }
    }
    Ok(f)
}

/// Looks a model up, or says which exist.
fn model(state: &AppState, name: Option<&str>) -> Result<Arc<Model>, AppError> {
    let name = name.unwrap_or(DEFAULT_MODEL);
    let registry = state.models()?;
    match registry.models.get(name) {
        Some(Ok(m)) => Ok(m.clone()),
        Some(Err(e)) => Err(AppError::invalid("model", format!("model {name:?} failed to load: {e}"))),
        None => {
            let known: Vec<&str> = registry.models.keys().map(String::as_str).collect();
            Err(AppError::invalid("model", format!("no model {name:?}; the server has {known:?}")))
        }
    }
}

/// Decoded images of a request.
struct Images {
    depth: DepthImage,
    ir: Option<IrImage>,
    fx: f64,
}

impl Images {
    /// The shot the library works on, with the default gripper.
    fn shot(&self) -> Shot<'_> {
        Shot { depth: &self.depth, ir: self.ir.as_ref(), fx: self.fx, gripper: Gripper::default() }
    }

    /// A stored scene without IR cannot feed a model that reads IR.
    fn require_ir(&self, m: &Model, id: i64) -> Result<(), AppError> {
        if m.needs_ir() && self.ir.is_none() {
            return Err(AppError::invalid("model", format!("scene {id} has no IR image; model {} reads IR", m.name)));
        }
        Ok(())
    }

    /// Parses the request poses against the image and answers their scores.
    fn classify(&self, m: &Model, poses: &str, max_poses: usize) -> Result<Json<Value>, AppError> {
        let poses = crate::poses::parse_request_poses(poses, self.depth.width, self.depth.height, max_poses)
            .map_err(|e| AppError::invalid(&e.field, e.to_string()))?;
        let scores = crate::scoring::classify(m, &self.shot(), &poses)?;
        Ok(Json(scores_json(&m.name, &poses, &scores)))
    }
}

fn decode(f: &Fields, limits: Limits, needs_ir: bool) -> Result<Images, AppError> {
    let depth_bytes = f
        .depth
        .as_ref()
        .ok_or_else(|| AppError::invalid("depth", "the field depth (16-bit PNG or .npy) is required"))?;
    let scale = crate::ingest::positive("depth_scale", f.depth_scale, DEFAULT_DEPTH_SCALE)?;
    let fx = crate::ingest::positive("fx", f.fx, DEFAULT_FX)?;
    if needs_ir && f.ir.is_none() {
        return Err(AppError::invalid("ir", "this model reads IR: the field ir is required"));
    }
    let (depth, ir) = imaging::decode_depth_ir(depth_bytes, f.ir.as_deref(), scale, limits)?;
    Ok(Images { depth, ir, fx })
}

/// The `/classify` answer: `{model, scores: [{x, y, theta, score}]}` (also what `grasplab classify` prints).
pub fn scores_json(model: &str, poses: &[GraspPose], scores: &[f32]) -> Value {
    let scores: Vec<Value> =
        poses.iter().zip(scores).map(|(p, s)| json!({"x": p.x, "y": p.y, "theta": p.theta, "score": s})).collect();
    json!({"model": model, "scores": scores})
}

/// `POST /classify` (multipart: `depth`, `ir`, `poses`; optional `model`, `depth_scale`, `fx`).
pub async fn classify(State(state): State<AppState>, multipart: Multipart) -> Result<Json<Value>, AppError> {
    let f = read_fields(multipart, &["depth", "ir", "poses", "model", "depth_scale", "fx"]).await?;
    let m = model(&state, f.model.as_deref())?;
    let poses_text = f.poses.clone().ok_or_else(|| {
        AppError::invalid("poses", "the field poses (JSON [{\"x\", \"y\", \"theta\"}] in pixels, radians) is required")
    })?;
    let (limits, max_poses) = (state.config().limits, state.config().max_poses);
    state.inference(move || decode(&f, limits, m.needs_ir())?.classify(&m, &poses_text, max_poses)).await?
}

/// Query of `/multigrasp`.
#[derive(Deserialize, Default)]
pub struct MultigraspQuery {
    /// `png` for the drawn image instead of JSON.
    format: Option<String>,
}

fn wants_png(q: &MultigraspQuery, headers: &HeaderMap) -> Result<bool, AppError> {
    match q.format.as_deref() {
        Some("png") => return Ok(true),
        Some("json") => return Ok(false),
        Some(other) => return Err(AppError::invalid("format", format!("format must be json or png, got {other:?}"))),
        None => {}
    }
    let accept = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).unwrap_or("");
    Ok(accept.contains("image/png") && !accept.contains("application/json"))
}

/// Runs multigrasp and answers JSON or the drawn PNG.
fn multigrasp_reply(m: &Model, img: &Images, p: &Params, png: bool, started: Instant, decoded: Instant) -> Response {
    let shot = img.shot();
    let out = match multigrasp::run(m, &shot, p) {
        Ok(o) => o,
        Err(e) => return AppError::from(e).into_response(),
    };
    let done = Instant::now();
    if png {
        return match imaging::png_rgb8(multigrasp::draw(&shot, &out.grasps)) {
            Ok(bytes) => ([(header::CONTENT_TYPE, "image/png")], bytes).into_response(),
            Err(e) => AppError::internal(e).into_response(),
        };
    }
    Json(multigrasp_json(&m.name, &out, Timings::between(started, decoded, done))).into_response()
}

/// Where a multigrasp request spent its time, in milliseconds.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Timings {
    /// Decoding the images.
    pub decode: f64,
    /// Running multigrasp.
    pub inference: f64,
    /// Both.
    pub total: f64,
}

impl Timings {
    /// The timings of a request started at `started`, decoded at `decoded`, done at `done`.
    pub fn between(started: Instant, decoded: Instant, done: Instant) -> Self {
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        Self { decode: ms(started, decoded), inference: ms(decoded, done), total: ms(started, done) }
    }
}

/// The `/multigrasp` answer (also what `grasplab multigrasp --json` prints).
pub fn multigrasp_json(model: &str, out: &multigrasp::Outcome, timings: Timings) -> Value {
    json!({
        "model": model,
        "grasps": out.grasps,
        "patches": out.patches,
        "poses_evaluated": out.poses_evaluated,
        "timings_ms": timings,
    })
}

/// `POST /multigrasp` (multipart: `depth`, `ir`; optional `model`, `threshold`, `stride`,
/// `padding`, `reevaluate`, `depth_scale`, `fx`; `?format=png` or `Accept: image/png` for the image).
pub async fn multigrasp(
    State(state): State<AppState>,
    Query(q): Query<MultigraspQuery>,
    headers: HeaderMap,
    multipart: Multipart,
) -> Result<Response, AppError> {
    let png = wants_png(&q, &headers)?;
    let f = read_fields(
        multipart,
        &["depth", "ir", "model", "threshold", "stride", "padding", "reevaluate", "depth_scale", "fx"],
    )
    .await?;
    let m = model(&state, f.model.as_deref())?;
    let p = Params::from_numbers(f.threshold, f.stride, f.padding, f.reevaluate)?;
    let limits = state.config().limits;
    state
        .inference(move || {
            let started = Instant::now();
            let img = decode(&f, limits, m.needs_ir())?;
            Ok(multigrasp_reply(&m, &img, &p, png, started, Instant::now()))
        })
        .await?
}

/// Body of `POST /api/scenes/{id}/classify`.
#[derive(Deserialize)]
pub struct SceneClassify {
    /// `[{"x", "y", "theta"}]` in image pixels and radians.
    poses: Value,
    /// Model name (default `grasp-ir-depth`).
    model: Option<String>,
}

fn scene_images(store: &crate::store::Store, id: i64) -> Result<Images, AppError> {
    let info = store.scene(id)?;
    let images = store.scene_images(&info)?;
    Ok(Images { depth: images.depth, ir: images.ir, fx: info.fx })
}

/// `POST /api/scenes/{id}/classify` (JSON `{"poses": [...], "model"?}`): scores poses on a stored scene.
pub async fn scene_classify(
    State(state): State<AppState>,
    Path(id): Path<i64>,
    body: Result<Json<SceneClassify>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<Value>, AppError> {
    let Json(req) = body?;
    let m = model(&state, req.model.as_deref())?;
    let max_poses = state.config().max_poses;
    let store = state.store().clone();
    state
        .inference(move || {
            let img = scene_images(&store, id)?;
            img.require_ir(&m, id)?;
            img.classify(&m, &req.poses.to_string(), max_poses)
        })
        .await?
}

/// Body of `POST /api/scenes/{id}/multigrasp` (every member optional).
#[derive(Deserialize, Default)]
pub struct SceneMultigrasp {
    model: Option<String>,
    threshold: Option<f64>,
    stride: Option<f64>,
    padding: Option<f64>,
    reevaluate: Option<bool>,
}

/// `POST /api/scenes/{id}/multigrasp`: multigrasp on a stored scene (the annotator's "predict").
pub async fn scene_multigrasp(
    State(state): State<AppState>,
    Path(id): Path<i64>,
    body: Option<Json<SceneMultigrasp>>,
) -> Result<Response, AppError> {
    let req = body.map(|Json(b)| b).unwrap_or_default();
    let m = model(&state, req.model.as_deref())?;
    let p = Params::from_numbers(req.threshold, req.stride, req.padding, req.reevaluate)?;
    let store = state.store().clone();
    state
        .inference(move || {
            let started = Instant::now();
            let img = scene_images(&store, id)?;
            img.require_ir(&m, id)?;
            Ok(multigrasp_reply(&m, &img, &p, false, started, Instant::now()))
        })
        .await?
}

/// The model list: each with its card, or why it failed to load.
pub fn models_json(registry: &classifier::Registry) -> Value {
    let models: Vec<Value> = registry
        .models
        .iter()
        .map(|(name, m)| match m {
            Ok(m) => json!({"name": name, "loaded": true, "channels": m.channels, "card": m.card}),
            Err(e) => json!({"name": name, "loaded": false, "error": e.to_string()}),
        })
        .collect();
    json!({"default": DEFAULT_MODEL, "models": models})
}

/// `GET /api/models`.
pub async fn list_models(State(state): State<AppState>) -> Result<Json<Value>, AppError> {
    let registry = state.models()?;
    Ok(Json(models_json(&registry)))
}

/// `POST /api/models/reload`: loads `models/` again and swaps it in; requests in flight finish
/// on the models they started with.
pub async fn reload_models(State(state): State<AppState>) -> Result<Json<Value>, AppError> {
    let registry = state.load_models().await?;
    Ok(Json(models_json(&registry)))
}

impl From<crate::scoring::ScoringError> for AppError {
    fn from(e: crate::scoring::ScoringError) -> Self {
        match e {
            crate::scoring::ScoringError::Patch(p) => Self::invalid(p.field(), p.to_string()),
            crate::scoring::ScoringError::Classifier(c) => c.into(),
        }
    }
}

impl From<multigrasp::ParamError> for AppError {
    fn from(e: multigrasp::ParamError) -> Self {
        Self::invalid(e.field, e.detail)
    }
}
