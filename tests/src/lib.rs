//! Helpers of the end-to-end tests: a real latentpick server (the committed
//! models) in process on a local port, which can be stopped and started
//! again on the same port.

use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};

use server::input::Limits;
use server::state::{model_versions, ApiKeys, AppState};
use server::workers::WorkerPool;
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

fn engine() -> anyhow::Result<Arc<engine::Engine>> {
    static ENGINE: OnceLock<Arc<engine::Engine>> = OnceLock::new();
    if let Some(e) = ENGINE.get() {
        return Ok(Arc::clone(e));
    }
    let models = Models::load(
        &default_models_dir(),
        SessionOptions { sessions: 2, intra_threads: 1, device: vision::Device::Cpu, cpu_arena: true },
    )?;
    let engine = Arc::new(engine::Engine::new(models));
    server::warm_up(&engine)?;
    Ok(Arc::clone(ENGINE.get_or_init(|| engine)))
}

/// A server answering on a local port until stopped.
#[derive(Debug)]
pub struct TestServer {
    /// Where it listens.
    pub addr: SocketAddr,
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

impl TestServer {
    /// Starts a server on `addr` (port 0 picks a free one) with the committed models.
    pub async fn start(addr: SocketAddr) -> anyhow::Result<TestServer> {
        let engine = tokio::task::spawn_blocking(engine).await??;
        let state = AppState::new(WorkerPool::new(2, 16), Limits::default(), ApiKeys::default());
        state.install(engine, model_versions(&default_models_dir())?);
        let listener = tokio::net::TcpListener::bind(addr).await?;
        let addr = listener.local_addr()?;
        let (stop, mut stopped) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(async move {
            let shutdown = async move {
                let _ = stopped.wait_for(|s| *s).await;
            };
            if let Err(e) = server::run(listener, None, state, shutdown).await {
                eprintln!("test server: {e:#}");
            }
        });
        Ok(TestServer { addr, stop, task })
    }

    /// The base URL.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Stops listening and waits until the port is closed.
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = self.task.await;
    }
}
