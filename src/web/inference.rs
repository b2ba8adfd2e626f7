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
use super::wire::{self, SceneClassify, SceneMultigrasp, Scores, Timings};
use super::{AppError, AppState};
use crate::camera::{DEFAULT_DEPTH_SCALE, DEFAULT_FX};
use crate::classifier::{self, DEFAULT_MODEL, Model};
use crate::gripper::Gripper;
use crate::imaging::{self, DepthImage, IrImage, Limits};
use crate::multigrasp::{self, HolePolicy, Method, Options, Params};
use crate::patch::Shot;

/// The fields of an inference request, as sent: the images, the poses (classify) and the
/// detection options (multigrasp; the same members as the scene form's JSON body).
#[derive(Default)]
struct Fields {
    depth: Option<Bytes>,
    ir: Option<Bytes>,
    poses: Option<String>,
    depth_scale: Option<f64>,
    fx: Option<f64>,
    detect: SceneMultigrasp,
}

/// A request's `turns`, checked: one of [`classifier::TURN_COUNTS`].
pub(super) fn turns(t: Option<f64>) -> Result<Option<usize>, AppError> {
    match t {
        None => Ok(None),
        Some(t) => classifier::turn_count(t).map(Some).ok_or_else(|| {
            AppError::invalid("turns", format!("turns must be one of {:?}, got {t}", classifier::TURN_COUNTS))
        }),
    }
}

