//! The HTTP layer: router, shared state, handlers and problem+json errors.
//!
//! Handlers stay thin: they parse, call the library on the blocking pool, and map errors.

pub mod auth;
pub mod backend;
mod error;
mod inference;
mod labels;
pub mod metrics;
pub mod oip;
pub mod openapi;
mod pages;
mod queue;
mod scenes;
pub mod wire;

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, RwLock};
use std::time::Duration;

use axum::Router;
use axum::extract::{DefaultBodyLimit, State};
use axum::handler::Handler;
use axum::http::{Method, StatusCode};
use axum::response::IntoResponse;
use axum::routing::{MethodRouter, delete, get, post, put};
use serde_json::json;
use tokio::net::TcpListener;

pub use error::AppError;
pub use queue::{QueueError, WorkQueue};

use crate::classifier::Registry;
use crate::imaging::Limits;
use crate::ingest::SceneSource;
use crate::store::Store;

/// What a server serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Role {
    /// Everything: the store, the annotator, the app API and inference.
    #[default]
    All,
    /// Inference only (`/classify`, `/multigrasp`, the models, `/v2` of the Open Inference
    /// Protocol, health and metrics): no store, no annotator, no data folder, so any number of
    /// replicas can run behind a load balancer.
    Inference,
}

impl Role {
    /// The role of a `--role` value.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "all" => Some(Self::All),
            "inference" => Some(Self::Inference),
            _ => None,
        }
    }
}

/// Server configuration (the `serve` command's options). Its defaults are the associated
/// constants, which the command line shows as its own.
#[derive(Debug, Clone)]
pub struct Config {
    /// Listen address.
    pub bind: SocketAddr,
    /// What the server serves.
    pub role: Role,
    /// Data folder holding `grasplab.sqlite` (role `all` only).
    pub data: PathBuf,
    /// A models folder whose models add to or replace the compiled-in ones by name
    /// (`classifier::Registry::load`); `None`: the compiled-in models alone.
    pub models: Option<PathBuf>,
    /// An Open Inference Protocol v2 server (`http://HOST:PORT`) that runs the networks;
    /// `None`: they run here. Patches are cut here either way.
    pub backend: Option<String>,
    /// Longest one call to the backend may take.
    pub backend_timeout: Duration,
    /// Largest accepted request body in bytes.
    pub max_body: usize,
    /// Image size limits.
    pub limits: Limits,
    /// Inference jobs run at once (each spreads over every core).
    pub workers: usize,
    /// Inference jobs that may wait for a worker before new ones get 503.
    pub queue: usize,
    /// Most poses in one classify request.
    pub max_poses: usize,
    /// API tokens; none leaves the server open, which only a loopback address allows.
    pub tokens: Vec<auth::Token>,
    /// Longest a request may take before it is answered 503.
    pub request_timeout: Duration,
    /// After SIGTERM, how long in-flight requests may take to finish.
    pub drain_timeout: Duration,
}

/// Why a configuration cannot be served.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "refusing to serve on {bind} without API tokens: give --tokens FILE (or GRASPLAB_TOKENS), \
     or bind to a loopback address such as 127.0.0.1"
)]
pub struct OpenServerError {
    /// The non-loopback address asked for.
    pub bind: SocketAddr,
}

