//! A simulated cell against a real server in process (the committed
//! models): it clears a bin of 25 nuts, and it rides out the server going
//! away and coming back mid-trial without losing records or picking on a
//! stale frame.
//!
//! Needs the ONNX Runtime library (`bash deploy/install-onnxruntime.sh`).

use std::sync::Arc;
use std::time::Duration;

use cell::client::ServerClient;
use cell::pick::{LoopConfig, Mode, PickLoop, Trial};
use cell::record::{read_jsonl, Recorder};
use cell::robot::PickMotion;
use cell::simbin::SimBinConfig;
use cell::status::{CellState, StatusBoard};
use dobot::simulated::SimArmConfig;
use dobot::{DriverTimeouts, Effector, MotionParams};
use e2e::TestServer;

fn motion() -> PickMotion {
    PickMotion {
        effector: Effector::Suction,
        motion: MotionParams::default(),
        home_on_start: true,
        motion_timeout: Duration::from_secs(30),
    }
}

fn bin(seed: u64) -> SimBinConfig {
    SimBinConfig { preset: "lighting".into(), seed, nuts: 25, ..SimBinConfig::default() }
}

const SPEEDUP: f64 = 100.0;

async fn trial(
    url: &str,
    seed: u64,
    config: LoopConfig,
    records: &std::path::Path,
    board: StatusBoard,
) -> (Trial, cell::simcell::SimCell) {
    let arm = SimArmConfig { speedup: SPEEDUP, ..SimArmConfig::default() };
    let sim =
        cell::simcell::build(bin(seed), arm, motion(), DriverTimeouts::default()).expect("simulated cell");
    let server = ServerClient::new(url, None, Duration::from_secs(20)).expect("client");
    let recorder = Recorder::create(records, "trial").expect("recorder");
    // The loop owns camera and arm; keep the bin and judge handles for the checks.
    let cell::simcell::SimCell { bin, camera, arm, faults, counters, calibration, judge } = sim;
    let mut pick = PickLoop::new(
        config,
        camera,
        arm,
        server,
        calibration.clone(),
        Box::new(judge.clone()),
        Some(recorder),
        board,
        "trial".into(),
    );
    let result = pick.run().await;
    let (camera, arm, _) = pick.into_parts();
    let camera = camera.expect("no capture thread failed");
    (result, cell::simcell::SimCell { bin, camera, arm, faults, counters, calibration, judge })
}

/// The loop's settings for these tests. Frames may wait a long time for
/// their answer: the tests run the server unoptimised, and a first template
/// search from the prior there takes longer than the 3 s a cell allows.
fn loop_config(mode: Mode) -> LoopConfig {
    let mut config = LoopConfig { robot_time_scale: SPEEDUP, ..LoopConfig::new(mode) };
    config.pick.seed = Some(7);
    config.pick.max_attempts = 60;
    config.pick.max_frame_age_ms = TEST_FRAME_AGE.as_millis() as u64;
    config
}

