//! Guards the loop applies before it asks the server anything.

use std::time::Duration;

use cell::client::ServerClient;
use cell::pick::{CellError, LoopConfig, Mode, PickLoop, Unverified};
use cell::robot::PickMotion;
use cell::simbin::SimBinConfig;
use dobot::simulated::SimArmConfig;
use dobot::{DriverTimeouts, Effector, MotionParams};

/// A simulated cell (its arm at 100x) holding `effector`.
fn simulated_cell(effector: Effector) -> cell::simcell::SimCell {
    let motion = PickMotion {
        effector,
        motion: MotionParams::default(),
        home_on_start: false,
        motion_timeout: Duration::from_secs(5),
    };
    let arm = SimArmConfig { speedup: 100.0, ..SimArmConfig::default() };
    cell::simcell::build(SimBinConfig::default(), arm, motion, DriverTimeouts::default()).expect("cell")
}

/// A client of an address where nothing listens.
fn unreachable_server() -> ServerClient {
    ServerClient::new("http://127.0.0.1:9", None, Duration::from_millis(200)).expect("client")
}

#[tokio::test]
async fn a_frame_of_another_size_than_the_calibration_stops_the_trial() {
    let frames = tempfile::tempdir().expect("tempdir");
    image::GrayImage::new(320, 240).save(frames.path().join("a.png")).expect("save");
    let camera = cell::camera::ReplayCamera::open(frames.path(), true).expect("replay");
    let sim = simulated_cell(Effector::Suction);
    // Nothing listens here: the guard must fire before any request.
    let server = unreachable_server();
    let mut pick = PickLoop::new(
        LoopConfig::new(Mode::Template),
        camera,
        sim.arm,
        server,
        sim.calibration,
        Box::new(Unverified),
        None,
        Default::default(),
        "t".into(),
    );
    let t = pick.run().await;
    match t.error {
        Some(CellError::FrameSize { got: [320, 240], want: [640, 480] }) => {}
        other => panic!("expected a frame-size error, got {other:?}"),
    }
    assert_eq!((t.report.attempts, t.report.server_retries), (0, 0));
}

/// A camera that fails on every frame, as an unplugged USB camera does.
struct Unplugged;

impl cell::camera::Camera for Unplugged {
    fn capture(&mut self) -> Result<image::GrayImage, cell::camera::CameraError> {
        Err(cell::camera::CameraError::Device {
            source_name: "v4l2:/dev/video0".into(),
            message: "No such device".into(),
        })
    }
    fn describe(&self) -> String {
        "unplugged".into()
    }
}

#[tokio::test]
async fn camera_errors_are_retried_then_stop_the_trial_with_the_last_error() {
    let sim = simulated_cell(Effector::Gripper);
    let server = unreachable_server();
    let board = cell::status::StatusBoard::default();
    let config = LoopConfig {
        camera_retries: 3,
        camera_retry_delay: Duration::from_millis(5),
        ..LoopConfig::new(Mode::Hybrid)
    };
    let mut pick = PickLoop::new(
        config,
        Unplugged,
        sim.arm,
        server,
        sim.calibration,
        Box::new(Unverified),
        None,
        std::sync::Arc::clone(&board),
        "t".into(),
    );
    let t = pick.run().await;
    let e = t.error.expect("stops");
    assert!(matches!(e, CellError::Camera { attempts: 4, .. }), "{e}");
    assert!(e.to_string().contains("No such device"), "{e}");
    let status = board.lock().expect("board").clone();
    assert_eq!((status.camera_errors, status.state), (4, cell::status::CellState::Failed));
}
