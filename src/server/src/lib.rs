//! latentpick's detection server: the engine behind HTTP.
//!
//! - [`http`]: `/v1/refine`, `/v1/template`, `/v1/match`, `/v1/detect`,
//!   `/v1/template.png`, `/healthz`, `/readyz`, `/metrics`, `/openapi.json`.
//! - [`ops`]: the operations both fronts share (decode, run on the workers,
//!   answer), with their own error type ([`error`]) that each front maps to
//!   its codes.
//! - [`input`]: body and query decoding with limits (pure; tested on its own).
//! - [`workers`]: the bounded CPU pool; a full queue answers 503 at once.
//! - [`state`]: the engine once loaded and warmed, API keys, metrics.
//! - [`healthcheck`]: the container image's probe (plain HTTP/1.1 over std).
//! - [`grpc`]: the same operations over gRPC (tonic), from `api/latentpick.proto`.
//!
//! The server keeps no per-cell state: a template travels as its latent.

pub mod convert;
pub mod error;
pub mod grpc;
pub mod healthcheck;
pub mod http;
pub mod input;
pub mod metrics;
pub mod ops;
pub mod state;
pub mod workers;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};
use axum::Router;
use engine::Engine;
use vision::{Models, SessionOptions};

use crate::input::Limits;
use crate::state::{ApiKeys, AppState};
use crate::workers::WorkerPool;

/// `latentpick serve` flags; each has a `LATENTPICK_*` environment fallback.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// HTTP listen address.
    #[arg(long, env = "LATENTPICK_HTTP_ADDR", default_value = "0.0.0.0:8080")]
    pub http_addr: SocketAddr,
    /// gRPC listen address.
    #[arg(long, env = "LATENTPICK_GRPC_ADDR", default_value = "0.0.0.0:50051")]
    pub grpc_addr: SocketAddr,
    /// Folder with manifest.json and the model files (default: the checkout's models/).
    #[arg(long, env = "LATENTPICK_MODELS")]
    pub models: Option<PathBuf>,
    /// Worker threads running engine calls (default: one per core).
    #[arg(long, env = "LATENTPICK_WORKERS")]
    pub workers: Option<usize>,
    /// Requests that may wait for a worker before new ones get 503.
    #[arg(long, env = "LATENTPICK_QUEUE", default_value_t = 16)]
    pub queue: usize,
    /// ONNX Runtime threads per session (one session per worker and model).
    #[arg(long, env = "LATENTPICK_INTRA_THREADS", default_value_t = 1)]
    pub intra_threads: usize,
    /// Where the models run: cpu, or cuda / cuda:N (a build with `--features cuda`
    /// and the GPU ONNX Runtime library).
    #[arg(long, env = "LATENTPICK_DEVICE", default_value = "cpu")]
    pub device: vision::Device,
    /// ONNX Runtime's CPU memory arena (true or false). With it each session
    /// keeps the largest blocks it has needed, so RSS climbs under load and
    /// stays; without it RSS follows the requests in flight. See the soak
    /// benchmark's figures in src/server/README.md.
    #[arg(long, env = "LATENTPICK_CPU_ARENA", default_value_t = true, action = clap::ArgAction::Set)]
    pub cpu_arena: bool,
    /// Largest request body, bytes.
    #[arg(long, env = "LATENTPICK_MAX_BODY_BYTES", default_value_t = 16 << 20)]
    pub max_body_bytes: usize,
    /// Largest image side, pixels.
    #[arg(long, env = "LATENTPICK_MAX_IMAGE_SIDE", default_value_t = 8192)]
    pub max_image_side: u32,
    /// Largest image area, pixels.
    #[arg(long, env = "LATENTPICK_MAX_IMAGE_PIXELS", default_value_t = 40_000_000)]
    pub max_image_pixels: u64,
    /// File of API keys, `cell:token` per line; without it (and without LATENTPICK_API_KEYS) the API is open.
    #[arg(long, env = "LATENTPICK_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,
    /// Log format: text or json.
    #[arg(long, env = "LATENTPICK_LOG_FORMAT", default_value = "text")]
    pub log_format: String,
}

impl ServeArgs {
    /// The request limits these flags set.
    pub fn limits(&self) -> Limits {
        Limits {
            max_body_bytes: self.max_body_bytes,
            max_side: self.max_image_side,
            max_pixels: self.max_image_pixels,
        }
    }

