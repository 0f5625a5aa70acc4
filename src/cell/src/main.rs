//! `latentpick-cell`: the cell daemon. `run` (the default) runs one trial
//! against the server; `calibrate` fits the camera-to-robot map from point
//! pairs in a file or by jogging the arm to markers; `sim-arm` (in a build
//! with the simulator, feature `sim`) serves the simulated Magician on a
//! pseudo-terminal.

use std::io::BufRead;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};

use cell::calibration::{read_pairs, Calibration, MapKind, PointPair};
use cell::config::CellConfig;
use cell::pick::Mode;

/// The picking cell's daemon: owns the camera and the arm, asks the server, picks.
#[derive(Debug, Parser)]
#[command(name = "latentpick-cell", version, about, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run one trial (the default).
    Run(RunArgs),
    /// Fit and save a camera-to-robot calibration.
    Calibrate(CalibrateArgs),
    /// Serve the simulated Magician on a pseudo-terminal, for a cell or any
    /// other Dobot client to open as the arm's serial port.
    #[cfg(feature = "sim")]
    SimArm(SimArmArgs),
}

#[cfg(feature = "sim")]
#[derive(Debug, Args)]
struct SimArmArgs {
    /// A link to create at this path, pointing at the pty's device (which is printed).
    #[arg(long)]
    pty: PathBuf,
    /// Run this many times faster than the motion-time model.
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Value of the queue counter at power-on (e.g. 4294967290 to cross 2^32).
    #[arg(long, default_value_t = 0)]
    first_index: u64,
    /// Append each grasp and release (robot mm) to this JSON-lines file.
    #[arg(long)]
    log: Option<PathBuf>,
}

#[derive(Debug, Clone, Args, Default)]
struct RunArgs {
    /// TOML configuration (see deploy/cell.toml); flags override it.
    #[arg(long, env = "LATENTPICK_CELL_CONFIG")]
    config: Option<PathBuf>,
    /// Server base URL.
    #[arg(long)]
    server: Option<String>,
    /// Bearer token for the server.
    #[arg(long, env = "LATENTPICK_API_KEY", hide_env_values = true)]
    api_key: Option<String>,
    /// Camera: sim, replay:<dir> or v4l2:<device>.
    #[arg(long)]
    camera: Option<String>,
    /// Arm: sim or a serial device.
    #[arg(long)]
    robot_port: Option<String>,
    /// Calibration JSON.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// template or hybrid.
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Score needed to pick.
    #[arg(long)]
    threshold: Option<f32>,
    /// Where to record trials.
    #[arg(long)]
    record_dir: Option<PathBuf>,
    /// Address of /status and /metrics ("off" to disable).
    #[arg(long)]
    status_addr: Option<String>,
    /// Most pick attempts.
    #[arg(long)]
    max_attempts: Option<u32>,
    /// Seed of the simulated bin (trial i gets seed + i).
    #[cfg(feature = "sim")]
    #[arg(long)]
    sim_seed: Option<u64>,
    /// Trials back to back; 0 runs until stopped.
    #[arg(long)]
    trials: Option<u32>,
    /// Pause between trials, s.
    #[arg(long)]
    pause_s: Option<u64>,
    /// Log format: text or json.
    #[arg(long, default_value = "text")]
    log_format: String,
}

#[derive(Debug, Args)]
struct CalibrateArgs {
    /// CSV of point pairs `u,v,x,y` (pixel, robot mm).
    #[arg(long, conflicts_with = "jog")]
    pairs: Option<PathBuf>,
    /// Jog the arm to each marker of this CSV of pixels `u,v` and read GetPose there.
    #[arg(long)]
    jog: Option<PathBuf>,
    /// Serial port of the arm (with --jog).
    #[arg(long, default_value = "/dev/ttyUSB0")]
    robot_port: String,
    /// homography (≥ 4 pairs) or affine (≥ 3).
    #[arg(long, default_value = "homography")]
    kind: String,
    /// Size of the workspace image the pixels are in, WxH.
    #[arg(long)]
    image_size: String,
    /// Crop of the camera frame the image is, x,y,w,h.
    #[arg(long)]
    crop: Option<String>,
    /// Lowest target z, mm.
    #[arg(long, default_value_t = -60.0, allow_hyphen_values = true)]
    z_min: f64,
    /// Highest target z, mm.
    #[arg(long, default_value_t = 120.0, allow_hyphen_values = true)]
    z_max: f64,
    /// Where to save the calibration.
    #[arg(long, default_value = "calibration.json")]
    out: PathBuf,
}

