//! Label handlers: versioned get/replace, thesis/Cornell export and import (SPEC §4).

use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::{AppError, AppState};
use crate::labels::{self, Label, LabelClass};
use crate::store::StoredLabel;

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

fn label_set(version: i64, stored: &[StoredLabel]) -> Value {
    let labels: Vec<_> = stored.iter().map(|(id, l)| l.to_json(Some(*id))).collect();
    json!({ "version": version, "labels": labels })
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
        "json" => Ok(Json(label_set(version, &stored)).into_response()),
        "thesis" => Ok(([(header::CONTENT_TYPE, "application/json")], labels::to_thesis_json(&plain)).into_response()),
        "cornell" => {
            let class = cornell_class(&q)?;
            Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8")], labels::to_cornell(&plain, class))
                .into_response())
        }
        f => Err(AppError::invalid("format", format!("format {f:?} is not one of json, thesis, cornell"))),
    }
}

/// Parses and validates the `labels` array, naming the index of the first bad label.
fn parse_labels(items: &[Value], width: u32, height: u32) -> Result<Vec<Label>, AppError> {
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let bad = |detail: String| {
                AppError::invalid(&format!("labels[{i}]"), format!("label {i}: {detail}")).with("label_index", i)
            };
            let class = match item.get("class").and_then(Value::as_str) {
                Some(c) => {
                    LabelClass::parse(c).ok_or_else(|| bad(format!("class {c:?} is neither positive nor negative")))?
                }
                None => return Err(bad("class is missing (positive or negative)".into())),
            };
            let pts = item
                .get("points")
                .and_then(Value::as_array)
                .ok_or_else(|| bad("points must be an array of 4 [x, y] pairs".into()))?;
            if pts.len() != 4 {
                return Err(bad(format!("points has {} corners, a rectangle has 4", pts.len())));
            }
            let mut points = [[0.0; 2]; 4];
            for (k, p) in pts.iter().enumerate() {
                let xy =
                    p.as_array().filter(|a| a.len() == 2).ok_or_else(|| bad(format!("corner {k} must be [x, y]")))?;
                for (d, v) in xy.iter().enumerate() {
                    points[k][d] = v
                        .as_f64()
                        .filter(|f| f.is_finite())
                        .ok_or_else(|| bad(format!("corner {k} has a non-numeric coordinate")))?;
                }
            }
            labels::validate(class, points, width, height).map_err(|e| bad(e.to_string()))
        })
        .collect()
}

/// `PUT /api/scenes/{id}/labels` with `{version, labels: [{class, points}]}`: replaces the set
/// atomically; 409 with `current_version` when `version` is stale; 422 naming a bad label.
pub async fn put(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
    body: Result<Json<Value>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<Value>, AppError> {
    let Path(id) = id?;
    let Json(body) = body?;
    let version = body
        .get("version")
        .and_then(Value::as_i64)
        .ok_or_else(|| AppError::invalid("version", "version (the integer label version you loaded) is required"))?;
    let items = body
        .get("labels")
        .and_then(Value::as_array)
        .cloned()
        .ok_or_else(|| AppError::invalid("labels", "labels must be an array"))?;
    let (version, stored) = state
        .blocking(move |s| {
            let scene = s.scene(id)?;
            let labels = parse_labels(&items, scene.width, scene.height)?;
            Ok(s.replace_labels(id, version, &labels)?)
        })
        .await?;
    Ok(Json(label_set(version, &stored)))
}

/// `POST /api/scenes/{id}/labels/import?format=thesis|cornell[&class=negative]` with the
/// file as the body: validates every label and appends them (a new version).
pub async fn import(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
    q: Result<Query<FormatQuery>, QueryRejection>,
    body: String,
) -> Result<Json<Value>, AppError> {
    let Path(id) = id?;
    let Query(q) = q?;
    let parsed: Vec<(LabelClass, [[f64; 2]; 4])> = match q.format.as_deref() {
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
            let items: Vec<Value> = parsed.iter().map(|(c, p)| json!({"class": c, "points": p})).collect();
            let labels = parse_labels(&items, scene.width, scene.height)?;
            Ok(s.append_labels(id, &labels)?)
        })
        .await?;
    let mut out = label_set(version, &stored);
    out["imported"] = json!(count);
    Ok(Json(out))
}