    /// API keys from the file, or from `LATENTPICK_API_KEYS` (`cell:token,cell:token`).
    pub fn api_keys(&self) -> anyhow::Result<ApiKeys> {
        let text = match &self.api_keys_file {
            Some(path) => {
                std::fs::read_to_string(path).with_context(|| format!("API keys file {}", path.display()))?
            }
            None => std::env::var("LATENTPICK_API_KEYS").unwrap_or_default(),
        };
        ApiKeys::parse(&text).map_err(|e| anyhow::anyhow!("API keys: {e}"))
    }

    /// Worker count: the flag, or one per core.
    pub fn worker_count(&self) -> usize {
        self.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)).max(1)
    }
}

/// The HTTP router over shared state.
pub fn router(state: Arc<AppState>) -> Router {
    let limit = state.limits.max_body_bytes;
    Router::new()
        .route("/v1/refine", post(http::refine))
        .route("/v1/template", post(http::template))
        .route("/v1/match", post(http::match_latent))
        .route("/v1/detect", post(http::detect))
        .route("/v1/template.png", get(http::template_png))
        .route("/healthz", get(http::healthz))
        .route("/readyz", get(http::readyz))
        .route("/metrics", get(http::metrics))
        .route("/openapi.json", get(http::openapi))
        .route_layer(axum::middleware::from_fn_with_state(Arc::clone(&state), http::authenticate))
        .route_layer(axum::middleware::from_fn_with_state(Arc::clone(&state), http::observe))
        .fallback(http::not_found)
        .layer(DefaultBodyLimit::max(limit.saturating_add(1)))
        .with_state(state)
}

/// The glibc malloc arena count the server image sets (`MALLOC_ARENA_MAX`).
/// glibc gives each thread that allocates its own arena (up to 8 per core),
/// and each keeps the memory its thread freed: in the soak run the server
/// held ~35 MiB more under load with the default than with 2, and answered
/// no faster (src/server/README.md). glibc reads the variable at start-up,
/// so it must be set in the process's environment (the image, the
/// manifests and CI's soak do).
pub const MALLOC_ARENAS: u32 = 2;

/// Says at start-up when `MALLOC_ARENA_MAX` is not set as the image sets it.
fn note_malloc_arenas() {
    match std::env::var("MALLOC_ARENA_MAX") {
        Ok(v) if v.trim() == MALLOC_ARENAS.to_string() => {}
        Ok(v) => tracing::info!("MALLOC_ARENA_MAX={v} (the image sets {MALLOC_ARENAS})"),
        Err(_) => tracing::info!(
            "MALLOC_ARENA_MAX is unset: glibc keeps freed memory in up to 8 arenas per core; set MALLOC_ARENA_MAX={MALLOC_ARENAS} to bound RSS under load (the image does)"
        ),
    }
}

/// Proposals the warm-up refines: a full bin's worth (our scenes hold up to
/// 25 nuts), so the encoder and decoder meet the batch sizes a busy bin
/// brings.
const WARM_UP_PROPOSALS: usize = 24;

/// Runs every session of every model on a synthetic frame (a refine of
/// [`WARM_UP_PROPOSALS`] proposals and a cold CEM update), so no request
/// pays a start-up cost and the loaded-and-warm memory is what a busy
/// server holds.
pub fn warm_up(engine: &Engine) -> Result<(), engine::EngineError> {
    let (w, h) = (320usize, 240usize);
    let frame: Vec<u8> =
        (0..w * h).map(|i| if ((i % w) / 40 + (i / w) / 40) % 2 == 0 { 60 } else { 190 }).collect();
    let view = vision::FrameView::gray(w, h, &frame)?;
    let params = engine::RefineParams {
        proposal_threshold: 0.0,
        max_proposals: WARM_UP_PROPOSALS,
        ..engine::RefineParams::default()
    };
    engine.models().on_each_session(|| {
        engine.refine(&view, &params)?;
        engine.update_template(&view, &engine::UpdateStrategy::Cem, &engine::UpdateParams::default())?;
        Ok(())
    })
}

