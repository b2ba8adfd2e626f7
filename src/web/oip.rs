//! The Open Inference Protocol v2 (the KServe / Triton REST protocol) on every role: `GET /v2`,
//! `/v2/health/live`, `/v2/health/ready`, `/v2/models/{name}`, `/v2/models/{name}/ready` and
//! `POST /v2/models/{name}/infer`, so plants can call grasplab from the clients (and load
//! balancers, and autoscalers) they already run, such as `tritonclient`.
//!
//! The models:
//! - each network as it is: `patches` FP32 `[P, C, 224, 224]` and `poses` FP32 `[P, N, 3]` give
//!   `success` FP32 `[P, N]`, through the split plans `/classify` uses ([`Model::score_batch`]);
//! - [`MULTIGRASP`], detection on the raw arrays a robot program holds: `depth` UINT16 `[H, W]`
//!   (units of the `depth_scale` parameter), `ir` UINT8 or UINT16 `[H, W]` (for models that read
//!   IR), and as request parameters `depth_scale`, `fx`, `model` (the network) and every option
//!   of `/multigrasp` (`method`, `top_k`, `nms_px`, `nms_deg`, `holes`, `cx`, `cy`, `turns`, `edge_margin`, `min_part_area_mm2`, `threshold`,
//!   `stride`, `padding`, `reevaluate`). Its outputs are the grasps, best first, as tensors of
//!   `[G]` (`x`, `y`, `theta`, `score`, `depth_m`, `width_px`, `width_m`, `clear`) and `[G, 3]`
//!   (`position_m`): exactly the members of the multipart `/multigrasp` answer.
//!
//! Tensor data comes as JSON (`data`, flat or nested, row-major) or with the binary tensor data
//! extension (`Inference-Header-Content-Length`: the JSON header, then each input's raw
//! little-endian bytes, `parameters.binary_data_size` each), which `tritonclient` uses by
//! default. Outputs are binary when the request asks (`binary_data_output`, or an output's
//! `binary_data`). Errors are the protocol's `{"error": "..."}`: 400 for a bad tensor (naming the
//! input), 404 for an unknown model, 503 while loading or when the queue is full.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Map, Value, json};

use super::inference::{model as network, options};
use super::wire::SceneMultigrasp;
use super::{AppError, AppState};
use crate::camera::{DEFAULT_DEPTH_SCALE, DEFAULT_FX};
use crate::classifier::{DEFAULT_MODEL, Model};
use crate::gripper::Gripper;
use crate::imaging::{DepthImage, IrImage};
use crate::multigrasp::{self, GeometryStatus, Outcome};
use crate::patch::{INPUT_SIZE, Shot};

/// The name of the detection model (it runs the network named by its `model` parameter).
pub const MULTIGRASP: &str = "multigrasp";
/// The binary tensor data extension's header: the length of the JSON part of a body.
pub const BINARY_HEADER: &str = "inference-header-content-length";
/// The one version every model has.
const VERSION: &str = "1";
/// Request parameters that clients (tritonclient) send and that change nothing here.
const IGNORED_PARAMETERS: &[&str] =
    &["binary_data_output", "sequence_id", "sequence_start", "sequence_end", "priority", "timeout"];
/// The `multigrasp` model's outputs, in the order answered.
const MULTIGRASP_OUTPUTS: &[(&str, &str)] = &[
    ("x", "FP64"),
    ("y", "FP64"),
    ("theta", "FP64"),
    ("score", "FP32"),
    ("depth_m", "FP64"),
    ("width_px", "FP64"),
    ("width_m", "FP64"),
    ("clear", "BOOL"),
    ("position_m", "FP64"),
];

/// A request the protocol answers with an error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OipError {
    /// A bad request: a tensor of the wrong name, datatype, shape or size, a bad parameter.
    #[error("{0}")]
    BadRequest(String),
    /// No such model.
    #[error("{0}")]
    NotFound(String),
    /// The body is larger than the server takes.
    #[error("{0}")]
    TooLarge(String),
    /// Not ready (loading, a model that failed to load) or overloaded; retry later.
    #[error("{0}")]
    Unavailable(String),
    /// The inference backend answered badly.
    #[error("{0}")]
    BadGateway(String),
    /// A failure of ours.
    #[error("{0}")]
    Internal(String),
}