impl Config {
    /// Default listen address: loopback, so an open server (no tokens) is allowed.
    pub const DEFAULT_BIND: SocketAddr = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 8080));
    /// Default largest request body, MiB.
    pub const DEFAULT_MAX_BODY_MIB: usize = 32;
    /// Default inference jobs at once.
    pub const DEFAULT_WORKERS: usize = 2;
    /// Default inference jobs waiting.
    pub const DEFAULT_QUEUE: usize = 16;
    /// Default most poses per classify request.
    pub const DEFAULT_MAX_POSES: usize = 10_000;
    /// Default request timeout, seconds.
    pub const DEFAULT_REQUEST_TIMEOUT_S: u64 = 60;
    /// Default drain timeout after SIGTERM, seconds.
    pub const DEFAULT_DRAIN_TIMEOUT_S: u64 = 30;
    /// Default longest call to the inference backend, seconds.
    pub const DEFAULT_BACKEND_TIMEOUT_S: u64 = 10;

    /// Refuses an open server (no tokens) on anything but a loopback address.
    pub fn check_access(&self) -> Result<(), OpenServerError> {
        if self.tokens.is_empty() && !self.bind.ip().is_loopback() {
            return Err(OpenServerError { bind: self.bind });
        }
        Ok(())
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            bind: Self::DEFAULT_BIND,
            role: Role::default(),
            data: PathBuf::from(crate::store::DEFAULT_DATA_DIR),
            models: None,
            backend: None,
            backend_timeout: Duration::from_secs(Self::DEFAULT_BACKEND_TIMEOUT_S),
            max_body: Self::DEFAULT_MAX_BODY_MIB * 1024 * 1024,
            limits: Limits::default(),
            workers: Self::DEFAULT_WORKERS,
            queue: Self::DEFAULT_QUEUE,
            max_poses: Self::DEFAULT_MAX_POSES,
            tokens: Vec::new(),
            request_timeout: Duration::from_secs(Self::DEFAULT_REQUEST_TIMEOUT_S),
            drain_timeout: Duration::from_secs(Self::DEFAULT_DRAIN_TIMEOUT_S),
        }
    }
}

/// State shared by all handlers.
#[derive(Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

struct Inner {
    /// The store; `None` in role inference.
    store: Option<Arc<Store>>,
    config: Config,
    /// What an empty store is seeded with, if anything.
    seed: Option<Arc<dyn SceneSource>>,
    /// Ground-truth jobs, one at a time (each already uses every core through rayon); they
    /// come from uploads already stored, so the queue never turns one away.
    ground_truth: WorkQueue,
    /// The models; swapped whole on reload, so a request keeps the set it started with.
    models: RwLock<Arc<Registry>>,
    /// Set once the models folder has been loaded (successfully or not, model by model).
    models_loaded: AtomicBool,
    queue: WorkQueue,
    access: auth::Access,
    metrics: metrics::Metrics,
}

impl AppState {
    /// Opens the store in the data folder (applying migrations) and builds the state. In role
    /// inference no store is opened and the data folder is not touched.
    pub fn open(config: Config) -> Result<Self, crate::store::StoreError> {
        Self::open_seeded(config, None)
    }

    /// [`AppState::open`], with the scenes an empty store is seeded with when serving starts
    /// (role all).
    pub fn open_seeded(config: Config, seed: Option<Arc<dyn SceneSource>>) -> Result<Self, crate::store::StoreError> {
        let store = match config.role {
            Role::All => Some(Arc::new(Store::open_dir(&config.data)?)),
            Role::Inference => None,
        };
        let seed = seed.filter(|_| store.is_some());
        let queue = WorkQueue::new(config.workers, config.queue);
        let access = auth::Access::new(config.tokens.clone());
        let state = AppState {
            inner: Arc::new(Inner {
                store,
                config,
                seed,
                ground_truth: WorkQueue::new(1, usize::MAX / 2),
                models: RwLock::new(Arc::new(Registry::default())),
                models_loaded: AtomicBool::new(false),
                queue,
                access,
                metrics: metrics::Metrics::new(),
            }),
        };
        Ok(state)
    }

    /// The store.
    ///
    /// # Panics
    ///
    /// In role inference, which has none; request handlers use [`AppState::try_store`].
    pub fn store(&self) -> &Arc<Store> {
        self.inner.store.as_ref().expect("role inference has no store")
    }

    /// The store, or 404 in role inference (whose router serves no route that needs it).
    pub fn try_store(&self) -> Result<&Arc<Store>, AppError> {
        self.inner.store.as_ref().ok_or_else(|| AppError::not_found("this server (role inference) has no store"))
    }

    /// The metrics.
    pub fn metrics(&self) -> &metrics::Metrics {
        &self.inner.metrics
    }

    /// Tokens and sessions.
    pub fn access(&self) -> &auth::Access {
        &self.inner.access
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
        let store = self.try_store()?.clone();
        tokio::task::spawn_blocking(move || f(&store)).await?
    }

    /// The loaded models, or 503 while they are still loading.
    pub fn models(&self) -> Result<Arc<Registry>, AppError> {
        if !self.inner.models_loaded.load(Ordering::Acquire) {
            return Err(AppError::overloaded("the models are still loading", 2));
        }
        self.inner.models.read().map(|r| r.clone()).map_err(|_| AppError::internal("model registry lock poisoned"))
    }