/// Loads the models, warms them, and marks the state ready.
pub fn load(state: &AppState, args: &ServeArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let dir = args.models.clone().unwrap_or_else(vision::models::default_models_dir);
    let options = SessionOptions {
        sessions: args.worker_count(),
        intra_threads: args.intra_threads,
        device: args.device,
        cpu_arena: args.cpu_arena,
    };
    let models = Models::load(&dir, options).context("loading the models")?;
    let versions = state::model_versions(&dir).context("reading model versions")?;
    let engine = Arc::new(Engine::new(models));
    warm_up(&engine).context("warming up the models")?;
    tracing::info!(ms = started.elapsed().as_millis() as u64, models = %dir.display(), "models loaded and warmed");
    state.install(engine, versions);
    Ok(())
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = terminate => {} }
    tracing::info!("shutting down: finishing requests in flight");
}

/// Sets up logging in the requested format, at `info` unless `RUST_LOG` says otherwise.
pub fn init_logging(format: &str) {
    init_logging_with_default(format, "info");
}

/// Sets up logging in the requested format, at `default_level` unless `RUST_LOG` says otherwise.
pub fn init_logging_with_default(format: &str, default_level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    let _ = if format == "json" { builder.json().try_init() } else { builder.try_init() };
}

/// Serves HTTP on `http`, and gRPC on `grpc` when given, over `state`
/// until `shutdown` resolves; then both finish the requests in flight and
/// the worker pool closes. Every server in the workspace (`serve`, the demo,
/// the tests, the load bench) starts here.
pub async fn run(
    http: tokio::net::TcpListener,
    grpc: Option<tokio::net::TcpListener>,
    state: Arc<AppState>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        shutdown.await;
        let _ = stop_tx.send(true);
    });
    let stopped = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|stop| *stop).await;
    };
    let http_server =
        axum::serve(http, router(Arc::clone(&state))).with_graceful_shutdown(stopped(stop_rx.clone()));
    let grpc_server = async {
        match grpc {
            Some(listener) => {
                tonic::transport::Server::builder()
                    .add_service(grpc::Service::server(Arc::clone(&state)))
                    .serve_with_incoming_shutdown(
                        tokio_stream::wrappers::TcpListenerStream::new(listener),
                        stopped(stop_rx),
                    )
                    .await
            }
            None => Ok(()),
        }
    };
    let (http_done, grpc_done) = tokio::join!(http_server, grpc_server);
    state.pool.close();
    http_done.context("HTTP server")?;
    grpc_done.context("gRPC server")?;
    Ok(())
}

/// `latentpick serve`: binds HTTP and gRPC, loads the models in the
/// background (readiness turns on when they are warm), serves until
/// SIGINT/SIGTERM, then finishes the requests in flight.
pub async fn serve(args: ServeArgs) -> anyhow::Result<()> {
    init_logging(&args.log_format);
    note_malloc_arenas();
    let pool = WorkerPool::new(args.worker_count(), args.queue);
    let state = AppState::new(pool, args.limits(), args.api_keys()?);
    let listener = tokio::net::TcpListener::bind(args.http_addr)
        .await
        .with_context(|| format!("cannot listen on {}", args.http_addr))?;
    let grpc_listener = tokio::net::TcpListener::bind(args.grpc_addr)
        .await
        .with_context(|| format!("cannot listen on {}", args.grpc_addr))?;
    tracing::info!(
        http = %listener.local_addr()?, grpc = %grpc_listener.local_addr()?,
        workers = args.worker_count(), queue = args.queue, "listening"
    );
    // Models load beside the listeners: /healthz answers at once, /readyz once they are warm.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let load_error = Arc::new(std::sync::Mutex::new(None::<anyhow::Error>));
    {
        let (state, args, stop_tx, load_error) =
            (Arc::clone(&state), args.clone(), stop_tx.clone(), Arc::clone(&load_error));
        tokio::task::spawn_blocking(move || {
            if let Err(e) = load(&state, &args) {
                tracing::error!("{e:#}");
                if let Ok(mut slot) = load_error.lock() {
                    *slot = Some(e);
                }
                let _ = stop_tx.send(true);
            }
        });
    }
    tokio::spawn(async move {
        shutdown_signal().await;
        let _ = stop_tx.send(true);
    });
    let mut stop_rx = stop_rx;
    let shutdown = async move {
        let _ = stop_rx.wait_for(|stop| *stop).await;
    };
    run(listener, Some(grpc_listener), state, shutdown).await?;
    if let Some(e) = load_error.lock().ok().and_then(|mut slot| slot.take()) {
        return Err(e.context("the models could not be loaded"));
    }
    Ok(())
}
