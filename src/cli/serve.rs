//! `grasplab serve` and `grasplab backup`: the server's wiring (logging, tokens, the demo
//! seed) and the store's online backup.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use grasplab::demo::Demo;
use grasplab::imaging::{DEFAULT_MAX_SIZE, Limits};
use grasplab::ingest::SceneSource;
use grasplab::store::DEFAULT_DATA_DIR;
use grasplab::web::{self, Config, Role};

use super::args::DataArgs;
use super::{CliError, Context};

/// How log lines are written.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// `--role`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum RoleArg {
    /// The store, the annotator, the app API and inference.
    All,
    /// Inference only: no store, no annotator, no data folder (replicas behind a load balancer).
    Inference,
}

/// Flags of `grasplab serve`.
#[derive(Args)]
pub struct ServeArgs {
    /// Listen address.
    #[arg(long, env = "GRASPLAB_BIND", default_value_t = Config::DEFAULT_BIND)]
    bind: SocketAddr,
    /// What to serve.
    #[arg(long, env = "GRASPLAB_ROLE", value_enum, default_value_t = RoleArg::All)]
    role: RoleArg,
    /// Data folder (holds grasplab.sqlite; role all only).
    #[arg(long, env = "GRASPLAB_DATA", default_value = DEFAULT_DATA_DIR)]
    data: PathBuf,
    /// Models folder: its NAME.onnx + NAME.json add to or replace the compiled-in models by
    /// name, and POST /api/models/reload reads it again. Without it the compiled-in models serve.
    #[arg(long, env = "GRASPLAB_MODELS")]
    models: Option<PathBuf>,
    /// Run the networks on this Open Inference Protocol v2 server (http://HOST:PORT: another
    /// grasplab in role inference, Triton, KServe); patches are still cut here.
    #[arg(long, env = "GRASPLAB_BACKEND")]
    backend: Option<String>,
    /// Seconds one call to the backend may take (connecting included) before 503.
    #[arg(long, default_value_t = Config::DEFAULT_BACKEND_TIMEOUT_S)]
    backend_timeout_s: u64,
    /// Do not seed a new data folder with synthetic demo scenes.
    #[arg(long)]
    no_demo: bool,
    /// Largest accepted request body in MiB.
    #[arg(long, default_value_t = Config::DEFAULT_MAX_BODY_MIB)]
    max_body_mib: usize,
    /// Largest accepted image width or height.
    #[arg(long, default_value_t = DEFAULT_MAX_SIZE)]
    max_size: u32,
    /// Inference jobs run at once (each spreads its patches over every core).
    #[arg(long, env = "GRASPLAB_WORKERS", default_value_t = Config::DEFAULT_WORKERS)]
    workers: usize,
    /// Inference jobs that may wait for a worker; past that, 503 + Retry-After.
    #[arg(long, env = "GRASPLAB_QUEUE", default_value_t = Config::DEFAULT_QUEUE)]
    queue: usize,
    /// Most poses in one classify request.
    #[arg(long, default_value_t = Config::DEFAULT_MAX_POSES)]
    max_poses: usize,
    /// API tokens: a TOML file of `[[token]]` tables with `name`, `secret` and `scopes`
    /// (`infer`, `annotate`, `admin`). Without it only a loopback address may be served.
    #[arg(long, env = "GRASPLAB_TOKENS")]
    tokens: Option<PathBuf>,
    /// Seconds a request may take before it is answered 503.
    #[arg(long, default_value_t = Config::DEFAULT_REQUEST_TIMEOUT_S)]
    request_timeout_s: u64,
    /// Seconds in-flight requests get to finish after SIGTERM.
    #[arg(long, default_value_t = Config::DEFAULT_DRAIN_TIMEOUT_S)]
    drain_timeout_s: u64,
    /// Log lines as `text` or `json`.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

impl TryFrom<&ServeArgs> for Config {
    type Error = CliError;

    fn try_from(a: &ServeArgs) -> Result<Self, CliError> {
        let tokens = match &a.tokens {
            Some(p) => web::auth::read_tokens(p).plain()?,
            None => Vec::new(),
        };
        if let Some(url) = &a.backend {
            // The URL's shape is checked here, so a typo fails the start, not every request.
            let check = web::backend::Backend::check_url(url);
            check.map_err(|e| CliError::msg(format!("--backend {url}: {e}")))?;
        }
        let config = Config {
            bind: a.bind,
            role: match a.role {
                RoleArg::All => Role::All,
                RoleArg::Inference => Role::Inference,
            },
            data: a.data.clone(),
            models: a.models.clone(),
            backend: a.backend.clone(),
            backend_timeout: Duration::from_secs(a.backend_timeout_s),
            max_body: a.max_body_mib * 1024 * 1024,
            limits: Limits::square(a.max_size),
            workers: a.workers,
            queue: a.queue,
            max_poses: a.max_poses,
            tokens,
            request_timeout: Duration::from_secs(a.request_timeout_s),
            drain_timeout: Duration::from_secs(a.drain_timeout_s),
        };
        config.check_access().plain()?;
        Ok(config)
    }
}

/// Runs `grasplab serve`.
pub fn run(a: ServeArgs) -> Result<(), CliError> {
    // Logs go to stderr; stdout carries only the "serving" line, for scripts.
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into());
    let logs = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    match a.log_format {
        LogFormat::Json => logs.json().init(),
        LogFormat::Text => logs.init(),
    }
    let config = Config::try_from(&a)?;
    tracing::info!(?config, "starting");
    // Seeding is wiring: the server stores what it is handed and knows nothing of synthesis.
    let seed: Option<Arc<dyn SceneSource>> =
        if a.no_demo || config.role == Role::Inference { None } else { Some(Arc::new(Demo)) };
    let rt = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    rt.block_on(async move {
        let state = web::AppState::open_seeded(config.clone(), seed).plain()?;
        let listener =
            tokio::net::TcpListener::bind(config.bind).await.context(format!("cannot listen on {}", config.bind))?;
        println!("grasplab serving http://{}", listener.local_addr().context("no local address")?);
        web::serve(listener, state, web::shutdown_signal()).await.context("serving failed")
    })
}

/// Flags of `grasplab backup`.
#[derive(Args)]
pub struct BackupArgs {
    #[command(flatten)]
    data: DataArgs,
    /// The backup file to write (must not exist). Restore: stop the server, copy it to
    /// DATA/grasplab.sqlite (removing any grasplab.sqlite-wal and -shm beside it), start.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `grasplab backup`.
pub fn backup(a: BackupArgs) -> Result<(), CliError> {
    let started = Instant::now();
    grasplab::store::backup(&a.data.data, &a.out).plain()?;
    println!("backed up {} to {} ({:.1} s)", a.data.data.display(), a.out.display(), started.elapsed().as_secs_f64());
    Ok(())
}
