//! `latentpick demo`, the default job: the server with the shipped models
//! on a local port, and one simulated cell (camera, Dobot Magician over its
//! serial protocol, a bin of 25 nuts) picking against it over HTTP until
//! the paper's halt rule stops it. Prints success rate, percent cleared and
//! picks per hour.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use clap::Args;

/// Arguments of `latentpick demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// template (paper §4.1) or hybrid (§4.2).
    #[arg(long, value_enum, default_value = "template")]
    mode: cell::pick::Mode,
    /// Scene preset of the bin.
    #[arg(long, default_value = "lighting")]
    preset: String,
    /// Seed of the bin.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Nuts in the bin.
    #[arg(long, default_value_t = 25)]
    nuts: usize,
    /// The simulated arm runs this many times faster than real (robot time is scaled back for picks per hour).
    #[arg(long, default_value_t = 20.0)]
    speedup: f64,
    /// Record the trial (data engine) under this folder.
    #[arg(long)]
    record_dir: Option<PathBuf>,
    /// Serve the cell's /status and /metrics here (e.g. 127.0.0.1:9090).
    #[arg(long)]
    status_addr: Option<std::net::SocketAddr>,
    /// Folder holding manifest.json and the model files.
    #[arg(long)]
    models: Option<PathBuf>,
}

impl Default for DemoArgs {
    fn default() -> Self {
        Self {
            mode: cell::pick::Mode::Template,
            preset: "lighting".into(),
            seed: 1,
            nuts: 25,
            speedup: 20.0,
            record_dir: None,
            status_addr: None,
            models: None,
        }
    }
}

/// Runs the demo. Logs only warnings unless `RUST_LOG` says otherwise.
pub async fn run(args: DemoArgs) -> anyhow::Result<()> {
    server::init_logging_with_default("text", "warn");
    let started = Instant::now();
    let addr = start_server(args.models.clone()).await?;
    println!(
        "latentpick demo: server on http://{addr} (models loaded in {:.1} s)",
        started.elapsed().as_secs_f64()
    );

    let mut config = cell::config::CellConfig::default();
    config.server.url = format!("http://{addr}");
    config.pick.mode = args.mode;
    config.pick.seed = Some(args.seed);
    config.sim.speedup = args.speedup;
    config.sim.bin.preset = args.preset.clone();
    config.sim.bin.seed = args.seed;
    config.sim.bin.nuts = args.nuts;
    config.record.dir = args.record_dir.clone();
    config.status.addr = args.status_addr;
    println!(
        "simulated cell: {} bin of {} nuts (seed {}), {} mode, Magician over its serial protocol at {}x speed",
        args.preset,
        args.nuts,
        args.seed,
        args.mode.name(),
        args.speedup
    );
    let trial = cell::daemon::run(&config, Arc::default()).await?;
    let r = &trial.report;
    let pct = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.1} %"));
    println!("\ntrial {}: stopped after {} ({:.1} s wall)", r.trial, r.stopped, r.wall_s);
    println!(
        "  attempts {}, successes {}, frames {}, template updates {}",
        r.attempts, r.successes, r.frames, r.template_updates
    );
    println!("  success rate   {}", pct(r.success_rate.map(|v| v * 100.0)));
    println!("  percent cleared {}", pct(r.percent_cleared));
    println!(
        "  picks per hour {} (sense {:.1} s + compute {:.1} s + robot {:.1} s at real arm speed)",
        r.picks_per_hour.map_or("n/a".into(), |v| format!("{v:.0}")),
        r.t_sense_s,
        r.t_compute_s,
        r.t_robot_s
    );
    println!("  paper (25 nuts, 5 trials): success 90–100 %, cleared 100 %, 205–224 picks per hour");
    if let Some(dir) = &args.record_dir {
        println!("  records under {}", dir.join(&r.trial).display());
    }
    match trial.error {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// Starts the server in this process on a free loopback port, with its
/// defaults (and its `LATENTPICK_*` environment) as `serve` would take
/// them, the models loaded and warm; answers its address.
pub async fn start_server(models: Option<PathBuf>) -> anyhow::Result<std::net::SocketAddr> {
    #[derive(clap::Parser)]
    struct ServeDefaults {
        #[command(flatten)]
        serve: server::ServeArgs,
    }
    let mut serve_args = <ServeDefaults as clap::Parser>::try_parse_from(["latentpick"])?.serve;
    if models.is_some() {
        serve_args.models = models;
    }
    let pool = server::workers::WorkerPool::new(serve_args.worker_count(), serve_args.queue);
    let state = server::state::AppState::new(pool, serve_args.limits(), server::state::ApiKeys::default());
    {
        let (state, serve_args) = (Arc::clone(&state), serve_args.clone());
        tokio::task::spawn_blocking(move || server::load(&state, &serve_args)).await??;
    }
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let addr = listener.local_addr()?;
    tokio::spawn(server::run(listener, None, state, std::future::pending()));
    Ok(addr)
}
