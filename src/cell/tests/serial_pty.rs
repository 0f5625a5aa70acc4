//! The Magician driver over a real tty: the simulated arm served on a
//! pseudo-terminal and the device opened with `daemon::open_serial`, the
//! path a cell takes to the arm's USB serial port (termios, the kernel's tty
//! buffering, partial reads and a hang-up are the kernel's, not a pipe's).

#![cfg(unix)]

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cell::calibration::{Calibration, MapKind, PointPair};
use cell::camera::{Camera, CameraError};
use cell::detector::{Scripted, ScriptedDetector};
use cell::pick::{CellError, LoopConfig, Mode, PickLoop, Trial, Unverified};
use cell::robot::{MagicianArm, PickMotion, Robot};
use dobot::pty::{link_device, serve_on_pty, PtyArm};
use dobot::simulated::{ArmCounters, Faults, SimArmConfig, SimulatedMagician, Workcell, HOME_POSE};
use dobot::{DriverTimeouts, Effector, Magician, MotionParams, PtpMode, RobotError};
use tokio_serial::SerialStream;

#[derive(Default)]
struct Log(Vec<(bool, [f32; 3])>, Vec<usize>);

impl Workcell for Log {
    fn stopped(&mut self, _at: [f32; 3], pending: usize) {
        self.1.push(pending);
    }
    fn grasp(&mut self, at: [f32; 3]) {
        self.0.push((true, at));
    }
    fn release(&mut self, at: [f32; 3]) {
        self.0.push((false, at));
    }
}

struct Arm {
    driver: Magician<SerialStream>,
    faults: Arc<Faults>,
    counters: Arc<ArmCounters>,
    log: Arc<Mutex<Log>>,
    pty: PtyArm,
}

/// The simulated arm on a pty, and the driver on the device it names.
fn arm_on_pty(config: SimArmConfig) -> Arm {
    let log = Arc::new(Mutex::new(Log::default()));
    let world: Arc<Mutex<dyn Workcell>> = log.clone();
    let sim = SimulatedMagician::new(config, Some(world));
    let (faults, counters) = (sim.faults(), sim.counters());
    let pty = serve_on_pty(sim).expect("a pseudo-terminal");
    let device = pty.device.to_str().expect("utf-8 path").to_string();
    let port = cell::daemon::open_serial(&device, 115_200).expect("open_serial on the pty");
    let timeouts =
        DriverTimeouts { reply: Duration::from_millis(200), attempts: 3, poll: Duration::from_millis(5) };
    Arm { driver: Magician::new(port, timeouts), faults, counters, log, pty }
}

fn quick() -> SimArmConfig {
    SimArmConfig { speedup: 200.0, ..SimArmConfig::default() }
}

fn motion() -> PickMotion {
    PickMotion {
        effector: Effector::Suction,
        motion: MotionParams::default(),
        home_on_start: true,
        motion_timeout: Duration::from_secs(10),
    }
}

#[tokio::test]
async fn start_up_home_and_a_pick_run_over_the_tty() {
    let arm = arm_on_pty(quick());
    assert!(arm.pty.device.starts_with("/dev/pts"), "{}", arm.pty.device.display());
    let mut robot = MagicianArm::new(arm.driver, motion());
    robot.prepare().await.expect("start-up and home over the tty");
    robot.pick_and_place([230.0, -20.0, -50.0], [150.0, 200.0, 0.0, 0.0]).await.expect("picked");
    let events = arm.log.lock().expect("log").0.clone();
    assert_eq!(events, vec![(true, [230.0, -20.0, -50.0]), (false, [150.0, 200.0, 0.0])]);
    assert!(arm.counters.executed.load(Ordering::Relaxed) >= 5, "home, moves and the valve ran");
}

