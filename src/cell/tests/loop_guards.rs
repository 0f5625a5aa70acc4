//! Guards the loop applies before it asks the server anything.

use std::time::Duration;

use cell::client::ServerClient;
use cell::dobot::simulated::SimArmConfig;
use cell::dobot::{DriverTimeouts, Effector, MotionParams};
use cell::pick::{CellError, LoopConfig, Mode, PickLoop, Unverified};
use cell::robot::PickMotion;
use cell::simbin::SimBinConfig;

#[tokio::test]
async fn a_frame_of_another_size_than_the_calibration_stops_the_trial() {
    let frames = tempfile::tempdir().expect("tempdir");
    image::GrayImage::new(320, 240).save(frames.path().join("a.png")).expect("save");
    let camera = cell::camera::ReplayCamera::open(frames.path(), true).expect("replay");
    let motion = PickMotion {
        effector: Effector::Suction,
        motion: MotionParams::default(),
        home_on_start: false,
        motion_timeout: Duration::from_secs(5),
    };
    let arm = SimArmConfig { speedup: 100.0, ..SimArmConfig::default() };
    let sim =
        cell::simcell::build(SimBinConfig::default(), arm, motion, DriverTimeouts::default()).expect("cell");
    // Nothing listens here: the guard must fire before any request.
    let server = ServerClient::new("http://127.0.0.1:9", None, Duration::from_millis(200)).expect("client");
    let mut pick = PickLoop::new(
        LoopConfig::paper(Mode::Template),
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