/// The multipart fields `/classify` takes.
const CLASSIFY_FIELDS: &[&str] = &["depth", "ir", "poses", "model", "depth_scale", "fx", "turns"];
/// The multipart fields `/multigrasp` takes.
const MULTIGRASP_FIELDS: &[&str] = &[
    "depth",
    "ir",
    "model",
    "threshold",
    "stride",
    "padding",
    "reevaluate",
    "depth_scale",
    "fx",
    "method",
    "top_k",
    "nms_px",
    "nms_deg",
    "holes",
    "cx",
    "cy",
    "turns",
    "edge_margin",
    "min_part_area_mm2",
];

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
        let d = &mut f.detect;
        match name.as_str() {
            "depth" => f.depth = Some(bytes),
            "ir" => f.ir = Some(bytes),
            "poses" => f.poses = Some(text("poses", &bytes)?),
            "model" => d.model = Some(text("model", &bytes)?.trim().to_string()),
            "depth_scale" => f.depth_scale = Some(number("depth_scale", &bytes)?),
            "fx" => f.fx = Some(number("fx", &bytes)?),
            "threshold" => d.threshold = Some(number("threshold", &bytes)?),
            "stride" => d.stride = Some(number("stride", &bytes)?),
            "padding" => d.padding = Some(number("padding", &bytes)?),
            "top_k" => d.top_k = Some(number("top_k", &bytes)?),
            "nms_px" => d.nms_px = Some(number("nms_px", &bytes)?),
            "nms_deg" => d.nms_deg = Some(number("nms_deg", &bytes)?),
            "cx" => d.cx = Some(number("cx", &bytes)?),
            "cy" => d.cy = Some(number("cy", &bytes)?),
            "turns" => d.turns = Some(number("turns", &bytes)?),
            "edge_margin" => d.edge_margin = Some(number("edge_margin", &bytes)?),
            "min_part_area_mm2" => d.min_part_area_mm2 = Some(number("min_part_area_mm2", &bytes)?),
            "method" => d.method = Some(text("method", &bytes)?.trim().to_string()),
            "holes" => d.holes = Some(text("holes", &bytes)?.trim().to_string()),
            "reevaluate" => {
                d.reevaluate = Some(match text("reevaluate", &bytes)?.trim() {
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

/// The detection options of a request, checked. The principal point is checked against the
/// image's `width`×`height` (before decoding, pass `u32::MAX` for both to check the rest).
pub(super) fn options(d: &SceneMultigrasp, width: u32, height: u32) -> Result<Options, AppError> {
    let method = match d.method.as_deref() {
        None => Method::default(),
        Some(name) => Method::from_name(name)
            .ok_or_else(|| AppError::invalid("method", format!("method must be exact or thesis, got {name:?}")))?,
    };
    let holes = match d.holes.as_deref() {
        None => multigrasp::DEFAULT_HOLES,
        Some(name) => HolePolicy::from_name(name).ok_or_else(|| {
            AppError::invalid("holes", format!("holes must be free, unknown or a share from 0 to 1, got {name:?}"))
        })?,
    };
    // Its range is the library's check (`Options::validate`); only wholeness is the request's.
    let top_k = match d.top_k {
        Some(k) if k.fract() != 0.0 || k < 0.0 => {
            return Err(AppError::invalid("top_k", format!("top_k must be a whole number, got {k}")));
        }
        k => k.map(|k| k as usize),
    };
    let params = Params::from_numbers(d.threshold, d.stride, d.padding, d.reevaluate)?;
    // Its range is the library's check; only wholeness is the request's.
    let edge_margin = match d.edge_margin {
        None => multigrasp::DEFAULT_EDGE_MARGIN_PX,
        Some(m) if m.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&m) => m as u32,
        Some(m) => {
            return Err(AppError::invalid(
                "edge_margin",
                format!("edge_margin must be a whole number of pixels, got {m}"),
            ));
        }
    };
    let opts = Options {
        method,
        params,
        min_score: d.threshold.map(|t| t as f32),
        top_k,
        nms_px: d.nms_px,
        nms_deg: d.nms_deg,
        holes,
        cx: d.cx,
        cy: d.cy,
        turns: turns(d.turns)?,
        edge_margin,
        min_part_area_mm2: d.min_part_area_mm2.unwrap_or(multigrasp::DEFAULT_MIN_PART_AREA_MM2),
        ..Options::default()
    };
    Ok(opts.validate(width, height)?)
}

/// Looks a model up, or says which exist.
pub(super) fn model(state: &AppState, name: Option<&str>) -> Result<Arc<Model>, AppError> {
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

    /// Parses the request poses against the image and answers their scores, at `turns`
    /// test-time turns (the model's when `None`).
    fn classify(
        &self,
        m: &Model,
        poses: &str,
        max_poses: usize,
        turns: Option<usize>,
    ) -> Result<Json<Scores>, AppError> {
        let poses = crate::poses::parse_request_poses(poses, self.depth.width, self.depth.height, max_poses)
            .map_err(|e| AppError::invalid(&e.field, e.to_string()))?;
        let scores = crate::scoring::classify_turned(m, &self.shot(), &poses, turns.unwrap_or(m.turns))?;
        Ok(Json(Scores::new(&m.name, &poses, &scores)))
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

/// `POST /classify` (multipart: `depth`, `ir`, `poses`; optional `model`, `depth_scale`, `fx`,
/// `turns`).
pub async fn classify(State(state): State<AppState>, multipart: Multipart) -> Result<Json<Scores>, AppError> {
    let f = read_fields(multipart, CLASSIFY_FIELDS).await?;
    let m = model(&state, f.detect.model.as_deref())?;
    let turns = turns(f.detect.turns)?;
    let poses_text = f.poses.clone().ok_or_else(|| {
        AppError::invalid("poses", "the field poses (JSON [{\"x\", \"y\", \"theta\"}] in pixels, radians) is required")
    })?;
    let (limits, max_poses) = (state.config().limits, state.config().max_poses);
    state.inference(move || decode(&f, limits, m.needs_ir())?.classify(&m, &poses_text, max_poses, turns)).await?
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

/// Runs detection and answers JSON or the drawn PNG.
fn multigrasp_reply(
    m: &Model,
    img: &Images,
    d: &SceneMultigrasp,
    png: bool,
    started: Instant,
    decoded: Instant,
) -> Result<Response, AppError> {
    let opts = options(d, img.depth.width, img.depth.height)?;
    let shot = img.shot();
    let out = multigrasp::run(m, &shot, &opts)?;
    let done = Instant::now();
    if png {
        let bytes = imaging::png_rgb8(multigrasp::draw(&shot, &out.grasps)).map_err(AppError::internal)?;
        return Ok(([(header::CONTENT_TYPE, "image/png")], bytes).into_response());
    }
    Ok(Json(wire::Multigrasp::new(&m.name, &out, Timings::between(started, decoded, done))).into_response())
}

/// `POST /multigrasp` (multipart: `depth`, `ir`; optional `model`, `method`, `top_k`, `nms_px`,
/// `nms_deg`, `holes`, `cx`, `cy`, `turns`, `edge_margin`, `min_part_area_mm2`, `threshold`, `stride`, `padding`, `reevaluate`,
/// `depth_scale`, `fx`; `?format=png` or `Accept: image/png` for the image).
pub async fn multigrasp(
    State(state): State<AppState>,
    Query(q): Query<MultigraspQuery>,
    headers: HeaderMap,
    multipart: Multipart,
) -> Result<Response, AppError> {
    let png = wants_png(&q, &headers)?;
    let f = read_fields(multipart, MULTIGRASP_FIELDS).await?;
    let m = model(&state, f.detect.model.as_deref())?;
    // Everything but the principal point is checked before the job is queued.
    options(&f.detect, u32::MAX, u32::MAX)?;
    let limits = state.config().limits;
    state
        .inference(move || {
            let started = Instant::now();
            let img = decode(&f, limits, m.needs_ir())?;
            multigrasp_reply(&m, &img, &f.detect, png, started, Instant::now())
        })
        .await?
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
) -> Result<Json<Scores>, AppError> {
    let Json(req) = body?;
    let m = model(&state, req.model.as_deref())?;
    let turns = turns(req.turns)?;
    let max_poses = state.config().max_poses;
    let store = state.try_store()?.clone();
    state
        .inference(move || {
            let img = scene_images(&store, id)?;
            img.require_ir(&m, id)?;
            img.classify(&m, &req.poses.to_string(), max_poses, turns)
        })
        .await?
}

/// `POST /api/scenes/{id}/multigrasp`: detection on a stored scene (the annotator's "predict"),
/// with the same options as `/multigrasp` as JSON members.
pub async fn scene_multigrasp(
    State(state): State<AppState>,
    Path(id): Path<i64>,
    body: Option<Json<SceneMultigrasp>>,
) -> Result<Response, AppError> {
    let req = body.map(|Json(b)| b).unwrap_or_default();
    let m = model(&state, req.model.as_deref())?;
    options(&req, u32::MAX, u32::MAX)?;
    let store = state.try_store()?.clone();
    state
        .inference(move || {
            let started = Instant::now();
            let img = scene_images(&store, id)?;
            img.require_ir(&m, id)?;
            multigrasp_reply(&m, &img, &req, false, started, Instant::now())
        })
        .await?
}

/// The model list: each with its card, or why it failed to load.
pub fn models_json(registry: &classifier::Registry) -> Value {
    let models: Vec<Value> = registry
        .models
        .iter()
        .map(|(name, m)| match m {
            Ok(m) => json!({
                "name": name, "loaded": true, "channels": m.channels, "card": m.card,
                "source": m.source.describe(), "backend": m.backend(),
            }),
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

/// `POST /api/models/reload`: reads the models folder again (`--models`; the compiled-in models
/// stay planned) and swaps the set in; requests in flight finish on the models they started with.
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

impl From<multigrasp::OptionError> for AppError {
    fn from(e: multigrasp::OptionError) -> Self {
        Self::invalid(e.field, e.detail)
    }
}

impl From<multigrasp::DetectError> for AppError {
    fn from(e: multigrasp::DetectError) -> Self {
        match e {
            multigrasp::DetectError::Scoring(s) => s.into(),
            multigrasp::DetectError::GroundTruth(g) => Self::internal(g),
        }
    }
}
