//! The annotator page (askama) and its static files, embedded in the binary: no build step,
//! nothing to install beside the executable.

use askama::Template;
use askama_web::WebTemplate;
use axum::extract::Path;
use axum::http::header;
use axum::response::{IntoResponse, Response};

use super::AppError;

/// One of the four synchronized views: `name` is its `data-view` (the annotator's key for it),
/// `title` its caption, which also names its sliders and canvas for screen readers.
pub struct View {
    name: &'static str,
    title: &'static str,
}

/// The views in page order (static/annotator-state.js lists the same names with the images they show).
const VIEWS: &[View] = &[
    View { name: "ir", title: "IR" },
    View { name: "depth", title: "Depth" },
    View { name: "rgb", title: "RGB" },
    View { name: "gt", title: "Ground truth" },
];

/// The annotator's page (thesis §3.4, Fig. 3.7).
#[derive(Template, WebTemplate)]
#[template(path = "index.html")]
pub struct Index {
    /// The server's version, shown in the footer.
    version: &'static str,
    views: &'static [View],
}

/// `GET /`.
pub async fn index() -> Index {
    Index { version: env!("CARGO_PKG_VERSION"), views: VIEWS }
}

const JS: &str = "text/javascript; charset=utf-8";

/// One row of [`STATIC`]: the file `static/$name`, served as `/static/$name`.
macro_rules! embed {
    ($name:literal, $mime:expr) => {
        ($name, $mime, include_str!(concat!("../../static/", $name)))
    };
}

/// The embedded static files: `(name, content type, body)`. Flat names only, since the route is
/// `/static/{file}` (one path segment); the annotator's modules are `annotator-*.js` for that.
const STATIC: &[(&str, &str, &str)] = &[
    embed!("annotator.js", JS),
    embed!("annotator-api.js", JS),
    embed!("annotator-commands.js", JS),
    embed!("annotator-dom.js", JS),
    embed!("annotator-filters.js", JS),
    embed!("annotator-logic.js", JS),
    embed!("annotator-models.js", JS),
    embed!("annotator-panel.js", JS),
    embed!("annotator-proposals.js", JS),
    embed!("annotator-saver.js", JS),
    embed!("annotator-scene.js", JS),
    embed!("annotator-score.js", JS),
    embed!("annotator-state.js", JS),
    embed!("annotator-tree.js", JS),
    embed!("editor.js", JS),
    embed!("annotator.css", "text/css; charset=utf-8"),
    embed!("favicon.svg", "image/svg+xml"),
];

/// `GET /static/{file}`.
pub async fn asset(Path(file): Path<String>) -> Result<Response, AppError> {
    let (name, mime, body) = STATIC
        .iter()
        .find(|(name, _, _)| *name == file)
        .ok_or_else(|| AppError::not_found(format!("no static file {file:?}")))?;
    let body = dev_override(name).unwrap_or_else(|| (*body).to_owned());
    Ok(([(header::CONTENT_TYPE, *mime), (header::CACHE_CONTROL, "no-cache")], body).into_response())
}

/// Debug builds only: with `GRASPLAB_STATIC_DIR` set, the embedded file `name` is read from that
/// folder instead, so the annotator's scripts can be edited and reloaded without a rebuild.
/// Only names of [`STATIC`] get here, so nothing else on disk can be served.
#[cfg(debug_assertions)]
fn dev_override(name: &str) -> Option<String> {
    let dir = std::env::var_os("GRASPLAB_STATIC_DIR")?;
    std::fs::read_to_string(std::path::Path::new(&dir).join(name)).ok()
}

#[cfg(not(debug_assertions))]
fn dev_override(_name: &str) -> Option<String> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn served(name: &str) -> bool {
        STATIC.iter().any(|(n, _, _)| *n == name)
    }

    /// A file added under static/ but not to the table would 404 in the browser, and a module
    /// importing it would stop the whole annotator.
    #[test]
    fn every_static_file_is_embedded() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("static");
        for entry in std::fs::read_dir(dir).unwrap() {
            let entry = entry.unwrap();
            if entry.file_type().unwrap().is_file() {
                let name = entry.file_name().into_string().unwrap();
                assert!(served(&name), "static/{name} is not in pages::STATIC");
            }
        }
    }

    /// Every module the served JavaScript imports (`from './x.js'`) is served too.
    #[test]
    fn every_imported_module_is_served() {
        for (name, _, body) in STATIC {
            for (i, from) in body.match_indices("from './") {
                let module = body[i + from.len()..].split('\'').next().unwrap();
                assert!(served(module), "{name} imports ./{module}, which is not served");
            }
        }
    }

    #[test]
    fn the_page_has_one_section_per_view() {
        let html = Index { version: "test", views: VIEWS }.render().unwrap();
        for view in VIEWS {
            let box_attr = format!("data-view-box=\"{}\"", view.name);
            assert_eq!(html.matches(&box_attr).count(), 1, "{box_attr}");
            assert!(html.contains(&format!("<canvas data-view=\"{}\" aria-label=\"{} view\">", view.name, view.title)));
        }
    }
}
