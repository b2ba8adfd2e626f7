//! The annotator page (askama) and its static files, embedded in the binary: no build step,
//! nothing to install beside the executable.

use askama::Template;
use askama_web::WebTemplate;
use axum::extract::Path;
use axum::http::header;
use axum::response::{IntoResponse, Response};

use super::AppError;

/// The annotator's page (thesis §3.4, Fig. 3.7).
#[derive(Template, WebTemplate)]
#[template(path = "index.html")]
pub struct Index {
    /// The server's version, shown in the footer.
    version: &'static str,
}

/// `GET /`.
pub async fn index() -> Index {
    Index { version: env!("CARGO_PKG_VERSION") }
}

/// The embedded static files: `(name, content type, body)`.
const STATIC: &[(&str, &str, &str)] = &[
    ("annotator.js", "text/javascript; charset=utf-8", include_str!("../../static/annotator.js")),
    ("editor.js", "text/javascript; charset=utf-8", include_str!("../../static/editor.js")),
    ("annotator.css", "text/css; charset=utf-8", include_str!("../../static/annotator.css")),
];

/// `GET /static/{file}`.
pub async fn asset(Path(file): Path<String>) -> Result<Response, AppError> {
    let (_, mime, body) = STATIC
        .iter()
        .find(|(name, _, _)| *name == file)
        .ok_or_else(|| AppError::not_found(format!("no static file {file:?}")))?;
    Ok(([(header::CONTENT_TYPE, *mime), (header::CACHE_CONTROL, "no-cache")], *body).into_response())
}