impl OipError {
    fn status(&self) -> StatusCode {
        match self {
            Self::BadRequest(_) => StatusCode::BAD_REQUEST,
            Self::NotFound(_) => StatusCode::NOT_FOUND,
            Self::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            Self::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            Self::BadGateway(_) => StatusCode::BAD_GATEWAY,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl IntoResponse for OipError {
    fn into_response(self) -> Response {
        let status = self.status();
        let mut res = (status, Json(json!({"error": self.to_string()}))).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            res.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(1));
        }
        res
    }
}

impl From<AppError> for OipError {
    fn from(e: AppError) -> Self {
        let detail = match e.extra.get("field").and_then(Value::as_str) {
            Some(field) if !e.detail.contains(field) => format!("{field}: {}", e.detail),
            _ => e.detail,
        };
        match e.status.as_u16() {
            404 => Self::NotFound(detail),
            413 => Self::TooLarge(detail),
            502 => Self::BadGateway(detail),
            503 => Self::Unavailable(detail),
            s if s >= 500 => Self::Internal(detail),
            _ => Self::BadRequest(detail),
        }
    }
}

impl From<crate::classifier::ClassifierError> for OipError {
    fn from(e: crate::classifier::ClassifierError) -> Self {
        AppError::from(e).into()
    }
}

/// Splits a body into its JSON header and the binary data after it (`json_len`: the
/// [`BINARY_HEADER`] value; `None`: the whole body is JSON).
pub fn parse_body(body: &[u8], json_len: Option<usize>) -> Result<(Value, &[u8]), String> {
    let (head, rest) = match json_len {
        Some(n) => body
            .split_at_checked(n)
            .ok_or_else(|| format!("{BINARY_HEADER} is {n} but the body has only {} bytes", body.len()))?,
        None => (body, &body[body.len()..]),
    };
    let value: Value = serde_json::from_slice(head).map_err(|e| format!("the JSON header is malformed: {e}"))?;
    if !value.is_object() {
        return Err("the JSON header is not an object".into());
    }
    Ok((value, rest))
}

/// Tensor data of the datatypes the models take.
#[derive(Debug, Clone, PartialEq)]
enum Data {
    F32(Vec<f32>),
    U16(Vec<u16>),
    U8(Vec<u8>),
}

/// One input tensor as sent, its data decoded.
#[derive(Debug, Clone)]
struct Input {
    name: String,
    datatype: String,
    shape: Vec<usize>,
    data: Data,
}

impl Input {
    fn bad(&self, detail: impl std::fmt::Display) -> OipError {
        OipError::BadRequest(format!("input {}: {detail}", self.name))
    }

    /// Checks the datatype against those allowed.
    fn expect_type(&self, allowed: &[&str]) -> Result<(), OipError> {
        if !allowed.contains(&self.datatype.as_str()) {
            return Err(self.bad(format!("datatype {} where {} is expected", self.datatype, allowed.join(" or "))));
        }
        Ok(())
    }

    /// Checks the shape against a pattern (`None`: any size) and returns it.
    fn expect_shape(&self, pattern: &[Option<usize>], describe: &str) -> Result<&[usize], OipError> {
        let fits =
            self.shape.len() == pattern.len() && self.shape.iter().zip(pattern).all(|(s, p)| p.is_none_or(|p| *s == p));
        if !fits {
            return Err(self.bad(format!("shape {:?} where {describe} is expected", self.shape)));
        }
        Ok(&self.shape)
    }
}

/// The byte size of one element of `datatype`, for the datatypes read.
fn element_size(datatype: &str) -> Option<usize> {
    match datatype {
        "FP32" => Some(4),
        "UINT16" => Some(2),
        "UINT8" => Some(1),
        _ => None,
    }
}

/// Flattens nested JSON arrays, row-major, into `out` (bounded by `limit` values).
fn flatten<'a>(v: &'a Value, out: &mut Vec<&'a Value>, limit: usize) -> Result<(), String> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|x| flatten(x, out, limit)),
        other if out.len() < limit => {
            out.push(other);
            Ok(())
        }
        _ => Err("holds more values than its shape".into()),
    }
}

