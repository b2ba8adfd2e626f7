//! Scene handlers: upload, list (the tree), show, delete, status, images.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{JsonRejection, PathRejection};
use axum::extract::{Multipart, Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::wire::{Scene, SceneTree, StatusBody};
use super::{AppError, AppState};
use crate::ingest::{self, SceneInput};
use crate::store::{GroundTruthState, ImageKind};

/// `GET /api/scenes`: folders → scenes.
pub async fn list(State(state): State<AppState>) -> Result<Json<SceneTree>, AppError> {
    let scenes = state.blocking(|s| Ok(s.scenes()?)).await?;
    Ok(Json(SceneTree::from_scenes(scenes)))
}

/// A multipart field as UTF-8 text (422 naming the field otherwise).
pub(super) fn text(field: &str, bytes: &Bytes) -> Result<String, AppError> {
    String::from_utf8(bytes.to_vec()).map_err(|_| AppError::invalid(field, format!("{field} is not UTF-8 text")))
}

/// A multipart field as a finite number (422 naming the field otherwise).
pub(super) fn number(field: &str, bytes: &Bytes) -> Result<f64, AppError> {
    let t = text(field, bytes)?;
    match t.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(AppError::invalid(field, format!("{field} must be a finite number, got {t:?}"))),
    }
}

/// `POST /api/scenes` (multipart: `depth` required; `ir`, `rgb`, `name`, `folder`,
/// `depth_scale`, `fx` optional): validates, stores, queues the ground truth, answers 201.
pub async fn upload(State(state): State<AppState>, mut multipart: Multipart) -> Result<Response, AppError> {
    let mut input = SceneInput::default();
    let mut has_depth = false;
    while let Some(field) = multipart.next_field().await? {
        let name = field.name().unwrap_or("").to_string();
        let bytes = field.bytes().await?;
        match name.as_str() {
            "depth" => {
                input.depth = bytes.to_vec();
                has_depth = true;
            }
            "ir" => input.ir = Some(bytes.to_vec()),
            "rgb" => input.rgb = Some(bytes.to_vec()),
            "name" => input.name = Some(text("name", &bytes)?),
            "folder" => input.folder = Some(text("folder", &bytes)?),
            "depth_scale" => input.depth_scale = Some(number("depth_scale", &bytes)?),
            "fx" => input.fx = Some(number("fx", &bytes)?),
            other => {
                return Err(AppError::invalid(
                    "multipart",
                    format!("unknown field {other:?}; expected depth, ir, rgb, name, folder, depth_scale, fx"),
                ));
            }
        }
    }
    if !has_depth {
        return Err(AppError::invalid("depth", "the multipart field depth (a 16-bit PNG or .npy) is required"));
    }
    let limits = state.config().limits;
    let scene = state
        .blocking(move |s| {
            let new = ingest::prepare(input, limits)?;
            Ok(s.insert_scene(&new)?)
        })
        .await?;
    state.queue_ground_truth(scene.id);
    let location = format!("/api/scenes/{}", scene.id);
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], Json(scene)).into_response())
}

/// `GET /api/scenes/{id}`.
pub async fn show(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
) -> Result<Json<Scene>, AppError> {
    let Path(id) = id?;
    Ok(Json(state.blocking(move |s| Ok(s.scene(id)?)).await?))
}

/// `DELETE /api/scenes/{id}`: 204.
pub async fn delete(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
) -> Result<StatusCode, AppError> {
    let Path(id) = id?;
    state.blocking(move |s| Ok(s.delete_scene(id)?)).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// `PUT /api/scenes/{id}/status` with `{"status": "unlabeled"|"in_progress"|"done"}`.
pub async fn set_status(
    State(state): State<AppState>,
    id: Result<Path<i64>, PathRejection>,
    body: Result<Json<StatusBody>, JsonRejection>,
) -> Result<Json<Scene>, AppError> {
    let Path(id) = id?;
    let Json(body) = body?;
    Ok(Json(state.blocking(move |s| Ok(s.set_status(id, body.status)?)).await?))
}

/// `GET /api/scenes/{id}/{ir,depth,rgb,gt,mask}.png` (8-bit) and `depth.raw.png` (16-bit).
pub async fn image(
    State(state): State<AppState>,
    path: Result<Path<(i64, String)>, PathRejection>,
) -> Result<Response, AppError> {
    let Path((id, file)) = path?;
    let kind = ImageKind::from_file_name(&file)
        .ok_or_else(|| AppError::not_found(format!("scene {id} has no file {file:?}")))?;
    let (scene, data) = state.blocking(move |s| Ok((s.scene(id)?, s.image(id, kind)?))).await?;
    match (data, kind) {
        (Some(bytes), _) => {
            Ok(([(header::CONTENT_TYPE, "image/png"), (header::CACHE_CONTROL, "no-cache")], bytes).into_response())
        }
        (None, ImageKind::Gt | ImageKind::Mask) => {
            let detail = match scene.ground_truth {
                GroundTruthState::Failed => {
                    format!("the ground truth of scene {id} failed: {}", scene.ground_truth_error.unwrap_or_default())
                }
                _ => format!("the ground truth of scene {id} is still being computed; retry shortly"),
            };
            Err(AppError::new(StatusCode::CONFLICT, "Ground truth not ready", detail)
                .with("ground_truth", serde_json::to_value(scene.ground_truth).unwrap_or_default()))
        }
        (None, _) => Err(AppError::not_found(format!("scene {id} has no {} channel", kind.as_str()))),
    }
}
