//! The Magician driver against the simulated arm over an in-memory pipe:
//! start-up, homing, a pick, queue completion, a timeout with resend,
//! alarms, a vanished arm.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cell::robot::{MagicianArm, PickMotion, Robot};
use dobot::protocol::id;
use dobot::simulated::{SimArmConfig, SimulatedMagician, Workcell, ALARM_LIMIT, HOME_POSE};
use dobot::{DriverTimeouts, Effector, Magician, MotionParams, PtpMode, RobotError};

#[derive(Default)]
struct Log(Vec<(bool, [f32; 3])>);

impl Workcell for Log {
    fn grasp(&mut self, at: [f32; 3]) {
        self.0.push((true, at));
    }
    fn release(&mut self, at: [f32; 3]) {
        self.0.push((false, at));
    }
}

fn fast() -> DriverTimeouts {
    DriverTimeouts { reply: Duration::from_millis(150), attempts: 3, poll: Duration::from_millis(2) }
}

fn arm(
    config: SimArmConfig,
) -> (Magician<tokio::io::DuplexStream>, Arc<dobot::simulated::Faults>, Arc<Mutex<Log>>) {
    let log = Arc::new(Mutex::new(Log::default()));
    let world: Arc<Mutex<dyn Workcell>> = log.clone();
    let sim = SimulatedMagician::new(config, Some(world));
    let faults = sim.faults();
    let (pipe, _task) = sim.spawn();
    (Magician::new(pipe, fast()), faults, log)
}

fn quick() -> SimArmConfig {
    SimArmConfig { speedup: 200.0, ..SimArmConfig::default() }
}

#[tokio::test]
async fn start_up_home_and_a_move_complete_in_order() {
    let (mut m, _faults, _log) = arm(quick());
    let pose = m.start_up(&MotionParams::default()).await.expect("start-up");
    assert_eq!(pose, HOME_POSE);
    m.home(Duration::from_secs(5)).await.expect("homes");
    let a = m.ptp(PtpMode::MovjXyz, 250.0, 0.0, 0.0, 0.0).await.expect("queued");
    let b = m.ptp(PtpMode::JumpXyz, 200.0, 100.0, -40.0, 10.0).await.expect("queued");
    assert_eq!(b, a + 1, "queue indices rise by one");
    assert!(m.current_index().await.expect("index") < b, "not done at once");
    m.wait_for(b, Duration::from_secs(5)).await.expect("done");
    let pose = m.pose().await.expect("pose");
    assert_eq!((pose.x, pose.y, pose.z, pose.r), (200.0, 100.0, -40.0, 10.0));
    assert!(m.left_space().await.expect("space") > 0);
    assert_eq!(m.stats().resends, 0);
}

#[tokio::test]
async fn completion_compares_u64_with_at_least_past_the_32_bit_range() {
    let (mut m, _faults, _log) = arm(SimArmConfig { first_index: u64::from(u32::MAX) - 1, ..quick() });
    m.start_up(&MotionParams::default()).await.expect("start-up");
    let mut last = 0;
    for k in 0..4 {
        last = m.ptp(PtpMode::MovlXyz, 200.0 + k as f32, 0.0, 0.0, 0.0).await.expect("queued");
    }
    assert!(last > u64::from(u32::MAX), "index {last} past 32 bits");
    // Wait for an earlier command after all have finished: the counter is
    // past it, and `>=` still returns.
    m.wait_for(last, Duration::from_secs(5)).await.expect("done");
    m.wait_for(last - 3, Duration::from_millis(50)).await.expect("counter past the target");
}

#[tokio::test]
async fn a_pick_grasps_at_the_target_and_releases_at_the_place() {
    let (m, _faults, log) = arm(quick());
    let motion = PickMotion {
        effector: Effector::Suction,
        motion: MotionParams::default(),
        home_on_start: true,
        motion_timeout: Duration::from_secs(5),
    };
    let mut robot = MagicianArm::new(m, motion);
    robot.prepare().await.expect("prepared");
    robot.pick_and_place([230.0, -20.0, -50.0], [150.0, 200.0, 0.0, 0.0]).await.expect("picked");
    let events = log.lock().expect("log").0.clone();
    assert_eq!(events, vec![(true, [230.0, -20.0, -50.0]), (false, [150.0, 200.0, 0.0])]);
}