#[tokio::test]
async fn a_dropped_reply_is_resent_and_line_noise_between_frames_is_skipped() {
    let mut arm = arm_on_pty(quick());
    arm.faults.drop_requests.store(1, Ordering::Relaxed);
    assert_eq!(arm.driver.pose().await.expect("answered on the resend"), HOME_POSE);
    assert_eq!(arm.driver.stats().resends, 1);
    arm.faults.noise_before_reply.store(3, Ordering::Relaxed);
    for _ in 0..3 {
        assert_eq!(arm.driver.pose().await.expect("noise skipped"), HOME_POSE);
    }
    assert_eq!(arm.faults.noise_before_reply.load(Ordering::Relaxed), 0, "three noisy replies sent");
    assert_eq!(arm.driver.stats().resends, 1, "the noise cost no resend");
    arm.driver.start_up(&MotionParams::default()).await.expect("a clean start-up after it");
}

#[tokio::test]
async fn the_queue_index_crosses_2_pow_32_over_the_tty() {
    let mut arm = arm_on_pty(SimArmConfig { first_index: u64::from(u32::MAX) - 1, ..quick() });
    arm.driver.start_up(&MotionParams::default()).await.expect("start-up");
    let mut last = 0;
    for k in 0..4 {
        last = arm.driver.ptp(PtpMode::MovlXyz, 200.0 + k as f32, 0.0, 0.0, 0.0).await.expect("queued");
    }
    assert!(last > u64::from(u32::MAX), "index {last} past 32 bits");
    arm.driver.wait_for(last, Duration::from_secs(5)).await.expect("done");
    assert_eq!(arm.driver.pose().await.expect("pose").x, 203.0);
}

#[tokio::test]
async fn a_link_at_a_fixed_path_names_the_device_held_by_one_driver_at_a_time() {
    let arm = arm_on_pty(quick());
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join("magician");
    link_device(&arm.pty.device, &link).expect("link");
    link_device(&arm.pty.device, &link).expect("a stale link is replaced");
    assert_eq!(std::fs::read_link(&link).expect("link"), arm.pty.device);
    // The driver holds the port exclusively: a second cell is refused.
    let path = link.to_str().expect("utf-8");
    let busy = cell::daemon::open_serial(path, 115_200).expect_err("the port is in use");
    assert!(format!("{busy:#}").contains("cannot open the arm's serial port"), "{busy:#}");
    drop(arm.driver);
    let mut again = Magician::new(
        cell::daemon::open_serial(link.to_str().expect("utf-8"), 115_200).expect("open through the link"),
        DriverTimeouts::default(),
    );
    assert_eq!(again.pose().await.expect("pose"), HOME_POSE);
    let file = dir.path().join("file");
    std::fs::write(&file, b"keep").expect("write");
    let e = link_device(&arm.pty.device, &file).expect_err("a file is kept");
    assert!(e.to_string().contains("not a link"), "{e}");
    assert_eq!(std::fs::read(&file).expect("read"), b"keep");
}

/// A camera that sees the same blank 640×480 workspace.
struct Blank;

impl Camera for Blank {
    fn capture(&mut self) -> Result<image::GrayImage, CameraError> {
        Ok(image::GrayImage::new(640, 480))
    }
    fn describe(&self) -> String {
        "blank".into()
    }
}

/// A template-mode loop over `arm` that sees one nut at the centre, and the
/// frames' 640×480 pixels → robot (150 + v/4, −80 + u/4) mm.
fn one_nut_loop(
    driver: Magician<SerialStream>,
) -> PickLoop<Blank, MagicianArm<SerialStream>, ScriptedDetector> {
    let pair = |u: f64, v: f64| PointPair { pixel: [u, v], robot_mm: [150.0 + v / 4.0, -80.0 + u / 4.0] };
    let pairs = [pair(0.0, 0.0), pair(640.0, 0.0), pair(640.0, 480.0), pair(0.0, 480.0), pair(320.0, 240.0)];
    let calibration = Calibration::fit(MapKind::Affine, &pairs, [640, 480], None, None, [-100.0, 100.0])
        .expect("calibration");
    let peak = api::MatchPeak {
        bbox: [288.0, 208.0, 352.0, 272.0],
        center: [320.0, 240.0],
        score: 0.95,
        seal_score: Some(0.99),
    };
    let script = vec![Scripted::Template(Ok(api::TemplateResponse {
        latent: [0.1, 0.2, 0.3, 0.4],
        best_score: 0.95,
        detections: vec![peak],
        ..Default::default()
    }))];
    let mut config = LoopConfig::new(Mode::Template).paper_loop();
    config.pick.max_attempts = 3;
    config.pick.max_frame_age_ms = 60_000;
    PickLoop::new(
        config,
        Blank,
        MagicianArm::new(driver, motion()),
        ScriptedDetector::new(script),
        calibration,
        Box::new(Unverified),
        None,
        Default::default(),
        "t".into(),
    )
}