/// Decodes the inputs of a request: JSON `data` or binary data, each checked against its shape.
fn read_inputs(head: &Value, binary: &[u8], max_values: usize) -> Result<Vec<Input>, OipError> {
    let bad = |s: String| OipError::BadRequest(s);
    let list =
        head.get("inputs").and_then(Value::as_array).ok_or_else(|| bad("the request has no inputs list".into()))?;
    let mut offset = 0usize;
    let mut inputs = Vec::with_capacity(list.len());
    for (i, raw) in list.iter().enumerate() {
        let name = raw.get("name").and_then(Value::as_str).ok_or_else(|| bad(format!("input {i} has no name")))?;
        let fail = |detail: String| OipError::BadRequest(format!("input {name}: {detail}"));
        if inputs.iter().any(|x: &Input| x.name == name) {
            return Err(fail("given twice".into()));
        }
        let datatype = raw.get("datatype").and_then(Value::as_str).ok_or_else(|| fail("no datatype".into()))?;
        let size = element_size(datatype)
            .ok_or_else(|| fail(format!("datatype {datatype} is not one this server reads (FP32, UINT16, UINT8)")))?;
        let shape: Vec<usize> = raw
            .get("shape")
            .and_then(Value::as_array)
            .ok_or_else(|| fail("no shape".into()))?
            .iter()
            .map(|d| d.as_u64().map(|d| d as usize))
            .collect::<Option<_>>()
            .ok_or_else(|| fail("the shape must be whole numbers ≥ 0".into()))?;
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .filter(|&c| c <= max_values)
            .ok_or_else(|| fail(format!("shape {shape:?} is larger than this server takes")))?;
        let binary_size = raw.get("parameters").and_then(|p| p.get("binary_data_size"));
        let data = match binary_size {
            Some(n) => {
                let n = n
                    .as_u64()
                    .map(|n| n as usize)
                    .ok_or_else(|| fail("binary_data_size must be a whole number".into()))?;
                if n != count * size {
                    return Err(fail(format!(
                        "{n} bytes of binary data where shape {shape:?} of {datatype} has {}",
                        count * size
                    )));
                }
                let bytes = offset
                    .checked_add(n)
                    .and_then(|end| binary.get(offset..end))
                    .ok_or_else(|| fail(format!("binary_data_size {n} runs past the end of the body")))?;
                offset += n;
                match datatype {
                    "FP32" => {
                        Data::F32(bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
                    }
                    "UINT16" => Data::U16(bytes.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect()),
                    _ => Data::U8(bytes.to_vec()),
                }
            }
            None => {
                let data = raw.get("data").ok_or_else(|| fail("no data (and no binary_data_size)".into()))?;
                let mut flat = Vec::with_capacity(count.min(1 << 20));
                flatten(data, &mut flat, count).map_err(fail)?;
                if flat.len() != count {
                    return Err(fail(format!("{} values where shape {shape:?} has {count}", flat.len())));
                }
                let number = |v: &Value| v.as_f64().ok_or_else(|| fail(format!("{v} is not a number")));
                let whole = |v: &Value, max: u64| {
                    v.as_u64().filter(|&u| u <= max).ok_or_else(|| fail(format!("{v} is not a {datatype} value")))
                };
                match datatype {
                    "FP32" => Data::F32(flat.iter().map(|v| number(v).map(|f| f as f32)).collect::<Result<_, _>>()?),
                    "UINT16" => Data::U16(
                        flat.iter().map(|v| whole(v, u16::MAX as u64).map(|u| u as u16)).collect::<Result<_, _>>()?,
                    ),
                    _ => Data::U8(
                        flat.iter().map(|v| whole(v, u8::MAX as u64).map(|u| u as u8)).collect::<Result<_, _>>()?,
                    ),
                }
            }
        };
        inputs.push(Input { name: name.to_string(), datatype: datatype.to_string(), shape, data });
    }
    if offset != binary.len() {
        return Err(bad(format!("{} bytes of binary data follow the inputs' {offset}", binary.len())));
    }
    Ok(inputs)
}

/// Takes the inputs a model reads out of `inputs`, refusing any other.
fn take(inputs: Vec<Input>, names: &[&str]) -> Result<Vec<Option<Input>>, OipError> {
    if let Some(other) = inputs.iter().find(|i| !names.contains(&i.name.as_str())) {
        return Err(OipError::BadRequest(format!(
            "input {}: no such input; this model reads {}",
            other.name,
            names.join(", ")
        )));
    }
    let mut inputs = inputs;
    Ok(names.iter().map(|n| inputs.iter().position(|i| i.name == *n).map(|p| inputs.swap_remove(p))).collect())
}

/// One output tensor.
#[derive(Debug, Clone, PartialEq)]
enum OutData {
    F32(Vec<f32>),
    F64(Vec<f64>),
    Bool(Vec<bool>),
}

/// One output as answered.
struct Output {
    name: &'static str,
    datatype: &'static str,
    shape: Vec<usize>,
    data: OutData,
}

impl Output {
    fn bytes(&self) -> Vec<u8> {
        match &self.data {
            OutData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            OutData::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            OutData::Bool(v) => v.iter().map(|&b| b as u8).collect(),
        }
    }

    fn json_data(&self) -> Value {
        match &self.data {
            OutData::F32(v) => json!(v),
            OutData::F64(v) => json!(v),
            OutData::Bool(v) => json!(v),
        }
    }
}

/// The answer: the outputs asked for (all when none are named), binary where asked.
fn respond(head: &Value, model: &str, parameters: Value, outputs: Vec<Output>) -> Result<Response, OipError> {
    let all_binary = head["parameters"]["binary_data_output"].as_bool().unwrap_or(false);
    let chosen: Vec<(Output, bool)> = match head.get("outputs").and_then(Value::as_array) {
        None => outputs.into_iter().map(|o| (o, all_binary)).collect(),
        Some(asked) => {
            let mut outputs = outputs;
            let mut chosen = Vec::with_capacity(asked.len());
            for a in asked {
                let name = a.get("name").and_then(Value::as_str).unwrap_or("");
                let Some(p) = outputs.iter().position(|o| o.name == name) else {
                    return Err(OipError::BadRequest(format!("output {name:?}: no such output of model {model}")));
                };
                let binary = a["parameters"]["binary_data"].as_bool().unwrap_or(all_binary);
                chosen.push((outputs.swap_remove(p), binary));
            }
            chosen
        }
    };
    let mut tail = Vec::new();
    let described: Vec<Value> = chosen
        .iter()
        .map(|(o, binary)| {
            let mut v = json!({"name": o.name, "datatype": o.datatype, "shape": o.shape});
            if *binary {
                let bytes = o.bytes();
                v["parameters"] = json!({"binary_data_size": bytes.len()});
                tail.extend(bytes);
            } else {
                v["data"] = o.json_data();
            }
            v
        })
        .collect();
    let mut answer =
        json!({"model_name": model, "model_version": VERSION, "parameters": parameters, "outputs": described});
    if let Some(id) = head.get("id") {
        answer["id"] = id.clone();
    }
    let text = answer.to_string();
    if chosen.iter().all(|(_, b)| !b) {
        return Ok(([(header::CONTENT_TYPE, "application/json")], text).into_response());
    }
    let json_len = text.len();
    let mut body = text.into_bytes();
    body.extend(tail);
    Ok(([(header::CONTENT_TYPE, "application/octet-stream")], [(BINARY_HEADER, json_len.to_string())], body)
        .into_response())
}

/// `GET /v2`: the server's metadata.
pub async fn server_metadata() -> Json<Value> {
    Json(json!({"name": "grasplab", "version": env!("CARGO_PKG_VERSION"), "extensions": ["binary_tensor_data"]}))
}

/// `GET /v2/health/live`.
pub async fn live() -> Json<Value> {
    Json(json!({"live": true}))
}

/// `GET /v2/health/ready`: 200 once the models are loaded, else 503.
pub async fn ready(State(state): State<AppState>) -> Response {
    let ready = state.inner.models_loaded.load(Ordering::Acquire);
    let status = if ready { StatusCode::OK } else { StatusCode::SERVICE_UNAVAILABLE };
    (status, Json(json!({"ready": ready}))).into_response()
}

/// What `/v2/models/{name}` names: a network, or detection.
enum Named {
    Network(Arc<Model>),
    Multigrasp,
}

/// Looks a model up: 404 unknown, 503 while loading or for a model that failed to load.
fn lookup(state: &AppState, name: &str) -> Result<Named, OipError> {
    let registry = state.models()?;
    match registry.models.get(name) {
        Some(Ok(m)) => Ok(Named::Network(m.clone())),
        Some(Err(e)) => Err(OipError::Unavailable(format!("model {name} failed to load: {e}"))),
        None if name == MULTIGRASP => Ok(Named::Multigrasp),
        None => {
            let mut known: Vec<&str> = registry.models.keys().map(String::as_str).collect();
            known.push(MULTIGRASP);
            Err(OipError::NotFound(format!("no model {name:?}; this server has {known:?}")))
        }
    }
}

fn tensor(name: &str, datatype: &str, shape: Value) -> Value {
    json!({"name": name, "datatype": datatype, "shape": shape})
}

/// `GET /v2/models/{name}`: inputs and outputs with their datatypes and shapes (-1: any size).
pub async fn model_metadata(State(state): State<AppState>, Path(name): Path<String>) -> Result<Json<Value>, OipError> {
    let (platform, inputs, outputs, parameters) = match lookup(&state, &name)? {
        Named::Network(m) => (
            "grasplab_tract",
            vec![
                tensor("patches", "FP32", json!([-1, m.channels.len(), INPUT_SIZE, INPUT_SIZE])),
                tensor("poses", "FP32", json!([-1, -1, 3])),
            ],
            vec![tensor("success", "FP32", json!([-1, -1]))],
            json!({"channels": m.channels, "source": m.source.describe(), "backend": m.backend()}),
        ),
        Named::Multigrasp => {
            let outputs = MULTIGRASP_OUTPUTS
                .iter()
                .map(|(n, t)| tensor(n, t, if *n == "position_m" { json!([-1, 3]) } else { json!([-1]) }))
                .collect();
            (
                "grasplab_multigrasp",
                // IR may also be UINT8; metadata has room for one datatype.
                vec![tensor("depth", "UINT16", json!([-1, -1])), tensor("ir", "UINT16", json!([-1, -1]))],
                outputs,
                json!({"default_model": DEFAULT_MODEL, "ir_datatypes": ["UINT8", "UINT16"],
                       "parameters": ["depth_scale", "fx", "model", "method", "top_k", "nms_px", "nms_deg", "holes",
                                      "cx", "cy", "threshold", "stride", "padding", "reevaluate", "turns", "edge_margin", "min_part_area_mm2"]}),
            )
        }
    };
    Ok(Json(json!({
        "name": name, "versions": [VERSION], "platform": platform,
        "inputs": inputs, "outputs": outputs, "parameters": parameters,
    })))
}

/// `GET /v2/models/{name}/ready`: 200 when it serves, 404 unknown, 503 not (yet) serving.
pub async fn model_ready(State(state): State<AppState>, Path(name): Path<String>) -> Result<Json<Value>, OipError> {
    lookup(&state, &name)?;
    Ok(Json(json!({"name": name, "ready": true})))
}

/// `POST /v2/models/{name}/infer`.
pub async fn infer(
    State(state): State<AppState>,
    Path(name): Path<String>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, OipError> {
    let body = body.map_err(|r| match r.status() {
        StatusCode::PAYLOAD_TOO_LARGE => OipError::TooLarge(r.body_text()),
        _ => OipError::BadRequest(r.body_text()),
    })?;
    let named = lookup(&state, &name)?;
    let json_len = match headers.get(BINARY_HEADER) {
        None => None,
        Some(v) => Some(
            v.to_str()
                .ok()
                .and_then(|s| s.trim().parse::<usize>().ok())
                .ok_or_else(|| OipError::BadRequest(format!("{BINARY_HEADER} must be a whole number of bytes")))?,
        ),
    };
    let (head, binary) = parse_body(&body, json_len).map_err(OipError::BadRequest)?;
    // No tensor holds more values than the body has bytes (the smallest datatype has one).
    let inputs = read_inputs(&head, binary, state.config().max_body)?;
    match named {
        Named::Network(m) => infer_network(&state, m, &head, inputs).await,
        Named::Multigrasp => infer_multigrasp(&state, &head, inputs).await,
    }
}

async fn infer_network(
    state: &AppState,
    m: Arc<Model>,
    head: &Value,
    inputs: Vec<Input>,
) -> Result<Response, OipError> {
    let mut it = take(inputs, &["patches", "poses"])?.into_iter();
    let required =
        |i: Option<Input>, name: &str| i.ok_or_else(|| OipError::BadRequest(format!("input {name} is required")));
    let (patches, poses) = (required(it.next().flatten(), "patches")?, required(it.next().flatten(), "poses")?);
    patches.expect_type(&["FP32"])?;
    poses.expect_type(&["FP32"])?;
    let c = m.channels.len();
    let p =
        patches.expect_shape(&[None, Some(c), Some(INPUT_SIZE), Some(INPUT_SIZE)], &format!("[P, {c}, 224, 224]"))?[0];
    let n = poses.expect_shape(&[Some(p), None, Some(3)], &format!("[{p}, N, 3]"))?[1];
    let (Data::F32(patch_data), Data::F32(pose_data)) = (patches.data, poses.data) else {
        return Err(OipError::Internal("FP32 inputs not decoded as FP32".into()));
    };
    let model = m.clone();
    let scores = state.inference(move || model.score_batch(&patch_data, &pose_data, n)).await??;
    let outputs = vec![Output { name: "success", datatype: "FP32", shape: vec![p, n], data: OutData::F32(scores) }];
    respond(head, &m.name, json!({}), outputs)
}

/// The request parameters of `multigrasp`: the camera, then the detection options as the
/// scene form's JSON members.
fn multigrasp_parameters(head: &Value) -> Result<(f64, f64, SceneMultigrasp), OipError> {
    let bad = |s: String| OipError::BadRequest(s);
    let mut members = Map::new();
    let (mut depth_scale, mut fx) = (None, None);
    if let Some(params) = head.get("parameters") {
        let params = params.as_object().ok_or_else(|| bad("parameters must be an object".into()))?;
        for (k, v) in params {
            let number = || v.as_f64().ok_or_else(|| bad(format!("parameter {k}: {v} is not a number")));
            match k.as_str() {
                "depth_scale" => depth_scale = Some(number()?),
                "fx" => fx = Some(number()?),
                // A hole share may come as a number.
                "holes" if v.is_number() => {
                    members.insert(k.clone(), Value::String(v.to_string()));
                }
                "model" | "threshold" | "stride" | "padding" | "reevaluate" | "method" | "top_k" | "nms_px"
                | "nms_deg" | "holes" | "cx" | "cy" | "turns" | "edge_margin" | "min_part_area_mm2" => {
                    members.insert(k.clone(), v.clone());
                }
                k if IGNORED_PARAMETERS.contains(&k) => {}
                other => return Err(bad(format!("parameter {other}: not one multigrasp takes"))),
            }
        }
    }
    let d: SceneMultigrasp =
        serde_json::from_value(Value::Object(members)).map_err(|e| bad(format!("parameters: {e}")))?;
    let depth_scale =
        crate::ingest::positive("depth_scale", depth_scale, DEFAULT_DEPTH_SCALE).map_err(AppError::from)?;
    let fx = crate::ingest::positive("fx", fx, DEFAULT_FX).map_err(AppError::from)?;
    Ok((depth_scale, fx, d))
}

async fn infer_multigrasp(state: &AppState, head: &Value, inputs: Vec<Input>) -> Result<Response, OipError> {
    let (depth_scale, fx, d) = multigrasp_parameters(head)?;
    let mut it = take(inputs, &["depth", "ir"])?.into_iter();
    let depth = it.next().flatten().ok_or_else(|| OipError::BadRequest("input depth is required".into()))?;
    let ir = it.next().flatten();
    depth.expect_type(&["UINT16"])?;
    let (h, w) = match depth.expect_shape(&[None, None], "[H, W]")? {
        [h, w] => (*h, *w),
        _ => return Err(OipError::Internal("a checked shape changed".into())),
    };
    let limits = state.config().limits;
    if w == 0 || h == 0 || w > limits.max_width as usize || h > limits.max_height as usize {
        let (mw, mh) = (limits.max_width, limits.max_height);
        return Err(depth.bad(format!("{w}×{h} pixels; images must be 1×1 to {mw}×{mh}")));
    }
    let m = network(state, d.model.as_deref())?;
    options(&d, w as u32, h as u32)?;
    let ir_image = match ir {
        None if m.needs_ir() => {
            return Err(OipError::BadRequest(format!("input ir is required: model {} reads IR", m.name)));
        }
        None => None,
        Some(ir) => {
            ir.expect_type(&["UINT8", "UINT16"])?;
            ir.expect_shape(&[Some(h), Some(w)], &format!("[{h}, {w}], the depth's"))?;
            let (data, bits) = match ir.data {
                Data::U8(v) => (v.into_iter().map(u16::from).collect(), 8),
                Data::U16(v) => (v, 16),
                Data::F32(_) => return Err(OipError::Internal("IR decoded as FP32".into())),
            };
            Some(IrImage { width: w as u32, height: h as u32, data, bits })
        }
    };
    let Data::U16(units) = depth.data else {
        return Err(OipError::Internal("UINT16 depth not decoded as UINT16".into()));
    };
    let depth_image = DepthImage::new(w as u32, h as u32, units, depth_scale);
    let model = m.clone();
    let out = state
        .inference(move || -> Result<Outcome, AppError> {
            let opts = options(&d, w as u32, h as u32)?;
            let shot = Shot { depth: &depth_image, ir: ir_image.as_ref(), fx, gripper: Gripper::default() };
            Ok(multigrasp::run(&model, &shot, &opts)?)
        })
        .await??;
    let parameters = json!({
        "model": m.name, "method": out.method, "patches": out.patches, "poses_evaluated": out.poses_evaluated,
    });
    respond(head, MULTIGRASP, parameters, grasp_tensors(&out))
}

/// The grasps of `out` as the `multigrasp` model's outputs.
fn grasp_tensors(out: &Outcome) -> Vec<Output> {
    let g = &out.grasps;
    let n = g.len();
    let f64s = |name: &'static str, f: fn(&multigrasp::Grasp) -> f64| Output {
        name,
        datatype: "FP64",
        shape: vec![n],
        data: OutData::F64(g.iter().map(f).collect()),
    };
    vec![
        f64s("x", |g| g.x),
        f64s("y", |g| g.y),
        f64s("theta", |g| g.theta),
        Output {
            name: "score",
            datatype: "FP32",
            shape: vec![n],
            data: OutData::F32(g.iter().map(|g| g.score).collect()),
        },
        f64s("depth_m", |g| g.depth_m),
        f64s("width_px", |g| g.width_px),
        f64s("width_m", |g| g.width_m),
        Output {
            name: "clear",
            datatype: "BOOL",
            shape: vec![n],
            data: OutData::Bool(g.iter().map(|g| g.geometry.status == GeometryStatus::Clear).collect()),
        },
        Output {
            name: "position_m",
            datatype: "FP64",
            shape: vec![n, 3],
            data: OutData::F64(g.iter().flat_map(|g| g.position_m).collect()),
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bodies_split_at_the_header_length() {
        let body = br#"{"inputs": []}abcd"#;
        let (head, rest) = parse_body(body, Some(14)).unwrap();
        assert_eq!(head["inputs"], json!([]));
        assert_eq!(rest, b"abcd");
        assert!(parse_body(body, Some(99)).is_err());
        assert!(parse_body(b"[1]", None).is_err());
    }

    #[test]
    fn inputs_decode_from_json_and_binary_and_name_the_one_at_fault() {
        let head = json!({"inputs": [
            {"name": "a", "datatype": "UINT16", "shape": [2, 2], "data": [[1, 2], [3, 65535]]},
            {"name": "b", "datatype": "FP32", "shape": [2], "parameters": {"binary_data_size": 8}},
        ]});
        let binary: Vec<u8> = [1.5f32, -2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let inputs = read_inputs(&head, &binary, 1000).unwrap();
        assert_eq!(inputs[0].data, Data::U16(vec![1, 2, 3, 65535]));
        assert_eq!(inputs[1].data, Data::F32(vec![1.5, -2.0]));
        let short = json!({"inputs": [{"name": "depth", "datatype": "UINT16", "shape": [2, 2], "data": [1, 2, 3]}]});
        let e = read_inputs(&short, &[], 1000).unwrap_err().to_string();
        assert!(e.contains("input depth") && e.contains("3 values"), "{e}");
        let over = json!({"inputs": [{"name": "ir", "datatype": "UINT8", "shape": [1], "data": [256]}]});
        assert!(read_inputs(&over, &[], 1000).unwrap_err().to_string().contains("input ir"));
        let bytes =
            json!({"inputs": [{"name": "p", "datatype": "FP32", "shape": [3], "parameters": {"binary_data_size": 8}}]});
        assert!(read_inputs(&bytes, &binary, 1000).unwrap_err().to_string().contains("input p: 8 bytes"));
        let huge =
            json!({"inputs": [{"name": "h", "datatype": "FP32", "shape": [1u64 << 40, 1u64 << 40], "data": []}]});
        assert!(read_inputs(&huge, &[], 1000).unwrap_err().to_string().contains("input h"));
    }
}
