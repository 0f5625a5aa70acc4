//! Running a cell from its configuration: builds the camera, the arm, the
//! calibration, the recorder and the status endpoint, and runs one trial.

use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use tokio_util::sync::CancellationToken;

use crate::calibration::Calibration;
use crate::camera::{Camera, ReplayCamera, V4l2Camera};
use crate::client::ServerClient;
use crate::config::CellConfig;
use crate::pick::{Heights, PickJudge, PickLoop, Trial, Unverified};
use crate::record::Recorder;
use crate::robot::{MagicianArm, PickMotion, Robot};
use crate::status::StatusBoard;
use dobot::{DriverTimeouts, Magician};

/// The driver timeouts a configuration gives.
pub fn timeouts(config: &CellConfig) -> DriverTimeouts {
    DriverTimeouts {
        reply: Duration::from_millis(config.robot.reply_timeout_ms.max(1)),
        attempts: config.robot.attempts.max(1),
        ..DriverTimeouts::default()
    }
}

/// The pick motion a configuration gives.
pub fn pick_motion(config: &CellConfig) -> PickMotion {
    PickMotion {
        effector: config.robot.effector,
        motion: config.robot.motion,
        home_on_start: config.robot.home_on_start,
        motion_timeout: Duration::from_secs(config.robot.motion_timeout_s.max(1)),
    }
}

/// A trial id from the mode and the clock.
pub fn trial_id(config: &CellConfig) -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    format!("{}-{secs}", config.pick.mode.name())
}

/// Serves `/status` and `/metrics` on `addr` in the background.
pub async fn serve_status(
    addr: std::net::SocketAddr,
    board: StatusBoard,
) -> anyhow::Result<std::net::SocketAddr> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .with_context(|| format!("cannot listen on {addr} for /status"))?;
    let bound = listener.local_addr()?;
    tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, crate::status::router(board)).await {
            tracing::error!("status endpoint: {e}");
        }
    });
    Ok(bound)
}

/// Runs one trial as `config` says, with `board` for status (served on
/// `status.addr` when set).
pub async fn run(config: &CellConfig, board: StatusBoard) -> anyhow::Result<Trial> {
    start(config, &board).await?;
    run_trial(config, board, CancellationToken::new()).await
}

/// Validates `config` and serves status on `status.addr` when set.
async fn start(config: &CellConfig, board: &StatusBoard) -> anyhow::Result<()> {
    config.validate()?;
    if let Some(addr) = config.status.addr {
        let bound = serve_status(addr, Arc::clone(board)).await?;
        tracing::info!("cell status on http://{bound}/status");
    }
    Ok(())
}

/// Runs `run.trials` trials (0: until stopped) with `run.pause_s` between
/// them, serving status once for all; a simulated cell's trial `i` gets the
/// bin seed `sim.bin.seed + i`. `on_trial` sees each trial as it ends. A
/// trial that ends in an error (the server away past its patience, say)
/// does not stop a daemon that runs until stopped; with a set number of
/// trials the first error ends the run.
///
/// Cancelling `stop` ends the trial under way with
/// [`crate::pick::CellError::Interrupted`] (the arm stopped where it is, the
/// report and records written), or the pause between trials; no trial
/// starts after it.
pub async fn run_trials(
    config: &CellConfig,
    board: StatusBoard,
    stop: CancellationToken,
    mut on_trial: impl FnMut(u32, &Trial),
) -> anyhow::Result<Vec<Trial>> {
    start(config, &board).await?;
    let forever = config.run.trials == 0;
    let mut trials = Vec::new();
    for i in 0u32.. {
        if !forever && i >= config.run.trials {
            break;
        }
        if i > 0 {
            tokio::select! {
                () = tokio::time::sleep(Duration::from_secs(config.run.pause_s)) => {}
                () = stop.cancelled() => break,
            }
        }
        if stop.is_cancelled() {
            break;
        }
        let trial = run_trial(&nth_trial(config, i), Arc::clone(&board), stop.clone()).await?;
        on_trial(i, &trial);
        let failed = trial.error.is_some() && !stop.is_cancelled();
        if forever {
            // Keep only the last: a daemon that runs for months must not grow.
            trials.clear();
        }
        trials.push(trial);
        if failed && !forever {
            break;
        }
    }
    Ok(trials)
}

/// Trial `i`'s configuration: a simulated cell's bin seed is `sim.bin.seed
/// + i`, a fresh pile each trial; a real cell's is `config` as it is.
fn nth_trial(config: &CellConfig, i: u32) -> CellConfig {
    #[cfg(feature = "sim")]
    {
        let mut nth = config.clone();
        nth.sim.bin.seed = config.sim.bin.seed.wrapping_add(u64::from(i));
        nth
    }
    #[cfg(not(feature = "sim"))]
    {
        let _ = i;
        config.clone()
    }
}

/// What a trial's loop gets, whatever its camera and arm.
struct TrialParts {
    loop_config: crate::pick::LoopConfig,
    server: ServerClient,
    recorder: Option<Recorder>,
    board: StatusBoard,
    trial: String,
    stop: CancellationToken,
}