/// Real-time motion (speedup 1): a pick's moves take seconds.
fn real_time() -> SimArmConfig {
    SimArmConfig { speedup: 1.0, home_s: 0.1, ..SimArmConfig::default() }
}

/// Waits until the arm has run its first command (the home), then `wait` more.
async fn mid_motion(counters: &ArmCounters, wait: Duration) -> u64 {
    while counters.executed.load(Ordering::Relaxed) == 0 {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    tokio::time::sleep(wait).await;
    counters.executed.load(Ordering::Relaxed)
}

#[tokio::test]
async fn the_port_closing_mid_motion_stops_the_trial_with_a_clear_error() {
    let arm = arm_on_pty(real_time());
    let mut pick = one_nut_loop(arm.driver);
    // Pull the cable once the first move of the pick is under way.
    let (faults, counters) = (Arc::clone(&arm.faults), Arc::clone(&arm.counters));
    let cable = tokio::spawn(async move {
        let executed = mid_motion(&counters, Duration::from_millis(200)).await;
        faults.hang_up.store(true, Ordering::Relaxed);
        executed
    });
    let started = Instant::now();
    let trial: Trial = pick.run().await;
    let executed_at_hang_up = cable.await.expect("cable");
    match &trial.error {
        Some(CellError::Robot(e @ (RobotError::Io(_) | RobotError::Closed))) => {
            let text = trial.error.as_ref().map(ToString::to_string).unwrap_or_default();
            assert!(text.contains("serial"), "{text} ({e:?})");
        }
        other => panic!("expected a closed serial link, got {other:?}"),
    }
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "failed at once, not at a timeout: {:?}",
        started.elapsed()
    );
    let events = arm.log.lock().expect("log").0.clone();
    assert!(events.is_empty(), "the pick never reached its grasp: {events:?}");
    assert!(executed_at_hang_up >= 1, "the link went mid-motion, after the home");
    assert_eq!(trial.report.successes, 0);
    assert!(arm.pty.task.is_finished(), "the arm's side closed");
}

#[tokio::test]
async fn a_stop_request_mid_motion_stops_the_arm_where_it_is() {
    let arm = arm_on_pty(real_time());
    let stop = tokio_util::sync::CancellationToken::new();
    let mut pick = one_nut_loop(arm.driver).with_stop(stop.clone());
    let counters = Arc::clone(&arm.counters);
    let signal = tokio::spawn(async move {
        let executed = mid_motion(&counters, Duration::from_millis(200)).await;
        stop.cancel();
        executed
    });
    let trial = pick.run().await;
    let executed_at_stop = signal.await.expect("signal");
    match &trial.error {
        Some(e @ CellError::Interrupted { arm: Ok(()) }) => {
            assert!(e.to_string().contains("the arm was stopped"), "{e}");
        }
        other => panic!("expected an interrupted trial with the arm stopped, got {other:?}"),
    }
    assert!(trial.report.stopped.starts_with("interrupted"), "{}", trial.report.stopped);
    let pending = arm.log.lock().expect("log").1.clone();
    assert_eq!(pending.len(), 1, "one force stop: {pending:?}");
    assert!(pending[0] >= 1, "the pick's later commands were still queued: {pending:?}");
    // Nothing more runs: the queue was stopped and cleared.
    let executed = arm.counters.executed.load(Ordering::Relaxed);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(arm.counters.executed.load(Ordering::Relaxed), executed, "the arm stays stopped");
    assert!(executed <= executed_at_stop + 1, "at most the move under way finished");
    assert!(arm.log.lock().expect("log").0.is_empty(), "never grasped");
}