    /// Loads the models (off the runtime) and swaps the set in: the compiled-in ones (planned
    /// once per process), then the models folder's, read again on every call — which is how a
    /// retrained model is served without a restart (`POST /api/models/reload`). With a backend,
    /// only the cards are read and the networks run there.
    pub async fn load_models(&self) -> Result<Arc<Registry>, AppError> {
        let config = &self.inner.config;
        let dir = config.models.clone();
        let remote: Option<Arc<dyn crate::classifier::Remote>> = match &config.backend {
            Some(url) => Some(Arc::new(
                backend::Backend::new(url, config.backend_timeout, tokio::runtime::Handle::current())
                    .map_err(|e| AppError::internal(format!("--backend {url}: {e}")))?,
            )),
            None => None,
        };
        let started = std::time::Instant::now();
        let registry = Arc::new(
            tokio::task::spawn_blocking(move || match &remote {
                Some(r) => Registry::remote(dir.as_deref(), r),
                None => Registry::load(dir.as_deref()),
            })
            .await?,
        );
        for (name, m) in &registry.models {
            match m {
                Ok(m) => {
                    tracing::info!(model = %name, source = %m.source.describe(), backend = ?m.backend(), "model loaded")
                }
                Err(e) => tracing::warn!(model = %name, error = %e, "model failed to load"),
            }
        }
        tracing::info!(ms = started.elapsed().as_millis() as u64, models = registry.models.len(), "models ready");
        *self.inner.models.write().map_err(|_| AppError::internal("model registry lock poisoned"))? = registry.clone();
        self.inner.models_loaded.store(true, Ordering::Release);
        Ok(registry)
    }

    /// Runs an inference job through the bounded work queue (503 + `Retry-After` when full).
    pub async fn inference<T, F>(&self, job: F) -> Result<T, AppError>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let inner = self.inner.clone();
        let result = self
            .inner
            .queue
            .run(move || {
                let started = std::time::Instant::now();
                let out = job();
                inner.metrics.observe_inference(started.elapsed());
                out
            })
            .await;
        if matches!(result, Err(QueueError::Full { .. })) {
            self.inner.metrics.count_rejected();
        }
        Ok(result?)
    }

    /// Inference jobs admitted and not finished.
    pub fn queue_depth(&self) -> usize {
        self.inner.queue.depth()
    }

    /// Queues the ground truth of a scene off the async runtime, one job at a time (role all;
    /// in role inference there is no store and nothing to do).
    pub fn queue_ground_truth(&self, id: i64) {
        let Some(store) = self.inner.store.clone() else { return };
        let inner = self.inner.clone();
        tokio::spawn(async move {
            let started = std::time::Instant::now();
            match inner.ground_truth.run(move || crate::ingest::run_ground_truth(&store, id)).await {
                Ok(Ok(())) => {
                    inner.metrics.observe_ground_truth(started.elapsed());
                    tracing::info!(scene = id, ms = started.elapsed().as_millis() as u64, "ground truth ready")
                }
                Ok(Err(e)) => tracing::warn!(scene = id, error = %e, "ground truth not stored"),
                Err(e) => tracing::error!(scene = id, error = %e, "ground truth task failed"),
            }
        });
    }

    /// Seeds an empty store with the seed scenes (`open_seeded`), in the background: each
    /// scene shows up as soon as it is made, its ground truth follows.
    pub async fn seed_if_empty(&self) -> Result<bool, AppError> {
        if self.inner.store.is_none() {
            return Ok(false);
        }
        let Some(seed) = self.inner.seed.clone() else { return Ok(false) };
        if self.blocking(|s| Ok(s.scenes()?.len())).await? > 0 {
            return Ok(false);
        }
        let state = self.clone();
        tokio::spawn(async move {
            for i in 0..seed.count() {
                let source = seed.clone();
                let stored = state
                    .blocking(move |s| {
                        let new = crate::ingest::prepare(source.scene(i)?, Limits::default())?;
                        Ok(s.insert_scene(&new)?.id)
                    })
                    .await;
                match stored {
                    Ok(id) => state.queue_ground_truth(id),
                    Err(e) => {
                        tracing::warn!(detail = %e.detail, "seed scene not stored");
                        return;
                    }
                }
            }
            tracing::info!(scenes = seed.count(), "seed scenes stored");
        });
        Ok(true)
    }

    /// Re-queues scenes whose ground truth was pending when the server last stopped (none in
    /// role inference).
    pub async fn resume_pending(&self) -> Result<usize, AppError> {
        if self.inner.store.is_none() {
            return Ok(0);
        }
        let ids = self.blocking(|s| Ok(s.pending_ground_truth()?)).await?;
        for &id in &ids {
            self.queue_ground_truth(id);
        }
        Ok(ids.len())
    }
}