#[tokio::test]
async fn a_lost_reply_is_resent_and_a_silent_arm_times_out() {
    let (mut m, faults, _log) = arm(quick());
    faults.drop_requests.store(1, Ordering::Relaxed);
    let started = std::time::Instant::now();
    let pose = m.pose().await.expect("answered on the resend");
    assert_eq!(pose, HOME_POSE);
    assert_eq!(m.stats().resends, 1);
    assert!(started.elapsed() >= Duration::from_millis(150), "waited one reply timeout");
    faults.silent.store(true, Ordering::Relaxed);
    match m.pose().await {
        Err(RobotError::Timeout { id: 10, attempts: 3, .. }) => {}
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert_eq!(m.stats().resends, 3);
}

#[tokio::test]
async fn alarms_stop_the_queue_are_reported_and_clear() {
    let (mut m, faults, _log) = arm(quick());
    m.start_up(&MotionParams::default()).await.expect("start-up");
    // Out of reach: the controller raises its limit alarm and stops.
    let index = m.ptp(PtpMode::MovjXyz, 400.0, 0.0, 0.0, 0.0).await.expect("queued");
    match m.wait_for(index, Duration::from_secs(2)).await {
        Err(RobotError::Alarm(bits)) => assert_eq!(bits, vec![ALARM_LIMIT]),
        other => panic!("expected the limit alarm, got {other:?}"),
    }
    m.clear_alarms().await.expect("cleared");
    assert!(m.alarms().await.expect("read").is_empty());
    faults.raise_alarm.store(u32::from(ALARM_LIMIT) + 1 + 3, Ordering::Relaxed);
    assert_eq!(m.alarms().await.expect("read"), vec![ALARM_LIMIT + 3]);
    // Start-up refuses to run over alarms a person has not looked at.
    assert!(matches!(m.start_up(&MotionParams::default()).await, Err(RobotError::Alarm(_))));
    m.request(&dobot::codec::Packet::new(id::CLEAR_ALARMS_ALT, dobot::codec::Ctrl::SET, vec![]))
        .await
        .expect("pydobot's clear id works too");
    m.start_up(&MotionParams::default()).await.expect("clean start");
}

#[tokio::test]
async fn a_vanished_arm_is_a_closed_link_not_a_hang() {
    let (driver_end, arm_end) = tokio::io::duplex(64);
    drop(arm_end);
    let mut m = Magician::new(driver_end, fast());
    let e = m.pose().await.expect_err("no arm");
    assert!(matches!(e, RobotError::Io(_) | RobotError::Closed), "{e}");
}

#[tokio::test]
async fn jog_to_marker_calibration_reads_the_pose_at_each_marker() {
    let (mut m, faults, _log) = arm(quick());
    let markers = [[40.0, 40.0], [600.0, 40.0], [600.0, 440.0], [40.0, 440.0], [320.0, 240.0]];
    // The person jogs the tip to robot = (150 + 0.3 v, -95 + 0.3 u) for each marker, then presses Enter.
    let truth = |p: [f64; 2]| [150.0 + 0.3 * p[1], -95.0 + 0.3 * p[0]];
    let mut next = 0;
    let input = std::iter::from_fn(|| {
        let p = markers.get(next)?;
        let [x, y] = truth(*p);
        *faults.jog.lock().expect("jog") = Some([x as f32, y as f32, -40.0]);
        next += 1;
        Some(Ok(String::new()))
    });
    let mut prompts = Vec::new();
    let pairs = cell::daemon::jog_pairs(&mut m, &markers, input, |l| prompts.push(l)).await.expect("pairs");
    assert_eq!(pairs.len(), 5);
    assert!(prompts[0].contains("marker 1 of 5"), "{prompts:?}");
    let c = cell::calibration::Calibration::fit(
        cell::calibration::MapKind::Affine,
        &pairs,
        [640, 480],
        None,
        None,
        [-60.0, 40.0],
    )
    .expect("fits");
    assert!(c.residuals.max_mm < 1e-3, "f32 pose readings fit exactly: {:?}", c.residuals);
    let short = cell::daemon::jog_pairs(&mut m, &markers, std::iter::empty(), |_| {}).await;
    assert!(short.expect_err("no input").to_string().contains("input ended"));
}