impl TrialParts {
    fn new(config: &CellConfig, board: StatusBoard, stop: CancellationToken) -> anyhow::Result<Self> {
        let api_key = config.server.resolve_api_key()?;
        let server = ServerClient::new(
            &config.server.url,
            api_key,
            Duration::from_millis(config.server.timeout_ms.max(1)),
        )?;
        let trial = trial_id(config);
        let recorder = match &config.record.dir {
            Some(dir) => Some(
                Recorder::create(dir, &trial)
                    .with_context(|| format!("cannot record under {}", dir.display()))?,
            ),
            None => None,
        };
        Ok(Self { loop_config: config.loop_config(), server, recorder, board, trial, stop })
    }

    /// Runs the trial's loop with this camera, arm and calibration.
    async fn run<C: Camera, R: Robot>(
        self,
        camera: C,
        arm: R,
        calibration: Calibration,
        judge: Box<dyn PickJudge>,
        heights: Option<Heights>,
    ) -> Trial {
        let mut pick = PickLoop::new(
            self.loop_config,
            camera,
            arm,
            self.server,
            calibration,
            judge,
            self.recorder,
            self.board,
            self.trial,
        );
        if let Some(h) = heights {
            pick = pick.with_heights(h);
        }
        pick.with_stop(self.stop).run().await
    }
}

/// One trial, without the status endpoint.
async fn run_trial(
    config: &CellConfig,
    board: StatusBoard,
    stop: CancellationToken,
) -> anyhow::Result<Trial> {
    let parts = TrialParts::new(config, board, stop)?;
    let calibration_file = match &config.calibration.file {
        Some(path) => Some(Calibration::load(path)?),
        None => None,
    };
    if config.simulated() {
        #[cfg(feature = "sim")]
        {
            let (motion, timeouts) = (pick_motion(config), timeouts(config));
            let (sim, stereo, crop) = (&config.sim, &config.stereo, config.camera.crop);
            let c = crate::simcell::configured(sim, stereo, crop, motion, timeouts, calibration_file)?;
            return Ok(parts.run(c.camera, c.arm, c.calibration, Box::new(c.judge), c.heights).await);
        }
        #[cfg(not(feature = "sim"))]
        anyhow::bail!(crate::config::NO_SIMULATOR);
    }
    let calibration = calibration_file.context(
        "a real cell needs a calibration: run `latentpick-cell calibrate` and set calibration.file",
    )?;
    let heights = if config.stereo.enabled {
        let eye = [config.camera.width / 2, config.camera.height];
        let gauge = config.stereo.gauge(eye, &calibration, config.camera.crop)?;
        Some(Heights { gauge, policy: config.stereo.policy() })
    } else {
        None
    };
    let camera = open_camera(config)?;
    tracing::info!(camera = camera.describe(), port = config.robot.port, "opening the arm");
    let port = open_serial(&config.robot.port, config.robot.baud)?;
    let arm = MagicianArm::new(Magician::new(port, timeouts(config)), pick_motion(config));
    Ok(parts.run(camera, arm, calibration, Box::new(Unverified), heights).await)
}

/// The camera `camera.source` names (replay or V4L2).
fn open_camera(config: &CellConfig) -> anyhow::Result<Box<dyn Camera>> {
    if let Some(dir) = config.camera.source.strip_prefix("replay:") {
        Ok(Box::new(
            ReplayCamera::open(std::path::Path::new(dir), config.camera.repeat)?
                .side_by_side(config.camera.side_by_side),
        ))
    } else if let Some(device) = config.camera.source.strip_prefix("v4l2:") {
        Ok(Box::new(V4l2Camera::open(
            std::path::Path::new(device),
            config.camera.width,
            config.camera.height,
            config.camera.side_by_side,
        )?))
    } else {
        anyhow::bail!("camera.source {:?} needs robot.port = \"sim\"", config.camera.source)
    }
}

/// Jog-to-marker calibration: for each marker pixel, `prompt` asks the
/// person to jog the tip onto it, the next line of `input` says it is there,
/// and GetPose gives the robot XY.
pub async fn jog_pairs<T, I>(
    arm: &mut Magician<T>,
    markers: &[[f64; 2]],
    mut input: I,
    mut prompt: impl FnMut(String),
) -> anyhow::Result<Vec<crate::calibration::PointPair>>
where
    T: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send,
    I: Iterator<Item = std::io::Result<String>>,
{
    let mut pairs = Vec::with_capacity(markers.len());
    for (i, pixel) in markers.iter().enumerate() {
        prompt(format!(
            "marker {} of {} at pixel ({:.1}, {:.1}): jog the tip onto it, then press Enter",
            i + 1,
            markers.len(),
            pixel[0],
            pixel[1]
        ));
        if input.next().transpose()?.is_none() {
            anyhow::bail!("input ended before every marker was jogged ({i} of {})", markers.len());
        }
        let pose = arm.pose().await?;
        prompt(format!("  read x = {:.2} mm, y = {:.2} mm", pose.x, pose.y));
        pairs.push(crate::calibration::PointPair {
            pixel: *pixel,
            robot_mm: [f64::from(pose.x), f64::from(pose.y)],
        });
    }
    Ok(pairs)
}

/// Opens a serial port at 115200 8N1 without flow control.
pub fn open_serial(path: &str, baud: u32) -> anyhow::Result<tokio_serial::SerialStream> {
    use tokio_serial::SerialPortBuilderExt;
    tokio_serial::new(path, baud)
        .data_bits(tokio_serial::DataBits::Eight)
        .parity(tokio_serial::Parity::None)
        .stop_bits(tokio_serial::StopBits::One)
        .flow_control(tokio_serial::FlowControl::None)
        .open_native_async()
        .with_context(|| format!("cannot open the arm's serial port {path}"))
}
