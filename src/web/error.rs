//! `AppError`: every failure of a request, answered as `application/problem+json` (RFC 9457).

use axum::Json;
use axum::extract::multipart::MultipartError;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Map, Value, json};

use crate::ingest::IngestError;
use crate::store::StoreError;

/// A problem to report to the client: status, a short title, a detail saying what was
/// wrong and where, and extra members (e.g. `field`, `label_index`, `current_version`).
#[derive(Debug)]
pub struct AppError {
    /// HTTP status.
    pub status: StatusCode,
    /// Short, stable summary.
    pub title: &'static str,
    /// What exactly was wrong.
    pub detail: String,
    /// Extra problem members.
    pub extra: Map<String, Value>,
    /// Seconds for a `Retry-After` header (503 when overloaded).
    pub retry_after: Option<u64>,
}

impl AppError {
    /// A problem with no extra members.
    pub fn new(status: StatusCode, title: &'static str, detail: impl Into<String>) -> Self {
        Self { status, title, detail: detail.into(), extra: Map::new(), retry_after: None }
    }

    /// 503 with `Retry-After`: the work queue is full; the request was not started.
    pub fn overloaded(detail: impl Into<String>, retry_after_s: u64) -> Self {
        let mut e =
            Self::new(StatusCode::SERVICE_UNAVAILABLE, "Overloaded", detail).with("retry_after_s", retry_after_s);
        e.retry_after = Some(retry_after_s);
        e
    }

    /// Adds a member to the problem document.
    pub fn with(mut self, key: &str, value: impl Into<Value>) -> Self {
        self.extra.insert(key.into(), value.into());
        self
    }

    /// 400 for a malformed request.
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "Bad request", detail)
    }

    /// 422 naming the offending field.
    pub fn invalid(field: &str, detail: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, "Invalid input", detail).with("field", field)
    }

    /// 404.
    pub fn not_found(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "Not found", detail)
    }

    /// 500 for a failure of ours; the detail is logged, the client gets a generic one.
    pub fn internal(detail: impl std::fmt::Display) -> Self {
        tracing::error!(%detail, "internal error");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "Internal error", "the server failed; see its log")
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let slug = self.title.to_lowercase().replace(' ', "-");
        let mut body = json!({
            "type": format!("urn:grasplab:problem:{slug}"),
            "title": self.title,
            "status": self.status.as_u16(),
            "detail": self.detail,
        });
        if let Value::Object(m) = &mut body {
            m.extend(self.extra);
        }
        let mut res = (self.status, Json(body)).into_response();
        res.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/problem+json"));
        if let Some(s) = self.retry_after {
            res.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        res
    }
}

impl From<StoreError> for AppError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound(_) => Self::not_found(e.to_string()),
            StoreError::Conflict { current, .. } => Self::new(
                StatusCode::CONFLICT,
                "Version conflict",
                format!("{e}: another save happened; reload or resend with version {current}"),
            )
            .with("current_version", current),
            other => Self::internal(other),
        }
    }
}

impl From<IngestError> for AppError {
    fn from(e: IngestError) -> Self {
        match e {
            IngestError::Image(img) => {
                let field = match &img {
                    crate::imaging::ImagingError::NotAnImage { what, .. }
                    | crate::imaging::ImagingError::WrongFormat { what, .. }
                    | crate::imaging::ImagingError::Empty { what }
                    | crate::imaging::ImagingError::TooLarge { what, .. }
                    | crate::imaging::ImagingError::SizeMismatch { what, .. } => *what,
                    _ => "depth",
                };
                Self::invalid(field, img.to_string())
            }
            IngestError::Field { field, .. } => Self::invalid(field, e.to_string()),
            IngestError::Store(s) => s.into(),
        }
    }
}

impl From<crate::classifier::ClassifierError> for AppError {
    fn from(e: crate::classifier::ClassifierError) -> Self {
        use crate::classifier::ClassifierError as C;
        use crate::classifier::RemoteError as R;
        match &e {
            C::Input { field, .. } => Self::invalid(field, e.to_string()),
            C::Remote { error: R::Unavailable(_), .. } => {
                let mut p = Self::new(StatusCode::SERVICE_UNAVAILABLE, "Backend unavailable", e.to_string());
                p.retry_after = Some(1);
                p
            }
            C::Remote { error: R::BadAnswer(_), .. } => {
                Self::new(StatusCode::BAD_GATEWAY, "Bad gateway", e.to_string())
            }
            C::Card { .. } | C::Load { .. } | C::Run { .. } => Self::internal(e),
        }
    }
}

impl From<crate::imaging::ImagingError> for AppError {
    fn from(e: crate::imaging::ImagingError) -> Self {
        IngestError::Image(e).into()
    }
}

impl From<JsonRejection> for AppError {
    fn from(r: JsonRejection) -> Self {
        let status = match r.status() {
            StatusCode::PAYLOAD_TOO_LARGE => StatusCode::PAYLOAD_TOO_LARGE,
            StatusCode::UNSUPPORTED_MEDIA_TYPE => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            StatusCode::UNPROCESSABLE_ENTITY => StatusCode::UNPROCESSABLE_ENTITY,
            _ => StatusCode::BAD_REQUEST,
        };
        Self::new(status, "Malformed JSON", r.body_text())
    }
}

impl From<PathRejection> for AppError {
    fn from(r: PathRejection) -> Self {
        Self::bad_request(r.body_text())
    }
}

impl From<QueryRejection> for AppError {
    fn from(r: QueryRejection) -> Self {
        Self::bad_request(r.body_text())
    }
}

impl From<MultipartError> for AppError {
    fn from(e: MultipartError) -> Self {
        let status = e.status();
        if status == StatusCode::PAYLOAD_TOO_LARGE {
            return Self::new(status, "Body too large", e.body_text());
        }
        Self::bad_request(format!("malformed multipart body: {}", e.body_text()))
    }
}

impl From<tokio::task::JoinError> for AppError {
    fn from(e: tokio::task::JoinError) -> Self {
        Self::internal(e)
    }
}