/// One route the router serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// The method.
    pub method: Method,
    /// The path template as the router matches it, e.g. `/api/scenes/{id}`.
    pub path: &'static str,
    /// The scope a credential needs; `None` for the public routes.
    pub scope: Option<auth::Scope>,
}

/// The routes of one scope as declared: the router's part and the list of what it serves.
struct Routes {
    scope: Option<auth::Scope>,
    router: Router<AppState>,
    served: Vec<(Method, &'static str)>,
}

impl Routes {
    fn new(scope: Option<auth::Scope>) -> Self {
        Self { scope, router: Router::new(), served: Vec::new() }
    }

    fn on(mut self, method: Method, path: &'static str, handler: MethodRouter<AppState>) -> Self {
        self.served.push((method, path));
        self.router = self.router.route(path, handler);
        self
    }

    fn get<H: Handler<T, AppState>, T: 'static>(self, path: &'static str, handler: H) -> Self {
        self.on(Method::GET, path, get(handler))
    }

    fn post<H: Handler<T, AppState>, T: 'static>(self, path: &'static str, handler: H) -> Self {
        self.on(Method::POST, path, post(handler))
    }

    fn put<H: Handler<T, AppState>, T: 'static>(self, path: &'static str, handler: H) -> Self {
        self.on(Method::PUT, path, put(handler))
    }

    fn delete<H: Handler<T, AppState>, T: 'static>(self, path: &'static str, handler: H) -> Self {
        self.on(Method::DELETE, path, delete(handler))
    }
}

/// The route table, written once: every route, grouped by the scope it needs (scopes nest, see
/// [`auth`]). [`router`] and [`routes`] are both built from it; `GET /metrics` labels requests
/// by the matched template, and `tests/api/openapi.rs` holds the OpenAPI document to it. Role
/// inference serves the groups without the annotator, the store and sessions.
fn table(role: Role) -> Vec<Routes> {
    use auth::Scope::{Admin, Annotate, Infer};
    let mut public = Routes::new(None);
    if role == Role::All {
        public = public.get("/", pages::index).get("/static/{file}", pages::asset);
    }
    public = public.get("/healthz", || async { "ok" }).get("/readyz", readyz);
    if role == Role::All {
        public = public.post("/api/session", auth::sign_in);
    }
    public = public
        .get("/openapi.json", openapi::serve)
        .get("/v2", oip::server_metadata)
        .get("/v2/health/live", oip::live)
        .get("/v2/health/ready", oip::ready);
    let infer = Routes::new(Some(Infer))
        .post("/classify", inference::classify)
        .post("/multigrasp", inference::multigrasp)
        .get("/api/models", inference::list_models)
        .get("/v2/models/{name}", oip::model_metadata)
        .get("/v2/models/{name}/ready", oip::model_ready)
        .post("/v2/models/{name}/infer", oip::infer);
    let admin =
        Routes::new(Some(Admin)).get("/metrics", metrics::render).post("/api/models/reload", inference::reload_models);
    if role == Role::Inference {
        return vec![public, infer, admin];
    }
    let admin = admin.delete("/api/scenes/{id}", scenes::delete);
    let annotate = Routes::new(Some(Annotate))
        .get("/api/scenes", scenes::list)
        .post("/api/scenes", scenes::upload)
        .get("/api/scenes/{id}", scenes::show)
        .put("/api/scenes/{id}/status", scenes::set_status)
        .get("/api/scenes/{id}/labels", labels::get)
        .put("/api/scenes/{id}/labels", labels::put)
        .post("/api/scenes/{id}/labels/import", labels::import)
        .get("/api/scenes/{id}/{file}", scenes::image)
        .post("/api/scenes/{id}/classify", inference::scene_classify)
        .post("/api/scenes/{id}/multigrasp", inference::scene_multigrasp);
    vec![public, infer, annotate, admin]
}

