//! A simulated cell against a real server in process (the committed
//! models): it clears a bin of 25 nuts, and it rides out the server going
//! away and coming back mid-trial without losing records or picking on a
//! stale frame.
//!
//! Needs the ONNX Runtime library (`bash deploy/install-onnxruntime.sh`).

use std::sync::Arc;
use std::time::Duration;

use cell::client::ServerClient;
use cell::dobot::simulated::SimArmConfig;
use cell::dobot::{DriverTimeouts, Effector, MotionParams};
use cell::pick::{LoopConfig, Mode, PickLoop, Trial};
use cell::record::{read_jsonl, Recorder};
use cell::robot::PickMotion;
use cell::simbin::SimBinConfig;
use cell::status::{CellState, StatusBoard};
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
    let (camera, arm) = pick.into_parts();
    (result, cell::simcell::SimCell { bin, camera, arm, faults, counters, calibration, judge })
}

fn loop_config(mode: Mode) -> LoopConfig {
    LoopConfig { robot_time_scale: SPEEDUP, seed: Some(7), max_attempts: 60, ..LoopConfig::paper(mode) }
}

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
    let config = LoopConfig {
        max_frame_age: max_age,
        backoff: cell::client::Backoff {
            initial: Duration::from_millis(50),
            max: Duration::from_millis(300),
        },
        ..loop_config(Mode::Template)
    };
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
