//! The HTTP layer: router, shared state, handlers and problem+json errors (ARCHITECTURE: `web`).
//!
//! Handlers stay thin: they parse, call the library on the blocking pool, and map errors.

mod error;
mod labels;
mod pages;
mod scenes;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use axum::Router;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::routing::{get, post, put};
use serde_json::json;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

pub use error::AppError;

use crate::imaging::Limits;
use crate::store::Store;

/// Server configuration (the `serve` command's options).
#[derive(Debug, Clone)]
pub struct Config {
    /// Listen address.
    pub bind: SocketAddr,
    /// Data folder holding `grasplab.sqlite`.
    pub data: PathBuf,
    /// Models folder.
    pub models: PathBuf,
    /// Seed a new data folder with synthetic demo scenes.
    pub demo: bool,
    /// Largest accepted request body in bytes (default 32 MiB).
    pub max_body: usize,
    /// Image size limits.
    pub limits: Limits,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data: PathBuf::from("grasplab-data"),
            models: PathBuf::from("models"),
            demo: true,
            max_body: 32 * 1024 * 1024,
            limits: Limits::default(),
        }
    }
}

/// State shared by all handlers.
#[derive(Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

struct Inner {
    store: Arc<Store>,
    config: Config,
    /// One ground-truth job at a time: each already uses every core through rayon.
    gt_permits: Arc<Semaphore>,
    ready: AtomicBool,
}

impl AppState {
    /// Opens the store in the data folder (applying migrations) and builds the state.
    pub fn open(config: Config) -> Result<Self, crate::store::StoreError> {
        let store = Arc::new(Store::open_dir(&config.data)?);
        let state = AppState {
            inner: Arc::new(Inner {
                store,
                config,
                gt_permits: Arc::new(Semaphore::new(1)),
                ready: AtomicBool::new(true),
            }),
        };
        Ok(state)
    }

    /// The store.
    pub fn store(&self) -> &Arc<Store> {
        &self.inner.store
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// Runs a blocking store/library call on the blocking pool.
    pub async fn blocking<T, F>(&self, f: F) -> Result<T, AppError>
    where
        T: Send + 'static,
        F: FnOnce(&Store) -> Result<T, AppError> + Send + 'static,
    {
        let store = self.inner.store.clone();
        tokio::task::spawn_blocking(move || f(&store)).await?
    }

    /// Queues the ground truth of a scene off the async runtime, one job at a time.
    pub fn queue_ground_truth(&self, id: i64) {
        let store = self.inner.store.clone();
        let permits = self.inner.gt_permits.clone();
        tokio::spawn(async move {
            let Ok(_permit) = permits.acquire_owned().await else { return };
            let started = std::time::Instant::now();
            match tokio::task::spawn_blocking(move || crate::ingest::run_ground_truth(&store, id)).await {
                Ok(Ok(())) => {
                    tracing::info!(scene = id, ms = started.elapsed().as_millis() as u64, "ground truth ready")
                }
                Ok(Err(e)) => tracing::warn!(scene = id, error = %e, "ground truth not stored"),
                Err(e) => tracing::error!(scene = id, error = %e, "ground truth task failed"),
            }
        });
    }

    /// Seeds an empty store with the synthetic demo scenes, in the background: each scene
    /// shows up as soon as it is rendered, its ground truth follows.
    pub async fn seed_demo_if_empty(&self) -> Result<bool, AppError> {
        if !self.inner.config.demo || self.blocking(|s| Ok(s.scenes()?.len())).await? > 0 {
            return Ok(false);
        }
        let state = self.clone();
        tokio::spawn(async move {
            for i in 0..crate::ingest::DEMO_SCENES {
                match state.blocking(move |s| Ok(crate::ingest::insert_demo_scene(s, i)?)).await {
                    Ok(id) => state.queue_ground_truth(id),
                    Err(e) => {
                        tracing::warn!(detail = %e.detail, "demo scene not stored");
                        return;
                    }
                }
            }
            tracing::info!(scenes = crate::ingest::DEMO_SCENES, "demo scenes seeded");
        });
        Ok(true)
    }

    /// Re-queues scenes whose ground truth was pending when the server last stopped.
    pub async fn resume_pending(&self) -> Result<usize, AppError> {
        let ids = self.blocking(|s| Ok(s.pending_ground_truth()?)).await?;
        for &id in &ids {
            self.queue_ground_truth(id);
        }
        Ok(ids.len())
    }
}

/// The router with every route; tests drive it in-process.
pub fn router(state: AppState) -> Router {
    let max_body = state.config().max_body;
    Router::new()
        .route("/", get(pages::index))
        .route("/static/{file}", get(pages::asset))
        .route("/healthz", get(|| async { "ok" }))
        .route("/readyz", get(readyz))
        .route("/api/scenes", get(scenes::list).post(scenes::upload))
        .route("/api/scenes/{id}", get(scenes::show).delete(scenes::delete))
        .route("/api/scenes/{id}/status", put(scenes::set_status))
        .route("/api/scenes/{id}/labels", get(labels::get).put(labels::put))
        .route("/api/scenes/{id}/labels/import", post(labels::import))
        .route("/api/scenes/{id}/{file}", get(scenes::image))
        .fallback(|| async { AppError::not_found("no such route") })
        .layer(DefaultBodyLimit::max(max_body))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}

async fn readyz(State(state): State<AppState>) -> impl IntoResponse {
    let version = state.blocking(|s| Ok(s.schema_version()?)).await;
    let ready = state.inner.ready.load(Ordering::Relaxed);
    match version {
        Ok(v) if ready && v == crate::store::MIGRATIONS.len() as i64 => {
            (StatusCode::OK, axum::Json(json!({"ready": true, "schema_version": v}))).into_response()
        }
        Ok(v) => {
            (StatusCode::SERVICE_UNAVAILABLE, axum::Json(json!({"ready": false, "schema_version": v}))).into_response()
        }
        Err(e) => e.into_response(),
    }
}

/// Serves the router on `listener` until `shutdown` resolves, then drains in-flight requests.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    if let Err(e) = state.resume_pending().await {
        tracing::warn!(detail = %e.detail, "could not resume pending ground truth");
    }
    if let Err(e) = state.seed_demo_if_empty().await {
        tracing::warn!(detail = %e.detail, "could not seed demo scenes");
    }
    axum::serve(listener, router(state)).with_graceful_shutdown(shutdown).await
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
    tracing::info!("shutting down");
}
