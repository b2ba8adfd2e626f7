//! Label handlers: versioned get/replace, thesis/Cornell export and import (SPEC §4).

use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::Value;

use super::wire::{ImportedLabels, LabelInput, LabelSet};
use super::{AppError, AppState};
use crate::labels::{self, Corners, Label, LabelClass};

/// Query of the label endpoints.
#[derive(Deserialize, Default)]
pub struct FormatQuery {
    /// `json` (default), `thesis` or `cornell`.
    format: Option<String>,
    /// For Cornell: which class (`positive`, default, or `negative`).
    class: Option<String>,
}

fn cornell_class(q: &FormatQuery) -> Result<LabelClass, AppError> {
    match q.class.as_deref() {
        None => Ok(LabelClass::Positive),
        Some(c) => LabelClass::parse(c)
            .ok_or_else(|| AppError::invalid("class", format!("class {c:?} is neither positive nor negative"))),
    }
}

/// `GET /api/scenes/{id}/labels[?format=thesis|cornell[&class=negative]]`.
pub async fn get(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
    q: Result<Query<FormatQuery>, QueryRejection>,
) -> Result<Response, AppError> {
    let Path(id) = id?;
    let Query(q) = q?;
    let (version, stored) = state.blocking(move |s| Ok(s.labels(id)?)).await?;
    let plain: Vec<Label> = stored.iter().map(|(_, l)| *l).collect();
    match q.format.as_deref().unwrap_or("json") {
        "json" => Ok(Json(LabelSet::new(version, &stored)).into_response()),
        "thesis" => Ok(([(header::CONTENT_TYPE, "application/json")], labels::to_thesis_json(&plain)).into_response()),
        "cornell" => {
            let class = cornell_class(&q)?;
            Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8")], labels::to_cornell(&plain, class))
                .into_response())
        }
        f => Err(AppError::invalid("format", format!("format {f:?} is not one of json, thesis, cornell"))),
    }
}

/// A 422 naming label `i` and what is wrong with it.
fn bad_label(i: usize, detail: impl std::fmt::Display) -> AppError {
    AppError::invalid(&format!("labels[{i}]"), format!("label {i}: {detail}")).with("label_index", i)
}

/// Reads one label of a `PUT` body: its class, then its four corners.
fn label_input(item: &Value) -> Result<LabelInput, String> {
    let class = match item.get("class").and_then(Value::as_str) {
        Some(c) => LabelClass::parse(c).ok_or_else(|| format!("class {c:?} is neither positive nor negative"))?,
        None => return Err("class is missing (positive or negative)".into()),
    };
    let pts = item.get("points").and_then(Value::as_array).ok_or("points must be an array of 4 [x, y] pairs")?;
    if pts.len() != 4 {
        return Err(format!("points has {} corners, a rectangle has 4", pts.len()));
    }
    let mut points = [[0.0; 2]; 4];
    for (k, p) in pts.iter().enumerate() {
        let xy = p.as_array().filter(|a| a.len() == 2).ok_or_else(|| format!("corner {k} must be [x, y]"))?;
        for (d, v) in xy.iter().enumerate() {
            points[k][d] = v.as_f64().ok_or_else(|| format!("corner {k} has a non-numeric coordinate"))?;
        }
    }
    Ok(LabelInput { class, points })
}

/// Validates one label against the image: finite corners, a rectangle, inside.
fn checked(input: &LabelInput, width: u32, height: u32) -> Result<Label, String> {
    if let Some(k) = input.points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(format!("corner {k} has a non-numeric coordinate"));
    }
    labels::validate(input.class, input.points, width, height).map_err(|e| e.to_string())
}

/// Reads and validates a `PUT` body's `labels` array label by label, naming the index of the
/// first bad one.
fn parse_labels(items: &[Value], width: u32, height: u32) -> Result<Vec<Label>, AppError> {
    items
        .iter()
        .enumerate()
        .map(|(i, item)| label_input(item).and_then(|l| checked(&l, width, height)).map_err(|d| bad_label(i, d)))
        .collect()
}

/// Validates labels read from a file, naming the index of the first bad one.
fn check_labels(inputs: &[LabelInput], width: u32, height: u32) -> Result<Vec<Label>, AppError> {
    inputs.iter().enumerate().map(|(i, l)| checked(l, width, height).map_err(|d| bad_label(i, d))).collect()
}

/// `PUT /api/scenes/{id}/labels` with a [`LabelsPut`](super::wire::LabelsPut) body
/// (`{version, labels: [{class, points}]}`): replaces the set atomically; 409 with
/// `current_version` when `version` is stale; 422 naming a bad label. The body is read member by
/// member (not through serde) so that the 422 says which label is wrong and why.
pub async fn put(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
    body: Result<Json<Value>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<LabelSet>, AppError> {
    let Path(id) = id?;
    let Json(mut body) = body?;
    let version = body
        .get("version")
        .and_then(Value::as_i64)
        .ok_or_else(|| AppError::invalid("version", "version (the integer label version you loaded) is required"))?;
    let Some(Value::Array(items)) = body.get_mut("labels").map(Value::take) else {
        return Err(AppError::invalid("labels", "labels must be an array"));
    };
    let (version, stored) = state
        .blocking(move |s| {
            let scene = s.scene(id)?;
            let labels = parse_labels(&items, scene.width, scene.height)?;
            Ok(s.replace_labels(id, version, &labels)?)
        })
        .await?;
    Ok(Json(LabelSet::new(version, &stored)))
}

/// `POST /api/scenes/{id}/labels/import?format=thesis|cornell[&class=negative]` with the
/// file as the body: validates every label and appends them (a new version).
pub async fn import(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
    q: Result<Query<FormatQuery>, QueryRejection>,
    body: String,
) -> Result<Json<ImportedLabels>, AppError> {
    let Path(id) = id?;
    let Query(q) = q?;
    let parsed: Vec<Corners> = match q.format.as_deref() {
        Some("thesis") => labels::from_thesis_json(&body).map_err(|e| AppError::invalid("body", e.to_string()))?,
        Some("cornell") => {
            let class = cornell_class(&q)?;
            labels::from_cornell(&body)
                .map_err(|e| AppError::invalid("body", e.to_string()))?
                .into_iter()
                .map(|p| (class, p))
                .collect()
        }
        other => return Err(AppError::invalid("format", format!("format {other:?} must be thesis or cornell"))),
    };
    let count = parsed.len();
    let (version, stored) = state
        .blocking(move |s| {
            let scene = s.scene(id)?;
            let inputs: Vec<LabelInput> =
                parsed.into_iter().map(|(class, points)| LabelInput { class, points }).collect();
            let labels = check_labels(&inputs, scene.width, scene.height)?;
            Ok(s.append_labels(id, &labels)?)
        })
        .await?;
    Ok(Json(ImportedLabels::new(count, LabelSet::new(version, &stored))))
}