fn parse_numbers<const N: usize>(text: &str, sep: char, what: &str) -> anyhow::Result<[u32; N]> {
    let v: Vec<u32> = text
        .split(sep)
        .map(|p| p.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{what} {text:?}"))?;
    v.try_into().map_err(|_| anyhow::anyhow!("{what} {text:?}: expected {N} numbers"))
}

fn apply_flags(config: &mut CellConfig, a: &RunArgs) -> anyhow::Result<()> {
    if let Some(v) = &a.server {
        config.server.url = v.clone();
    }
    if let Some(v) = &a.api_key {
        config.server.api_key = Some(v.clone());
    }
    if let Some(v) = &a.camera {
        config.camera.source = v.clone();
    }
    if let Some(v) = &a.robot_port {
        config.robot.port = v.clone();
    }
    if let Some(v) = &a.calibration {
        config.calibration.file = Some(v.clone());
    }
    if let Some(v) = a.mode {
        config.pick.mode = v;
    }
    if let Some(v) = a.threshold {
        config.pick.threshold = Some(v);
    }
    if let Some(v) = &a.record_dir {
        config.record.dir = Some(v.clone());
    }
    if let Some(v) = &a.status_addr {
        config.status.addr =
            cell::config::parse_status_addr(v).map_err(|e| anyhow::anyhow!("--status-addr: {e}"))?;
    }
    if let Some(v) = a.max_attempts {
        config.pick.max_attempts = v;
    }
    #[cfg(feature = "sim")]
    if let Some(v) = a.sim_seed {
        config.sim.bin.seed = v;
    }
    if let Some(v) = a.trials {
        config.run.trials = v;
    }
    if let Some(v) = a.pause_s {
        config.run.pause_s = v;
    }
    Ok(())
}

async fn run(a: RunArgs) -> anyhow::Result<()> {
    let mut config = match &a.config {
        Some(path) => CellConfig::load(path)?,
        None => CellConfig::default(),
    };
    apply_flags(&mut config, &a)?;
    let board = Arc::default();
    let one = config.run.trials == 1;
    // Each trial's report goes to stdout as it ends: pretty for one trial,
    // one JSON line per trial otherwise.
    let print_report = |i: u32, trial: &cell::pick::Trial| {
        let text = if one {
            serde_json::to_string_pretty(&trial.report)
        } else {
            serde_json::to_string(&trial.report)
        };
        match text {
            Ok(t) => println!("{t}"),
            Err(e) => tracing::error!("trial {i}: cannot print its report: {e}"),
        }
        if let Some(e) = &trial.error {
            tracing::error!(trial = i, "trial ended early: {e}");
        }
    };
    // SIGTERM or Ctrl-C: the trial under way stops the arm where it is,
    // writes its report and records, and the daemon exits 0.
    let stop = tokio_util::sync::CancellationToken::new();
    let on_signal = stop.clone();
    tokio::spawn(async move {
        shutdown_signal().await;
        tracing::warn!("stop signal: ending the trial");
        on_signal.cancel();
    });
    let mut trials = cell::daemon::run_trials(&config, board, stop, print_report).await?;
    match trials.pop().and_then(|t| t.error) {
        Some(cell::pick::CellError::Interrupted { arm: Ok(()) }) => Ok(()),
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// Ctrl-C, or SIGTERM (`docker stop`, a Kubernetes pod ending).
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    let _ = tokio::signal::ctrl_c().await;
}

async fn calibrate(a: CalibrateArgs) -> anyhow::Result<()> {
    let kind = match a.kind.as_str() {
        "homography" => MapKind::Homography,
        "affine" => MapKind::Affine,
        other => anyhow::bail!("--kind {other:?}: use homography or affine"),
    };
    let image_size: [u32; 2] = parse_numbers(&a.image_size, 'x', "--image-size")?;
    let crop: Option<[u32; 4]> = a.crop.as_deref().map(|c| parse_numbers(c, ',', "--crop")).transpose()?;
    let pairs: Vec<PointPair> = if let Some(path) = &a.pairs {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        read_pairs(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
    } else if let Some(path) = &a.jog {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let markers: Vec<[f64; 2]> = text
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
            .filter_map(|l| {
                let v: Vec<f64> = l.split(',').filter_map(|p| p.trim().parse().ok()).collect();
                (v.len() >= 2).then(|| [v[0], v[1]])
            })
            .collect();
        let port = cell::daemon::open_serial(&a.robot_port, 115_200)?;
        let mut arm = dobot::Magician::new(port, dobot::DriverTimeouts::default());
        let stdin = std::io::stdin();
        cell::daemon::jog_pairs(&mut arm, &markers, stdin.lock().lines(), |line| eprintln!("{line}")).await?
    } else {
        anyhow::bail!("give --pairs FILE or --jog MARKERS");
    };
    let c = Calibration::fit(kind, &pairs, image_size, crop, None, [a.z_min, a.z_max])?;
    c.save(&a.out)?;
    let r = &c.residuals;
    println!(
        "{} pairs, {:?}: residual rms {:.3} mm, max {:.3} mm, held-out max {}; saved {}",
        pairs.len(),
        kind,
        r.rms_mm,
        r.max_mm,
        r.held_out_max_mm.map_or("n/a (no spare pairs)".to_string(), |v| format!("{v:.3} mm")),
        a.out.display()
    );
    Ok(())
}

#[cfg(all(unix, feature = "sim"))]
async fn sim_arm(a: SimArmArgs) -> anyhow::Result<()> {
    use dobot::pty::{link_device, serve_on_pty, EffectorLog};
    use dobot::simulated::{SimArmConfig, SimulatedMagician, Workcell};
    if !(a.speedup.is_finite() && a.speedup > 0.0) {
        anyhow::bail!("--speedup {} must be a positive number", a.speedup);
    }
    let world = match &a.log {
        Some(path) => {
            let log =
                EffectorLog::create(path).with_context(|| format!("cannot create {}", path.display()))?;
            let world: Arc<std::sync::Mutex<dyn Workcell>> = Arc::new(std::sync::Mutex::new(log));
            Some(world)
        }
        None => None,
    };
    let config = SimArmConfig { speedup: a.speedup, first_index: a.first_index, ..SimArmConfig::default() };
    let arm = serve_on_pty(SimulatedMagician::new(config, world))?;
    link_device(&arm.device, &a.pty).with_context(|| format!("cannot link {}", a.pty.display()))?;
    println!("{}", arm.device.display());
    tracing::info!(device = %arm.device.display(), link = %a.pty.display(), "simulated Magician on a pty");
    let ended = tokio::select! {
        _ = shutdown_signal() => Ok(()),
        t = arm.task => t.map_err(|e| anyhow::anyhow!("the simulated arm failed: {e}")),
    };
    if let Err(e) = std::fs::remove_file(&a.pty) {
        tracing::warn!("cannot remove {}: {e}", a.pty.display());
    }
    ended
}

#[cfg(all(not(unix), feature = "sim"))]
async fn sim_arm(_: SimArmArgs) -> anyhow::Result<()> {
    anyhow::bail!("sim-arm needs a Unix pseudo-terminal")
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let command = cli.command.unwrap_or(Command::Run(cli.run));
    let log_format = match &command {
        Command::Run(a) => a.log_format.clone(),
        _ => "text".into(),
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let _ = if log_format == "json" { builder.json().try_init() } else { builder.try_init() };
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async {
        match command {
            Command::Run(a) => run(a).await,
            Command::Calibrate(a) => calibrate(a).await,
            #[cfg(feature = "sim")]
            Command::SimArm(a) => sim_arm(a).await,
        }
    })
}