/// How old a frame may be before the tests' loops discard it.
const TEST_FRAME_AGE: Duration = Duration::from_secs(60);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_simulated_cell_clears_a_bin_of_25_nuts() {
    let server = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let records = tempfile::tempdir().expect("tempdir");
    let board = StatusBoard::default();
    let (t, sim) =
        trial(&server.url(), 1, loop_config(Mode::Template), records.path(), Arc::clone(&board)).await;
    let r = &t.report;
    assert!(t.error.is_none(), "{:?} {r:?}", t.error);
    println!("{}", serde_json::to_string_pretty(r).expect("json"));
    assert_eq!(sim.bin.lock().expect("bin").nuts_left(), 0, "{r:?}");
    assert_eq!(r.percent_cleared, Some(100.0));
    assert!(r.successes == 25 && r.attempts >= 25, "{r:?}");
    assert!(r.success_rate.expect("verified") >= 0.7, "{r:?}");
    assert!(r.picks_per_hour.expect("timed") > 50.0, "{r:?}");
    assert!(r.stopped.contains("below threshold"), "halted by the paper's rule: {}", r.stopped);
    let attempts = read_jsonl(&records.path().join("trial/attempts.jsonl")).expect("attempts");
    assert_eq!(attempts.len() as u64, r.attempts);
    for a in &attempts {
        for key in ["t_sense", "t_compute", "t_robot"] {
            assert!(a[key].as_f64().is_some_and(|v| v >= 0.0), "{key} in {a}");
        }
        assert!(a["latent"].as_array().is_some_and(|z| z.len() == 4), "{a}");
    }
    let frames = read_jsonl(&records.path().join("trial/frames.jsonl")).expect("frames");
    assert!(frames.len() as u64 >= r.attempts + 5, "every answered frame is recorded");
    for f in &frames {
        let image = records.path().join("trial").join(f["image"].as_str().expect("image path"));
        assert!(image.exists(), "{}", image.display());
    }
    let status = board.lock().expect("board").clone();
    assert_eq!((status.state, status.successes), (CellState::Halted, 25));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_loop_pauses_while_the_server_is_away_and_resumes_without_stale_picks() {
    let first = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let addr = first.addr;
    let records = tempfile::tempdir().expect("tempdir");
    let board = StatusBoard::default();
    let max_age = Duration::from_millis(800);
    let mut config = LoopConfig {
        backoff: cell::client::Backoff {
            initial: Duration::from_millis(50),
            max: Duration::from_millis(300),
        },
        ..loop_config(Mode::Template)
    };
    config.pick.max_frame_age_ms = max_age.as_millis() as u64;
    let url = first.url();
    let run = {
        let (board, path) = (Arc::clone(&board), records.path().to_path_buf());
        tokio::spawn(async move { trial(&url, 3, config, &path, board).await })
    };
    // Let it pick a few, then take the server away for two seconds.
    let attempts = || board.lock().map(|s| s.attempts).unwrap_or(0);
    while attempts() < 5 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    first.stop().await;
    let stopped_at = attempts();
    tokio::time::sleep(Duration::from_millis(2000)).await;
    let during = board.lock().expect("board").clone();
    assert_eq!(during.state, CellState::WaitingForServer, "{during:?}");
    assert!(!during.server_up && during.server_retries > 0);
    assert!(during.attempts <= stopped_at + 1, "no picks while the server is away: {during:?}");
    let second = TestServer::start(addr).await.expect("the same port again");
    let (t, sim) = run.await.expect("trial task");
    let r = &t.report;
    assert!(t.error.is_none(), "{:?} {r:?}", t.error);
    assert_eq!(sim.bin.lock().expect("bin").nuts_left(), 0, "resumed and cleared: {r:?}");
    assert!(r.stale_discarded >= 1, "the frame held through the outage was dropped: {r:?}");
    let attempts = read_jsonl(&records.path().join("trial/attempts.jsonl")).expect("attempts");
    assert_eq!(attempts.len() as u64, r.attempts, "no record lost");
    let mut seqs: Vec<u64> = attempts.iter().map(|a| a["frame_seq"].as_u64().expect("seq")).collect();
    for a in &attempts {
        let age = a["frame_age"].as_f64().expect("age");
        assert!(age <= max_age.as_secs_f64(), "picked on a frame {age:.3} s old: {a}");
    }
    let n = seqs.len();
    seqs.dedup();
    assert_eq!(seqs.len(), n, "never two picks on one frame");
    assert!(seqs.windows(2).all(|w| w[0] < w[1]));
    second.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hybrid_mode_picks_accepted_yolo_boxes() {
    let server = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let records = tempfile::tempdir().expect("tempdir");
    let mut config = loop_config(Mode::Hybrid);
    config.pick.max_attempts = 8;
    let (t, sim) = trial(&server.url(), 2, config, records.path(), StatusBoard::default()).await;
    let r = &t.report;
    assert!(t.error.is_none(), "{:?} {r:?}", t.error);
    assert_eq!(r.attempts, 8, "{r:?}");
    assert!(r.success_rate.expect("verified") >= 0.75, "{r:?}");
    assert_eq!(sim.bin.lock().expect("bin").nuts_left() as u64, 25 - r.successes);
    assert_eq!(r.template_updates, 0, "while YOLO proposes boxes, hybrid mode only refines them");
    server.stop().await;
}

/// Once no box can be picked (YOLO proposes none of the covered or tilted
/// nuts left, or they fail the seal check), hybrid mode searches the frame
/// with a template for sweep aims, and the sweeps free the rest: seed 1
/// stopped at 72 % cleared before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hybrid_mode_sweeps_where_a_template_finds_what_yolo_passes_over() {
    let server = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let records = tempfile::tempdir().expect("tempdir");
    let (t, sim) =
        trial(&server.url(), 1, loop_config(Mode::Hybrid), records.path(), StatusBoard::default()).await;
    let r = &t.report;
    assert!(t.error.is_none(), "{:?} {r:?}", t.error);
    assert!(r.sweeps > 0 && r.template_updates > 0, "aims came from template searches: {r:?}");
    assert_eq!(sim.bin.lock().expect("bin").nuts_left(), 0, "{r:?}");
    assert_eq!(r.percent_cleared, Some(100.0));
    assert!(r.success_rate.expect("verified") >= 0.75, "{r:?}");
    // The aims are never picked: every attempt was at an accepted YOLO box.
    let frames = read_jsonl(&records.path().join("trial/frames.jsonl")).expect("frames");
    for f in frames.iter().filter(|f| f["answer"]["updated"] == true) {
        assert_eq!(f["outcome"], "none_above_threshold", "a template-search frame was picked from: {f}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_arm_that_stops_answering_ends_the_trial_with_the_attempt_recorded() {
    let server = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let records = tempfile::tempdir().expect("tempdir");
    let arm = SimArmConfig { speedup: SPEEDUP, ..SimArmConfig::default() };
    let timeouts =
        DriverTimeouts { reply: Duration::from_millis(200), attempts: 2, poll: Duration::from_millis(5) };
    let sim = cell::simcell::build(bin(1), arm, motion(), timeouts).expect("simulated cell");
    let faults = Arc::clone(&sim.faults);
    let board = StatusBoard::default();
    let client = ServerClient::new(&server.url(), None, Duration::from_secs(20)).expect("client");
    let mut pick = PickLoop::new(
        loop_config(Mode::Template),
        sim.camera,
        sim.arm,
        client,
        sim.calibration,
        Box::new(sim.judge),
        Some(Recorder::create(records.path(), "trial").expect("recorder")),
        Arc::clone(&board),
        "trial".into(),
    );
    // Unplug the arm after the third pick.
    let unplug = {
        let board = Arc::clone(&board);
        tokio::spawn(async move {
            while board.lock().map(|s| s.attempts).unwrap_or(0) < 3 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            faults.silent.store(true, std::sync::atomic::Ordering::Relaxed);
        })
    };
    let t = pick.run().await;
    unplug.await.expect("unplug task");
    let e = t.error.expect("the trial stops");
    assert!(matches!(e, cell::pick::CellError::Robot(_)), "{e}");
    assert!(e.to_string().contains("did not answer"), "says what happened: {e}");
    let status = board.lock().expect("board").clone();
    assert_eq!(status.state, CellState::Failed);
    let attempts = read_jsonl(&records.path().join("trial/attempts.jsonl")).expect("attempts");
    assert_eq!(attempts.len() as u64, t.report.attempts, "the failed attempt is recorded too");
    assert_eq!(attempts.last().expect("some")["outcome"], "robot_error");
    assert!(records.path().join("trial/trial.json").exists(), "the report is written on failure");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replayed_camera_without_a_grasp_sensor_records_unverified_picks_until_it_runs_out() {
    let server = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let frames = tempfile::tempdir().expect("tempdir");
    let records = tempfile::tempdir().expect("tempdir");
    let mut scene = cell::simbin::SimBin::new(bin(4)).expect("bin");
    for i in 0..3 {
        scene.capture().save(frames.path().join(format!("frame{i}.png"))).expect("save");
    }
    let camera = cell::camera::ReplayCamera::open(frames.path(), false).expect("replay");
    // The simulated arm, but nothing tells the loop whether a pick worked.
    let arm = SimArmConfig { speedup: SPEEDUP, ..SimArmConfig::default() };
    let sim = cell::simcell::build(bin(4), arm, motion(), DriverTimeouts::default()).expect("cell");
    let client = ServerClient::new(&server.url(), None, Duration::from_secs(20)).expect("client");
    let mut pick = PickLoop::new(
        LoopConfig { camera_retries: 0, ..loop_config(Mode::Template) },
        camera,
        sim.arm,
        client,
        sim.calibration,
        Box::new(cell::pick::Unverified),
        Some(Recorder::create(records.path(), "trial").expect("recorder")),
        StatusBoard::default(),
        "trial".into(),
    );
    let t = pick.run().await;
    let e = t.error.expect("the replay runs out");
    assert!(matches!(e, cell::pick::CellError::Camera { .. }), "{e}");
    let r = &t.report;
    assert_eq!((r.attempts, r.unverified, r.successes), (3, 3, 0), "{r:?}");
    assert_eq!(r.success_rate, None, "no verified attempts, no rate");
    assert_eq!(r.percent_cleared, None);
    let frames = read_jsonl(&records.path().join("trial/frames.jsonl")).expect("frames");
    assert!(frames.iter().all(|f| f["reviewed"] == false && f["outcome"] == "unverified"));
    let label = std::fs::read_to_string(records.path().join("trial/labels/000001.txt")).expect("labels");
    assert!(label.lines().count() >= 1, "pseudo-labels of accepted detections: {label:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_runs_trials_back_to_back_on_fresh_piles() {
    let server = TestServer::start("127.0.0.1:0".parse().expect("addr")).await.expect("server");
    let records = tempfile::tempdir().expect("tempdir");
    let mut config = cell::config::CellConfig::default();
    config.server.url = server.url();
    config.status.addr = None;
    config.record.dir = Some(records.path().to_path_buf());
    config.pick.max_attempts = 2;
    config.pick.max_frame_age_ms = TEST_FRAME_AGE.as_millis() as u64;
    config.sim.speedup = SPEEDUP;
    config.sim.bin.seed = 11;
    config.run.trials = 2;
    config.run.pause_s = 0;
    let mut seen = Vec::new();
    let trials = cell::daemon::run_trials(&config, StatusBoard::default(), Default::default(), |i, t| {
        seen.push((i, t.report.trial.clone()))
    })
    .await
    .expect("trials");
    assert_eq!(trials.len(), 2);
    assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), [0, 1]);
    assert!(trials.iter().all(|t| t.error.is_none() && t.report.attempts >= 1), "{:?}", trials[0].report);
    assert_ne!(seen[0].1, seen[1].1, "each trial has its own id and record folder");
    // Trial i sees the pile of seed 11 + i: the first frames differ.
    let first_frame =
        |trial: &str| std::fs::read(records.path().join(trial).join("images/000001.png")).expect("frame");
    let (a, b) = (first_frame(&seen[0].1), first_frame(&seen[1].1));
    assert_ne!(a, b, "a fresh pile for the second trial");
    let expected = cell::simbin::SimBin::new(SimBinConfig { seed: 12, ..config.sim.bin.clone() })
        .expect("bin")
        .capture();
    let recorded = image::load_from_memory(&b).expect("png").to_luma8();
    assert_eq!(recorded, expected, "the second trial's first frame is seed 12's pile");
    server.stop().await;
}