/// Every route a role-`all` router serves, with the scope it needs.
pub fn routes() -> Vec<Endpoint> {
    routes_of(Role::All)
}

/// Every route the router of `role` serves, with the scope it needs.
pub fn routes_of(role: Role) -> Vec<Endpoint> {
    table(role)
        .into_iter()
        .flat_map(|r| {
            let scope = r.scope;
            r.served.into_iter().map(move |(method, path)| Endpoint { method, path, scope })
        })
        .collect()
}

/// The router with every route; tests drive it in-process.
///
/// One sub-router per scope, each behind its scope's route layer, merged; the public routes stay
/// open. Requests the router does not serve (unknown paths: 404 problem+json; a guarded path with
/// another method: 405) need a valid credential first, as they did when access control ran
/// before routing.
pub fn router(state: AppState) -> Router {
    let max_body = state.config().max_body;
    let (mut public, mut guarded) = (Router::new(), Router::new());
    for routes in table(state.config().role) {
        match routes.scope {
            None => public = public.merge(routes.router),
            Some(need) => guarded = guarded.merge(auth::guard(routes.router, &state, need)),
        }
    }
    guarded
        .method_not_allowed_fallback(auth::no_method)
        .merge(public)
        .fallback(auth::no_route)
        .layer(axum::middleware::from_fn_with_state(state.clone(), metrics::track))
        .layer(DefaultBodyLimit::max(max_body))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}

/// Ready once the schema is current (role all) and the models have been loaded; lists each
/// model's state, so a model that failed to load shows here while the others serve.
async fn readyz(State(state): State<AppState>) -> impl IntoResponse {
    let current = crate::store::MIGRATIONS.len() as i64;
    let version = if state.inner.store.is_none() {
        // Role inference keeps no store: nothing to migrate.
        current
    } else {
        match state.blocking(|s| Ok(s.schema_version()?)).await {
            Ok(v) => v,
            Err(e) => return e.into_response(),
        }
    };
    let loaded = state.inner.models_loaded.load(Ordering::Acquire);
    let models: serde_json::Map<String, serde_json::Value> = match state.inner.models.read() {
        Ok(r) if loaded => r
            .models
            .iter()
            .map(|(n, m)| {
                (n.clone(), m.as_ref().map(|_| json!("loaded")).unwrap_or_else(|e| json!({"error": e.to_string()})))
            })
            .collect(),
        _ => serde_json::Map::new(),
    };
    let ready = loaded && version == current;
    let status = if ready { StatusCode::OK } else { StatusCode::SERVICE_UNAVAILABLE };
    let body = json!({"ready": ready, "schema_version": version, "models_loaded": loaded, "models": models});
    (status, axum::Json(body)).into_response()
}

/// Serves the router on `listener` until `shutdown` resolves, then drains in-flight requests.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let loader = state.clone();
    tokio::spawn(async move {
        if let Err(e) = loader.load_models().await {
            tracing::warn!(detail = %e.detail, "could not load the models");
        }
    });
    if let Err(e) = state.resume_pending().await {
        tracing::warn!(detail = %e.detail, "could not resume pending ground truth");
    }
    if let Err(e) = state.seed_if_empty().await {
        tracing::warn!(detail = %e.detail, "could not seed the store");
    }
    // Graceful: stop accepting, let in-flight requests finish — but not for longer than the
    // drain timeout, so a stuck client cannot keep a SIGTERMed server alive.
    let drain = state.config().drain_timeout;
    let (fired_tx, fired_rx) = tokio::sync::oneshot::channel::<()>();
    let shutdown = async move {
        shutdown.await;
        let _ = fired_tx.send(());
    };
    let server =
        std::future::IntoFuture::into_future(axum::serve(listener, router(state)).with_graceful_shutdown(shutdown));
    let deadline = async move {
        match fired_rx.await {
            Ok(()) => tokio::time::sleep(drain).await,
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        r = server => r,
        _ = deadline => {
            tracing::warn!(seconds = drain.as_secs(), "drain timeout: exiting with requests still in flight");
            Ok(())
        }
    }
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
