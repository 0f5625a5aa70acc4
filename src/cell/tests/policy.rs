//! The pick loop's policy, tested without a server or models: a
//! [`ScriptedDetector`] answers each request from a list, a fake arm keeps
//! the targets it was sent, and a scripted judge says how each pick went.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cell::calibration::{Calibration, MapKind, PointPair};
use cell::camera::{Camera, CameraError};
use cell::client::{Backoff, ClientError};
use cell::detector::{Asked, Scripted, ScriptedDetector};
use cell::pick::{BoxOrder, LoopConfig, Mode, PickJudge, PickLoop, PickSettings, Trial};
use cell::robot::Robot;
use cell::status::StatusBoard;
use dobot::RobotError;
use image::GrayImage;

/// A camera that always sees the same blank 640×480 workspace.
struct Blank;

impl Camera for Blank {
    fn capture(&mut self) -> Result<GrayImage, CameraError> {
        Ok(GrayImage::new(640, 480))
    }
    fn describe(&self) -> String {
        "blank".into()
    }
}

/// A camera that always sees the same textured 640×480 workspace (a
/// floor whose patches a sweep leaves as they were).
struct Textured;

impl Camera for Textured {
    fn capture(&mut self) -> Result<GrayImage, CameraError> {
        Ok(GrayImage::from_fn(640, 480, |x, y| image::Luma([((x * 7 + y * 13 + x * y) % 251) as u8])))
    }
    fn describe(&self) -> String {
        "textured".into()
    }
}

/// What the fake arm was asked to do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    Pick([f64; 3]),
    Sweep([f64; 3], [f64; 3]),
}

/// An arm that does what it is told at once and keeps a log of it.
#[derive(Clone, Default)]
struct LoggingArm(Arc<Mutex<Vec<Motion>>>);

impl LoggingArm {
    fn log(&self) -> Vec<Motion> {
        self.0.lock().expect("log").clone()
    }
    fn picks(&self) -> Vec<[f64; 3]> {
        self.log().into_iter().filter_map(|m| if let Motion::Pick(t) = m { Some(t) } else { None }).collect()
    }
    /// The midpoint of each sweep stroke, robot mm.
    fn sweep_midpoints(&self) -> Vec<[f64; 2]> {
        let mid = |f: [f64; 3], t: [f64; 3]| [(f[0] + t[0]) / 2.0, (f[1] + t[1]) / 2.0];
        self.log()
            .into_iter()
            .filter_map(|m| if let Motion::Sweep(f, t) = m { Some(mid(f, t)) } else { None })
            .collect()
    }
}

impl Robot for LoggingArm {
    async fn prepare(&mut self) -> Result<(), RobotError> {
        Ok(())
    }
    async fn pick_and_place(&mut self, pick: [f64; 3], _place: [f64; 4]) -> Result<(), RobotError> {
        self.0.lock().expect("log").push(Motion::Pick(pick));
        Ok(())
    }
    async fn sweep(&mut self, from: [f64; 3], to: [f64; 3]) -> Result<(), RobotError> {
        self.0.lock().expect("log").push(Motion::Sweep(from, to));
        Ok(())
    }
    async fn stop(&mut self) -> Result<(), RobotError> {
        Ok(())
    }
    async fn clear_alarms(&mut self) -> Result<Vec<u16>, RobotError> {
        Ok(Vec::new())
    }
}

/// A judge that reads outcomes off a list (success once it runs out).
struct Outcomes(Vec<bool>);

impl PickJudge for Outcomes {
    fn outcome(&mut self) -> Option<(bool, String)> {
        let ok = if self.0.is_empty() { true } else { self.0.remove(0) };
        Some((ok, if ok { "in the container" } else { "dropped" }.into()))
    }
    fn cleared(&self) -> Option<(usize, usize)> {
        None
    }
}

/// Pixel (u, v) → robot (150 + v/4, −80 + u/4) mm over the whole 640×480 image.
fn calibration() -> Calibration {
    let pair = |u: f64, v: f64| PointPair { pixel: [u, v], robot_mm: [150.0 + v / 4.0, -80.0 + u / 4.0] };
    let pairs = [pair(0.0, 0.0), pair(640.0, 0.0), pair(640.0, 480.0), pair(0.0, 480.0), pair(320.0, 240.0)];
    Calibration::fit(MapKind::Affine, &pairs, [640, 480], None, None, [-100.0, 100.0]).expect("calibration")
}

/// Distance between two robot points, mm.
fn distance(p: [f64; 2], q: [f64; 2]) -> f64 {
    (p[0] - q[0]).hypot(p[1] - q[1])
}

fn robot_xy(pixel: [f32; 2]) -> [f64; 2] {
    calibration().pixel_to_robot([f64::from(pixel[0]), f64::from(pixel[1])])
}

fn peak(center: [f32; 2], score: f32, seal: f32) -> api::MatchPeak {
    let [x, y] = center;
    api::MatchPeak { bbox: [x - 32.0, y - 32.0, x + 32.0, y + 32.0], center, score, seal_score: Some(seal) }
}

fn template(peaks: &[api::MatchPeak]) -> Scripted {
    let best_score = peaks.iter().map(|p| p.score).fold(0.0, f32::max);
    Scripted::Template(Ok(api::TemplateResponse {
        latent: [0.1, 0.2, 0.3, 0.4],
        best_score,
        detections: peaks.to_vec(),
        ..Default::default()
    }))
}

fn matched(peaks: &[api::MatchPeak]) -> Scripted {
    let best_score = peaks.iter().map(|p| p.score).fold(0.0, f32::max);
    Scripted::Match(Ok(api::MatchResponse { best_score, detections: peaks.to_vec(), ..Default::default() }))
}

/// Template-mode settings with our additions off unless a test turns them on.
fn template_loop() -> LoopConfig {
    let mut config = LoopConfig {
        backoff: Backoff { initial: Duration::from_millis(1), max: Duration::from_millis(2) },
        ..LoopConfig::new(Mode::Template).paper_loop()
    };
    config.pick.max_attempts = 20;
    config.pick.max_frame_age_ms = 60_000;
    config
}

/// [`template_loop`] with the policy changed by `change`.
fn policy(change: impl FnOnce(&mut PickSettings)) -> LoopConfig {
    let mut config = template_loop();
    change(&mut config.pick);
    config
}

struct Run {
    trial: Trial,
    arm: LoggingArm,
    detector: ScriptedDetector,
}

async fn run(config: LoopConfig, script: Vec<Scripted>, outcomes: Vec<bool>, board: StatusBoard) -> Run {
    run_seeing(Blank, config, script, outcomes, board).await
}

/// [`run`] with frames from `camera`.
async fn run_seeing(
    camera: impl Camera,
    config: LoopConfig,
    script: Vec<Scripted>,
    outcomes: Vec<bool>,
    board: StatusBoard,
) -> Run {
    run_calibrated(camera, config, script, outcomes, board, calibration()).await
}

/// [`run_seeing`] with the hand-eye `calibration`.
async fn run_calibrated(
    camera: impl Camera,
    config: LoopConfig,
    script: Vec<Scripted>,
    outcomes: Vec<bool>,
    board: StatusBoard,
    calibration: Calibration,
) -> Run {
    let arm = LoggingArm::default();
    let mut pick = PickLoop::new(
        config,
        camera,
        arm.clone(),
        ScriptedDetector::new(script),
        calibration,
        Box::new(Outcomes(outcomes)),
        None,
        board,
        "t".into(),
    );
    let trial = pick.run().await;
    let (_, _, detector) = pick.into_parts();
    Run { trial, arm, detector }
}

#[tokio::test]
async fn with_no_seed_set_each_frame_is_searched_with_a_seed_of_its_own() {
    // The same weak frame five times: each frame's template search must not
    // be the last one again, or a cell before a pile that does not change
    // repeats a search whose best fit it cannot pick.
    let weak = [peak([100.0, 100.0], 0.5, 0.99)];
    let script = || {
        let mut s = vec![template(&weak)];
        for _ in 1..5 {
            s.extend([matched(&weak), template(&weak)]);
        }
        s
    };
    let unset = template_loop();
    assert_eq!(unset.pick.seed, None);
    let seeds = |asked: &[Asked]| -> Vec<Option<u64>> {
        asked
            .iter()
            .filter_map(|a| if let Asked::Template(t) = a { Some(t.frame.seed) } else { None })
            .collect()
    };
    let r = run(unset, script(), vec![], Default::default()).await;
    let searched = seeds(&r.detector.asked);
    assert_eq!(searched.len(), 5, "{searched:?}");
    let distinct: std::collections::BTreeSet<_> = searched.iter().collect();
    assert_eq!(distinct.len(), 5, "one seed per frame: {searched:?}");
    assert!(searched.iter().all(Option::is_some), "{searched:?}");
    // A set seed reproduces: the same run asks with the same seeds.
    let seeded = policy(|p| p.seed = Some(7));
    let first = seeds(&run(seeded.clone(), script(), vec![], Default::default()).await.detector.asked);
    let again = seeds(&run(seeded, script(), vec![], Default::default()).await.detector.asked);
    assert_eq!(first, again);
    assert_ne!(first, searched, "the seed is part of each frame's");
}

#[tokio::test]
async fn the_loop_halts_after_five_frames_in_a_row_below_threshold() {
    let weak = [peak([100.0, 100.0], 0.5, 0.99)];
    // Frame 1 searches for a template; each later one matches it, finds
    // nothing to pick, and updates it on the same frame.
    let mut script = vec![template(&weak)];
    for _ in 1..5 {
        script.extend([matched(&weak), template(&weak)]);
    }
    let r = run(template_loop(), script, vec![], Default::default()).await;
    assert!(r.trial.error.is_none(), "{:?}", r.trial.error);
    assert_eq!(r.trial.report.stopped, "5 frames in a row below threshold");
    assert_eq!((r.trial.report.frames, r.trial.report.attempts), (5, 0));
    assert_eq!(r.detector.left(), 0, "every scripted answer was asked for");
    assert!(r.arm.log().is_empty(), "nothing picked, nothing swept (the paper's loop)");
    // A match carries the template the last search found.
    let Asked::Match(m) = &r.detector.asked[1] else { panic!("{:?}", r.detector.asked[1]) };
    assert_eq!(m.latent, Some([0.1, 0.2, 0.3, 0.4]));
}

#[tokio::test]
async fn a_failed_spot_is_passed_over_for_the_next_candidate() {
    let (a, b) = ([100.0, 100.0], [400.0, 300.0]);
    let both = [peak(a, 0.9, 0.99), peak(b, 0.8, 0.99)];
    let config = policy(|p| (p.avoid_repeat_frames, p.max_attempts) = (3, 2));
    let script = vec![template(&both), matched(&both)];
    let r = run(config, script, vec![false, true], Default::default()).await;
    let picks = r.arm.picks();
    assert_eq!(picks.len(), 2);
    assert_eq!([picks[0][0], picks[0][1]], robot_xy(a), "the best first");
    assert_eq!([picks[1][0], picks[1][1]], robot_xy(b), "then the next, passing over the failed spot");
    assert_eq!((r.trial.report.successes, r.trial.report.stopped.as_str()), (1, "attempt limit 2"));
}

#[tokio::test]
async fn with_search_after_passed_over_a_frame_whose_only_match_was_passed_over_is_followed_by_a_new_search()
{
    // The first template finds only A, whose pick fails; the next frame's
    // match finds A again, passed over as a spot that just failed.
    let (a, b) = ([100.0, 100.0], [400.0, 300.0]);
    let kinds = |r: &Run| -> Vec<&'static str> {
        let kind = |a: &Asked| match a {
            Asked::Template(_) => "template",
            Asked::Match(_) => "match",
            Asked::Refine(_) => "refine",
        };
        r.detector.asked.iter().map(kind).collect()
    };
    let config =
        |on| policy(|p| (p.avoid_repeat_frames, p.max_attempts, p.search_after_passed_over) = (3, 2, on));
    // On: the third frame searches anew (its template finds B) instead of
    // matching the template that only finds A.
    let script = vec![
        template(&[peak(a, 0.9, 0.99)]),
        matched(&[peak(a, 0.9, 0.99)]),
        template(&[peak(b, 0.8, 0.99)]),
    ];
    let r = run(config(true), script, vec![false, true], Default::default()).await;
    assert_eq!(kinds(&r), ["template", "match", "template"]);
    let picks = r.arm.picks();
    assert_eq!(picks.len(), 2, "{:?}", r.trial.report);
    assert_eq!([picks[1][0], picks[1][1]], robot_xy(b));
    assert_eq!((r.trial.report.template_updates, r.detector.left()), (2, 0));
    // Off (the default): the third frame matches the same template again.
    assert!(!LoopConfig::new(Mode::Template).pick.search_after_passed_over);
    let script = vec![
        template(&[peak(a, 0.9, 0.99)]),
        matched(&[peak(a, 0.9, 0.99)]),
        matched(&[peak(a, 0.9, 0.99), peak(b, 0.8, 0.99)]),
    ];
    let r = run(config(false), script, vec![false, true], Default::default()).await;
    assert_eq!(kinds(&r), ["template", "match", "match"]);
    assert_eq!(r.arm.picks().len(), 2);
}

#[tokio::test]
async fn a_spot_that_keeps_failing_waits_for_a_sweep_and_then_gets_another_chance() {
    let a = [320.0, 240.0];
    let only = [peak(a, 0.9, 0.99)];
    let config = policy(|p| (p.stuck_after, p.sweep_after, p.max_sweeps, p.max_attempts) = (2, 1, 1, 3));
    // Two failed picks at the spot; on the third frame it is stuck, so the
    // frame counts as below threshold and is swept; the fourth frame picks
    // it again.
    let script = vec![template(&only), matched(&only), matched(&only), matched(&only)];
    let r = run(config, script, vec![false, false, true], Default::default()).await;
    let log = r.arm.log();
    assert!(
        matches!(log.as_slice(), [Motion::Pick(_), Motion::Pick(_), Motion::Sweep(..), Motion::Pick(_)]),
        "{log:?}"
    );
    assert_eq!((r.trial.report.sweeps, r.trial.report.attempts, r.trial.report.successes), (1, 3, 1));
    assert_eq!(r.detector.left(), 0);
}

#[tokio::test]
async fn with_the_cells_default_a_stuck_spot_that_a_sweep_leaves_as_it_was_is_not_tried_again() {
    // The bin of the test above with the cell's default for
    // `stuck_until_changed` (on since 2026-12-24): the sweep goes through
    // the stuck spot, but the next frame shows the same pixels there (an
    // empty patch of floor that only looks like a nut), so the spot stays
    // stuck and the trial stops instead of trying it after every sweep.
    let default = LoopConfig::new(Mode::Template).pick.stuck_until_changed;
    assert!(default, "on by default");
    let a = [320.0, 240.0];
    let only = [peak(a, 0.9, 0.99)];
    let config = policy(|p| {
        (p.stuck_after, p.sweep_after, p.max_sweeps, p.max_attempts, p.halt_after) = (2, 1, 1, 3, 2);
        p.stuck_until_changed = default;
    });
    let script = vec![template(&only), matched(&only), matched(&only), matched(&only), matched(&only)];
    let r = run_seeing(Textured, config, script, vec![false, false], Default::default()).await;
    let log = r.arm.log();
    assert!(matches!(log.as_slice(), [Motion::Pick(_), Motion::Pick(_), Motion::Sweep(..)]), "{log:?}");
    assert_eq!((r.trial.report.attempts, r.trial.report.successes), (2, 0));
}

#[tokio::test]
async fn with_the_cells_default_a_sweep_aim_left_as_it_was_is_passed_over_and_the_workspace_stirred() {
    // A weak match on a textured floor that no sweep moves (the fifth
    // held-out family's spangle, which the template matches): with
    // `stir_unmoved` (on by default since 2026-12-24) the first sweep goes
    // through it, the next frame shows it as it was, and the next sweeps
    // go where the trial has not swept; off, every sweep goes through it.
    let default = LoopConfig::new(Mode::Template).pick.stir_unmoved;
    assert!(default, "on by default");
    let a = [320.0, 240.0];
    let weak = [peak(a, 0.5, 0.99)];
    let midpoints = |stir: bool| async move {
        let config = policy(|p| {
            (p.sweep_after, p.max_sweeps, p.halt_after, p.stir_unmoved) = (1, 3, 2, stir);
        });
        let mut script = vec![template(&weak)];
        for _ in 0..6 {
            script.extend([matched(&weak), template(&weak)]);
        }
        let r = run_seeing(Textured, config, script, vec![], Default::default()).await;
        assert_eq!(r.trial.report.stopped, "2 frames in a row below threshold", "{:?}", r.arm.log());
        let sweeps = r.arm.sweep_midpoints();
        assert_eq!(sweeps.len(), 3, "{:?}", r.arm.log());
        sweeps
    };
    let aim = robot_xy(a);
    let stirred = midpoints(true).await;
    assert!(distance(stirred[0], aim) < 1e-6, "the first sweep through the match: {stirred:?}");
    for (k, m) in stirred.iter().enumerate().skip(1) {
        assert!(distance(*m, aim) > 40.0, "sweep {k} is not aimed at the unmoved match again: {stirred:?}");
    }
    assert!(distance(stirred[1], stirred[2]) > 40.0, "nor where the last stir went: {stirred:?}");
    for m in midpoints(false).await {
        assert!(distance(m, aim) < 1e-6, "off: every sweep through the match: {m:?}");
    }
}

#[tokio::test]
async fn once_no_sweep_is_left_the_template_searches_reach_past_the_frames_edges() {
    // A flat nut 20 px from the frame's corner: no window inside the frame
    // reaches it, so while a sweep is left the searches keep inside and
    // find only a weak match; once the last sweep is spent, with
    // `past_edge_px_after_sweeps`, the match and the search reach 24 px
    // past the edges (where the script has them find the corner nut).
    let (weak_at, corner) = ([320.0, 240.0], [620.0, 20.0]);
    let weak = [peak(weak_at, 0.5, 0.99)];
    let found = [peak(corner, 0.85, 0.99), peak(weak_at, 0.5, 0.99)];
    let asked_edges = |after: u32| async move {
        let config = policy(|p| {
            (p.sweep_after, p.max_sweeps, p.halt_after, p.max_attempts) = (1, 1, 2, 1);
            p.past_edge_px_after_sweeps = after;
        });
        let script = vec![template(&weak), matched(&weak), template(&found)];
        let r = run(config, script, vec![], Default::default()).await;
        assert!(r.trial.error.is_none(), "{:?}", r.trial.error);
        assert_eq!(r.arm.sweep_midpoints().len(), 1, "{:?}", r.arm.log());
        let picks: Vec<[f64; 2]> = r.arm.picks().iter().map(|t| [t[0], t[1]]).collect();
        assert_eq!(picks, vec![robot_xy(corner)]);
        let edges: Vec<(&str, Option<u32>)> = r
            .detector
            .asked
            .iter()
            .map(|a| match a {
                Asked::Template(t) => ("template", t.past_edge_px),
                Asked::Match(m) => ("match", m.past_edge_px),
                Asked::Refine(_) => ("refine", None),
            })
            .collect();
        edges
    };
    assert_eq!(
        asked_edges(24).await,
        vec![("template", Some(0)), ("match", Some(24)), ("template", Some(24))],
        "inside while the sweep is left, past the edges after it"
    );
    assert_eq!(
        asked_edges(0).await,
        vec![("template", Some(0)), ("match", Some(0)), ("template", Some(0))],
        "off: inside throughout"
    );
}

#[tokio::test]
async fn after_two_sweeps_in_a_row_that_moved_nothing_a_new_weak_match_is_not_trusted_and_the_sweep_stirs() {
    // Each frame shows one new weak match on a floor no sweep moves (a
    // template search whose peaks wander over the floor): the first two
    // sweeps go through their matches, the third stirs instead.
    let (a, b, c) = ([320.0, 240.0], [160.0, 120.0], [560.0, 100.0]);
    let config = policy(|p| (p.sweep_after, p.max_sweeps, p.halt_after, p.stir_unmoved) = (1, 3, 2, true));
    let mut script = vec![template(&[peak(a, 0.5, 0.99)])];
    for at in [b, c, c, c] {
        let weak = [peak(at, 0.5, 0.99)];
        script.extend([matched(&weak), template(&weak)]);
    }
    let r = run_seeing(Textured, config, script, vec![], Default::default()).await;
    let sweeps = r.arm.sweep_midpoints();
    assert_eq!(sweeps.len(), 3, "{:?}", r.arm.log());
    assert!(distance(sweeps[0], robot_xy(a)) < 1e-6, "{sweeps:?}");
    assert!(distance(sweeps[1], robot_xy(b)) < 1e-6, "one unmoved aim is still trusted: {sweeps:?}");
    assert!(distance(sweeps[2], robot_xy(c)) > 40.0, "two in a row are not: {sweeps:?}");
}

#[tokio::test]
async fn in_template_mode_after_sweeps_that_moved_nothing_a_match_over_the_threshold_that_the_seal_refused_is_still_swept(
) {
    // Two weak floor matches leave their sweeps unmoved; the next frame
    // shows a match at 0.75, over the 0.68 threshold, whose seal the floor
    // refuses (a covered or tilted nut): a part, not floor, so the sweep
    // goes through it; the same frame with a 0.6 match there stirs.
    let (a, b, nut) = ([320.0, 240.0], [160.0, 120.0], [560.0, 100.0]);
    let third_sweep = |score: f32| async move {
        let config = policy(|p| {
            (p.sweep_after, p.max_sweeps, p.halt_after, p.stir_unmoved) = (1, 3, 2, true);
            p.min_seal_score = 0.95;
        });
        let mut script = vec![template(&[peak(a, 0.5, 0.99)])];
        for found in [peak(b, 0.5, 0.99), peak(nut, score, 0.6), peak(b, 0.5, 0.99), peak(b, 0.5, 0.99)] {
            script.extend([matched(&[found]), template(&[found])]);
        }
        let r = run_seeing(Textured, config, script, vec![], Default::default()).await;
        assert_eq!(r.trial.report.stopped, "2 frames in a row below threshold", "{:?}", r.arm.log());
        assert!(r.arm.picks().is_empty(), "{:?}", r.arm.log());
        let sweeps = r.arm.sweep_midpoints();
        assert_eq!(sweeps.len(), 3, "{:?}", r.arm.log());
        sweeps[2]
    };
    let over = third_sweep(0.75).await;
    assert!(distance(over, robot_xy(nut)) < 1e-6, "through the refused nut: {over:?}");
    let weak = third_sweep(0.6).await;
    assert!(distance(weak, robot_xy(nut)) > 40.0, "a weak match there is not trusted: {weak:?}");
}

#[tokio::test]
async fn with_stuck_until_changed_a_stuck_spot_stays_stuck_after_a_sweep_out_of_its_reach() {
    // Two failed picks make the spot stuck; the frame after shows only a
    // weak match 140 mm away, and the sweep through it (a 40 mm stroke)
    // leaves the stuck part as it was, so it is not tried again.
    let (far, stuck) = ([80.0, 60.0], [520.0, 400.0]);
    let both = [peak(stuck, 0.9, 0.99), peak(far, 0.5, 0.99)];
    let config = policy(|p| {
        (p.stuck_after, p.sweep_after, p.max_sweeps, p.max_attempts, p.halt_after) = (2, 1, 1, 3, 2);
        p.stuck_until_changed = true;
    });
    let weak = [peak(far, 0.5, 0.99)];
    // (A frame whose best is under threshold asks for a new template too.)
    let script = vec![
        template(&both),
        matched(&both),
        matched(&weak),
        template(&weak),
        matched(&both),
        matched(&both),
    ];
    let r = run(config, script, vec![false, false, true], Default::default()).await;
    let log = r.arm.log();
    let [Motion::Pick(_), Motion::Pick(_), Motion::Sweep(from, to)] = log.as_slice() else {
        panic!("{log:?}")
    };
    let (mid, aim) = ([(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0], robot_xy(far));
    assert!((mid[0] - aim[0]).hypot(mid[1] - aim[1]) < 1e-6, "through the weak match: {mid:?}");
    let report = &r.trial.report;
    assert_eq!((report.attempts, report.stopped.as_str()), (2, "2 frames in a row below threshold"));
}

#[tokio::test]
async fn a_candidate_whose_seal_fails_is_passed_over_and_the_floor_falls_once_sweeps_run_out() {
    let (covered, free) = ([100.0, 100.0], [400.0, 300.0]);
    let both = [peak(covered, 0.95, 0.80), peak(free, 0.85, 0.97)];
    let config = policy(|p| {
        (p.min_seal_score, p.calibrate_seal) = (0.95, false);
        (p.max_sweeps, p.sweep_after, p.max_attempts) = (1, 100, 1);
    });
    let r = run(config.clone(), vec![template(&both)], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy(free), "the covered nut's seal is below 0.95");
    // With no sweep left the check is off, and the best score wins.
    let r = run(
        LoopConfig { pick: PickSettings { max_sweeps: 0, ..config.pick }, ..config },
        vec![template(&both)],
        vec![],
        Default::default(),
    )
    .await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy(covered));
}

#[tokio::test]
async fn with_min_seal_after_sweeps_a_spent_loop_still_passes_over_a_match_that_is_not_a_nut() {
    // No sweep left: the bare floor's texture matches the whole window at
    // 0.76 but its seal disk at 0.16; a nut lit oddly seals at 0.8.
    let (floor, odd) = ([100.0, 100.0], [400.0, 300.0]);
    let frame = [peak(floor, 0.76, 0.16), peak(odd, 0.72, 0.8)];
    let spent = |after: f32| {
        policy(|p| {
            (p.min_seal_score, p.calibrate_seal, p.min_seal_after_sweeps) = (0.95, false, after);
            (p.max_sweeps, p.max_attempts) = (0, 1);
        })
    };
    let r = run(spent(0.0), vec![template(&frame)], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy(floor), "no floor: the best score wins");
    let r = run(spent(0.5), vec![template(&frame)], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy(odd), "the floor's match is passed over, the nut still tried");
    let only_floor = [peak(floor, 0.76, 0.16)];
    let config = LoopConfig { pick: PickSettings { halt_after: 1, ..spent(0.5).pick }, ..spent(0.5) };
    let r = run(config, vec![template(&only_floor)], vec![], Default::default()).await;
    assert!(r.arm.picks().is_empty(), "an empty bin is not picked");
}

#[tokio::test]
async fn once_sweeps_run_out_a_calibrated_floor_under_min_seal_after_sweeps_is_kept_not_raised() {
    // A camera on which free nuts seal at 0.45: the calibrated floor is the
    // lowest one (0.3). The cap of 0.5 once sweeps are spent must not lift
    // it over the nut the calibration just accepted.
    let nut = [peak([400.0, 300.0], 0.8, 0.45)];
    let spent = policy(|p| {
        (p.min_seal_score, p.calibrate_seal, p.min_seal_after_sweeps) = (0.95, true, 0.5);
        (p.max_sweeps, p.max_attempts) = (0, 1);
    });
    let r = run(spent, vec![template(&nut)], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy([400.0, 300.0]));
}

#[tokio::test]
async fn a_first_frame_whose_best_seal_is_a_distractors_does_not_set_the_calibrated_floor() {
    // The first frame's search fitted a washer (match 0.76, seal 0.24): no
    // free nut in it to measure. The next frames show a covered nut that
    // matches best (0.95, seal 0.6) and a free one (0.90, seal 0.97).
    let (washer, covered, free) = ([100.0, 100.0], [300.0, 200.0], [500.0, 300.0]);
    let mut script = vec![template(&[peak(washer, 0.76, 0.24)])];
    script.extend((0..4).map(|_| matched(&[peak(covered, 0.95, 0.6), peak(free, 0.9, 0.97)])));
    let config = policy(|p| {
        (p.min_seal_score, p.calibrate_seal) = (0.95, true);
        (p.max_sweeps, p.sweep_after, p.max_attempts) = (20, 100, 1);
    });
    let r = run(config, script, vec![], Default::default()).await;
    assert!(r.trial.error.is_none(), "{:?}", r.trial.error);
    let picks = r.arm.picks();
    assert_eq!(picks.len(), 1, "{:?}", r.arm.log());
    assert_eq!(
        [picks[0][0], picks[0][1]],
        robot_xy(free),
        "the covered nut's 0.6 is under the free nut's floor"
    );
    let reference = r.trial.report.seal_reference.expect("a reference from the free nut's frame");
    assert!((reference - 0.97).abs() < 1e-6, "{reference}");
}

#[tokio::test]
async fn with_wait_below_reference_share_a_weak_match_waits_for_a_sweep_while_one_is_left() {
    // The first frame's best nut matches at 0.99, the reference; then only
    // a weak match at 0.75 is left, over the 0.68 threshold but under
    // 0.82 of the reference.
    let (strong, weak) = ([200.0, 200.0], [400.0, 300.0]);
    let script = || {
        let mut s = vec![template(&[peak(strong, 0.99, 0.99), peak(weak, 0.75, 0.99)])];
        // Over the threshold, so no template update is asked for.
        s.extend((0..6).map(|_| matched(&[peak(weak, 0.75, 0.99)])));
        s
    };
    let config = |share: f32, sweeps: u32| {
        policy(|p| {
            (p.wait_below_reference_share, p.max_sweeps, p.sweep_after) = (share, sweeps, 2);
            p.max_attempts = 2;
        })
    };
    let motions = |log: Vec<Motion>| -> Vec<&'static str> {
        log.iter().map(|m| if matches!(m, Motion::Pick(_)) { "pick" } else { "sweep" }).collect()
    };
    // A sweep left: the weak match waits, the pile is swept, then (the one
    // sweep spent) it is picked.
    let r = run(config(0.82, 1), script(), vec![], Default::default()).await;
    assert_eq!(motions(r.arm.log()), ["pick", "sweep", "pick"], "{:?}", r.trial.report);
    let pick = r.arm.picks()[1];
    assert_eq!([pick[0], pick[1]], robot_xy(weak));
    // Off, or with no sweep to wait for: picked at once.
    for (share, sweeps) in [(0.0, 1), (0.82, 0)] {
        let r = run(config(share, sweeps), script(), vec![], Default::default()).await;
        assert_eq!(motions(r.arm.log()), ["pick", "pick"], "share {share}, {sweeps} sweeps");
    }
    // A weak match over the share is not held back.
    let r = run(config(0.7, 1), script(), vec![], Default::default()).await;
    assert_eq!(motions(r.arm.log()), ["pick", "pick"]);
}

#[tokio::test]
async fn sweeps_aim_at_weak_matches_and_the_halt_rule_counts_afresh_after_each() {
    let weak = [peak([320.0, 240.0], 0.5, 0.99)];
    let config = policy(|p| (p.sweep_after, p.max_sweeps, p.halt_after) = (2, 1, 3));
    // 2 frames below → sweep → 3 more below → halt: 5 frames.
    let mut script = vec![template(&weak)];
    for _ in 1..5 {
        script.extend([matched(&weak), template(&weak)]);
    }
    let r = run(config, script, vec![], Default::default()).await;
    assert_eq!(r.trial.report.stopped, "3 frames in a row below threshold");
    assert_eq!((r.trial.report.frames, r.trial.report.sweeps), (5, 1));
    assert_one_sweep_through(&r.arm, [320.0, 240.0]);
    let Asked::Match(m) = &r.detector.asked[1] else { panic!() };
    assert_eq!(m.threshold, Some(0.3), "weak peaks are asked for to aim sweeps");
}

#[tokio::test]
async fn a_sweep_aim_no_stroke_reaches_passes_its_turn_to_the_next_aim() {
    // The workspace ends 100 px in from the frame's left edge (robot
    // y = -55 mm), and the strongest weak match lies outside it.
    let pair = |u: f64, v: f64| PointPair { pixel: [u, v], robot_mm: [150.0 + v / 4.0, -80.0 + u / 4.0] };
    let pairs = [pair(0.0, 0.0), pair(640.0, 0.0), pair(640.0, 480.0), pair(0.0, 480.0), pair(320.0, 240.0)];
    let workspace = vec![[150.0, -55.0], [270.0, -55.0], [270.0, 80.0], [150.0, 80.0]];
    let narrow =
        Calibration::fit(MapKind::Affine, &pairs, [640, 480], None, Some(workspace), [-100.0, 100.0])
            .expect("calibration");
    let (outside, inside) = ([40.0, 240.0], [400.0, 240.0]);
    assert!(narrow.check(robot_xy(outside)[0], robot_xy(outside)[1], template_loop().pick_z_mm).is_err());
    let weak = [peak(outside, 0.6, 0.99), peak(inside, 0.5, 0.99)];
    for stir in [false, true] {
        let config =
            policy(|p| (p.sweep_after, p.max_sweeps, p.halt_after, p.stir_unmoved) = (1, 1, 2, stir));
        let mut script = vec![template(&weak)];
        for _ in 1..4 {
            script.extend([matched(&weak), template(&weak)]);
        }
        let r = run_calibrated(Blank, config, script, vec![], Default::default(), narrow.clone()).await;
        assert_eq!(r.trial.report.sweeps, 1, "stir_unmoved {stir}: {:?}", r.arm.log());
        assert_one_sweep_through(&r.arm, inside);
    }
}

#[tokio::test]
async fn a_frame_that_shows_nothing_is_swept_where_the_last_weak_match_was_seen_once() {
    // A weak match on the first frame, then nothing (a part the frame's
    // edge cuts, which the detector drops between frames).
    let weak = [peak([300.0, 200.0], 0.5, 0.99)];
    let config = policy(|p| (p.sweep_after, p.max_sweeps, p.halt_after) = (2, 5, 3));
    let mut script = vec![template(&weak)];
    for _ in 1..6 {
        script.extend([matched(&[]), template(&[])]);
    }
    let r = run(config, script, vec![], Default::default()).await;
    // Frame 2: the sweep through the remembered aim; frames 3–5 show
    // nothing and the aim is spent, so no second sweep before the halt.
    assert_eq!(r.trial.report.stopped, "3 frames in a row below threshold");
    assert_eq!((r.trial.report.frames, r.trial.report.sweeps), (5, 1));
    assert_one_sweep_through(&r.arm, [300.0, 200.0]);
}

#[tokio::test]
async fn with_sweep_edge_inward_a_match_at_the_frames_or_the_workspaces_edge_is_swept_along_it_outside() {
    let sweep_once = |at: [f32; 2], inward: bool| {
        let weak = [peak(at, 0.5, 0.99)];
        let config = policy(|p| {
            (p.sweep_after, p.max_sweeps, p.halt_after) = (2, 1, 3);
            p.sweep_edge_inward = inward;
        });
        let mut script = vec![template(&weak)];
        for _ in 1..5 {
            script.extend([matched(&weak), template(&weak)]);
        }
        run(config, script, vec![], Default::default())
    };
    // Pixel u runs along robot y: a stroke along the bottom edge keeps robot x.
    let along_the_bottom = |arm: &LoggingArm| {
        let [Motion::Sweep(from, to)] = arm.log()[..] else { panic!() };
        (from[0] - to[0]).abs() < 1e-9 && (from[1] - to[1]).abs() > 10.0
    };
    // A window the frame's bottom edge cuts (y2 = 482): a quarter of it outwards.
    assert_one_sweep_through(&sweep_once([300.0, 450.0], false).await.arm, [300.0, 450.0]);
    let cut = sweep_once([300.0, 450.0], true).await;
    assert_one_sweep_through(&cut.arm, [300.0, 466.0]);
    assert!(along_the_bottom(&cut.arm));
    // A whole window 10 mm from the workspace's edge (the frame's, here):
    // halfway between the two.
    let near_wall = sweep_once([300.0, 440.0], true).await;
    assert_one_sweep_through(&near_wall.arm, [300.0, 460.0]);
    assert!(along_the_bottom(&near_wall.arm));
    // 17.5 mm from it: through the match, as without the setting.
    assert_one_sweep_through(&sweep_once([300.0, 410.0], true).await.arm, [300.0, 410.0]);
    // In the frame's corner the line across it lies outside the workspace:
    // the match is swept from its centre as without the setting, not left.
    let corner = |inward: bool| async move {
        let log = sweep_once([3.0, 3.0], inward).await.arm.log();
        let [Motion::Sweep(from, to)] = log[..] else { panic!("one sweep: {log:?}") };
        (from, to)
    };
    let (from, to) = corner(true).await;
    assert_eq!((from, to), corner(false).await, "the stroke without the setting");
    let aim = robot_xy([3.0, 3.0]);
    assert!((from[0] - aim[0]).hypot(from[1] - aim[1]) < 1e-6, "from the match: {from:?}");
}

/// The arm made one motion, a sweep whose stroke is centred on `pixel`'s robot XY.
fn assert_one_sweep_through(arm: &LoggingArm, pixel: [f32; 2]) {
    let log = arm.log();
    let [Motion::Sweep(from, to)] = log.as_slice() else { panic!("{log:?}") };
    let mid = [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0];
    let aim = robot_xy(pixel);
    assert!((mid[0] - aim[0]).abs() < 1e-6 && (mid[1] - aim[1]).abs() < 1e-6, "through {pixel:?}: {mid:?}");
}

#[tokio::test]
async fn hybrid_picks_an_accepted_box_at_its_grasp_point() {
    let grasp = [210.0, 130.0];
    let accepted = api::RefinedDetection {
        bbox: [170.0, 90.0, 250.0, 170.0],
        grasp_point: Some(grasp),
        seal_score: Some(0.99),
        score: 0.8,
        accepted: true,
        latent: Some([1.0, 0.0, 0.0, 0.0]),
        ..Default::default()
    };
    let refined =
        Scripted::Refine(Ok(api::RefineResponse { detections: vec![accepted], ..Default::default() }));
    let config = policy(|p| (p.mode, p.threshold, p.max_attempts) = (Mode::Hybrid, Some(0.5), 1));
    let r = run(config, vec![refined], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy(grasp), "the template's grasp point, not the box centre");
    let Asked::Refine(p) = &r.detector.asked[0] else { panic!() };
    assert_eq!((p.strategy.as_deref(), p.accept_threshold), (Some("cem_warm"), Some(0.5)));
}

#[tokio::test]
async fn with_box_order_match_times_confidence_a_confident_box_goes_first_but_the_threshold_still_judges_the_match(
) {
    let boxed = |x: f32, score: f32, yolo_confidence: f32, accepted: bool| api::RefinedDetection {
        bbox: [x - 40.0, 200.0, x + 40.0, 280.0],
        grasp_point: Some([x, 240.0]),
        seal_score: Some(0.99),
        yolo_confidence,
        score,
        accepted,
        latent: Some([1.0, 0.0, 0.0, 0.0]),
        ..Default::default()
    };
    // Match × confidence: 0.27, 0.40, and 0.49 for a box under the threshold.
    let (matched_best, confident, under) = (100.0, 300.0, 500.0);
    let frame = || {
        Scripted::Refine(Ok(api::RefineResponse {
            detections: vec![
                boxed(matched_best, 0.9, 0.3, true),
                boxed(confident, 0.8, 0.5, true),
                boxed(under, 0.49, 1.0, false),
            ],
            ..Default::default()
        }))
    };
    for (order, expected) in [(BoxOrder::Match, matched_best), (BoxOrder::MatchTimesConfidence, confident)] {
        let config = policy(|p| {
            (p.mode, p.threshold, p.max_attempts, p.box_order) = (Mode::Hybrid, Some(0.5), 1, order);
        });
        let r = run(config, vec![frame()], vec![], Default::default()).await;
        let pick = r.arm.picks()[0];
        assert_eq!([pick[0], pick[1]], robot_xy([expected, 240.0]), "{order:?}");
    }
}

#[tokio::test]
async fn with_min_box_confidence_a_box_yolo_doubts_waits_for_a_sweep_and_a_confident_one_goes_first() {
    assert_eq!(LoopConfig::new(Mode::Hybrid).pick.min_box_confidence, 0.0, "off by default");
    let yolos_own = 0.5;
    let boxed = |x: f32, score: f32, yolo_confidence: f32| api::RefinedDetection {
        bbox: [x - 40.0, 200.0, x + 40.0, 280.0],
        grasp_point: Some([x, 240.0]),
        seal_score: Some(0.99),
        yolo_confidence,
        score,
        accepted: true,
        ..Default::default()
    };
    let frame = |boxes: Vec<api::RefinedDetection>| {
        Scripted::Refine(Ok(api::RefineResponse { detections: boxes, ..Default::default() }))
    };
    let (doubted, confident) = (100.0, 400.0);
    let hybrid = |max_sweeps: u32, attempts: u32| {
        policy(|p| {
            (p.mode, p.threshold, p.max_attempts) = (Mode::Hybrid, Some(0.5), attempts);
            (p.min_box_confidence, p.max_sweeps, p.sweep_after) = (yolos_own, max_sweeps, 1);
        })
    };
    // The doubted box matches better, but the confident one is picked.
    let both = || frame(vec![boxed(doubted, 0.9, 0.3), boxed(confident, 0.7, 0.8)]);
    let r = run(hybrid(1, 1), vec![both()], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy([confident, 240.0]));
    // Alone, it waits for the sweep; with none left it is picked.
    let alone = || frame(vec![boxed(doubted, 0.9, 0.3)]);
    let r = run(hybrid(1, 1), vec![alone(), alone()], vec![], Default::default()).await;
    let log = r.arm.log();
    assert!(matches!(log.as_slice(), [Motion::Sweep(..), Motion::Pick(_)]), "{log:?}");
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy([doubted, 240.0]));
    // Off (0), it is picked at once.
    let mut off = hybrid(1, 1);
    off.pick.min_box_confidence = 0.0;
    let r = run(off, vec![alone()], vec![], Default::default()).await;
    assert!(matches!(r.arm.log().as_slice(), [Motion::Pick(_)]), "{:?}", r.arm.log());
}

#[tokio::test]
async fn each_trial_reports_its_own_updates_and_retries_though_the_board_is_shared() {
    let board = StatusBoard::default();
    let good = [peak([320.0, 240.0], 0.9, 0.99)];
    let down = || Scripted::Template(Err(ClientError::Unreachable("connection refused".into())));
    let config = policy(|p| p.max_attempts = 1);
    for trial in 1..=2 {
        let r = run(config.clone(), vec![down(), template(&good)], vec![], Arc::clone(&board)).await;
        assert!(r.trial.error.is_none(), "{:?}", r.trial.error);
        let report = &r.trial.report;
        assert_eq!((report.template_updates, report.server_retries), (1, 1), "trial {trial}: its own counts");
    }
    let status = board.lock().expect("board").clone();
    assert_eq!((status.template_updates, status.server_retries), (2, 2), "the board counts for the daemon");
}

#[tokio::test]
async fn a_camera_that_scores_every_nut_lower_is_picked_from_once_the_threshold_is_calibrated() {
    // Every nut matches at 0.60–0.62 on this camera, under the tuned 0.68;
    // once the bin is empty the best peak is floor texture at 0.3.
    let (a, b) = ([100.0, 100.0], [400.0, 300.0]);
    let floor = [peak([320.0, 240.0], 0.3, 0.2)];
    let script = || {
        let mut s = vec![template(&[peak(a, 0.62, 0.99)]), matched(&[peak(b, 0.60, 0.99)])];
        for _ in 0..5 {
            s.extend([matched(&floor), template(&floor)]);
        }
        s
    };
    let calibrated = policy(|p| p.calibrate_threshold = Some(true));
    let r = run(calibrated.clone(), script(), vec![], Default::default()).await;
    assert!(r.trial.error.is_none(), "{:?}", r.trial.error);
    let picks: Vec<[f64; 2]> = r.arm.picks().iter().map(|t| [t[0], t[1]]).collect();
    assert_eq!(picks, vec![robot_xy(a), robot_xy(b)], "both nuts, and not the floor");
    assert_eq!(r.trial.report.stopped, "5 frames in a row below threshold");
    let expected = cell::threshold::threshold_for(0.62, 0.68, cell::pick::config::TEMPLATE_REFERENCE);
    let threshold = r.trial.report.threshold.expect("reported");
    assert!((threshold - expected).abs() < 1e-6 && threshold < 0.6, "{threshold}");
    // Until three frames have set the reference, the server is asked for
    // everything the calibration could still accept; then for the threshold.
    let Asked::Template(first) = &r.detector.asked[0] else { panic!("{:?}", r.detector.asked[0]) };
    let lowest = calibrated.threshold_mode().lowest();
    assert_eq!(first.threshold, Some(lowest));
    let Some(Asked::Template(late)) = r.detector.asked.last() else { panic!() };
    assert_eq!(late.threshold, Some(threshold));

    // The fixed threshold refuses both nuts and halts without a pick.
    let r = run(template_loop(), script(), vec![], Default::default()).await;
    assert!(r.arm.picks().is_empty(), "{:?}", r.arm.log());
    assert_eq!(r.trial.report.threshold, Some(0.68));
}

#[tokio::test]
async fn a_calibrated_hybrid_loop_asks_for_the_lowest_threshold_and_judges_boxes_itself() {
    let boxed = |x: f32, score: f32, accepted: bool| api::RefinedDetection {
        bbox: [x - 40.0, 200.0, x + 40.0, 280.0],
        grasp_point: Some([x, 240.0]),
        seal_score: Some(0.99),
        score,
        accepted,
        latent: Some([1.0, 0.0, 0.0, 0.0]),
        ..Default::default()
    };
    // The server accepts from the threshold it was asked for; the loop
    // accepts from the one it calibrates (0.5 × 0.47 / 0.95 ≈ 0.25, raised
    // to the lowest, 0.3): the 0.47 box, not the 0.25 one.
    let refined = Scripted::Refine(Ok(api::RefineResponse {
        detections: vec![boxed(100.0, 0.25, false), boxed(400.0, 0.47, true)],
        ..Default::default()
    }));
    let config = policy(|p| {
        (p.mode, p.calibrate_threshold, p.max_attempts) = (Mode::Hybrid, Some(true), 1);
    });
    let r = run(config, vec![refined], vec![], Default::default()).await;
    let pick = r.arm.picks()[0];
    assert_eq!([pick[0], pick[1]], robot_xy([400.0, 240.0]));
    let Asked::Refine(p) = &r.detector.asked[0] else { panic!() };
    assert_eq!(p.accept_threshold, Some(0.3));
    assert!((r.trial.report.threshold.expect("reported") - 0.3).abs() < 1e-6);
}

#[tokio::test]
async fn a_hybrid_frame_without_boxes_picks_a_template_peak_that_reaches_template_modes_threshold() {
    let (free, covered, weak) = ([100.0, 100.0], [300.0, 200.0], [500.0, 400.0]);
    let no_boxes = || Scripted::Refine(Ok(api::RefineResponse::default()));
    let peaks = [peak(covered, 0.85, 0.6), peak(free, 0.75, 0.99), peak(weak, 0.6, 0.99)];
    let mut script = vec![no_boxes(), template(&peaks)];
    for _ in 0..5 {
        script.extend([no_boxes(), template(&[peak(weak, 0.6, 0.99)])]);
    }
    // A sweep is left but never due (the seal floor stands while sweeps
    // are left), so every frame is the fallback's.
    let hybrid = |fallback: Option<f32>| {
        policy(|p| {
            (p.mode, p.threshold, p.max_attempts) = (Mode::Hybrid, Some(0.5), 5);
            (p.min_seal_score, p.fallback_pick_threshold) = (0.95, fallback);
            (p.max_sweeps, p.sweep_after) = (u32::from(fallback.is_some()), 0);
        })
    };
    let r =
        run(hybrid(Some(cell::pick::config::FALLBACK_PICK_THRESHOLD)), script, vec![], Default::default())
            .await;
    assert!(r.trial.error.is_none(), "{:?}", r.trial.error);
    let picks: Vec<[f64; 2]> = r.arm.picks().iter().map(|t| [t[0], t[1]]).collect();
    assert_eq!(
        picks,
        vec![robot_xy(free)],
        "the free nut: not the covered one (seal), nor the one under 0.68"
    );
    assert_eq!(r.trial.report.stopped, "5 frames in a row below threshold");
    let searches = r.detector.asked.iter().filter(|a| matches!(a, Asked::Template(_))).count();
    assert_eq!(searches, 6, "a template search on every frame without a box, though no sweep is left");

    // Without fallback picks, and with no sweep left, only refine is asked
    // and nothing is picked.
    let r = run(hybrid(None), (0..5).map(|_| no_boxes()).collect(), vec![], Default::default()).await;
    assert!(r.arm.picks().is_empty(), "{:?}", r.arm.log());
    assert!(r.detector.asked.iter().all(|a| matches!(a, Asked::Refine(_))), "{:?}", r.detector.asked);
}

/// A stacked simulated bin, its calibration from markers, and the loop's
/// heights from its camera's stereo pair.
fn stacked_bin(seed: u64) -> (Arc<Mutex<cell::simbin::SimBin>>, Calibration, cell::pick::Heights) {
    use cell::simbin::{SimBin, SimBinConfig};
    let config = SimBinConfig {
        preset: "stacked".into(),
        style: "randomized".into(),
        seed,
        ..SimBinConfig::default()
    };
    let bin = SimBin::new(config).expect("bin");
    let calibration = cell::simcell::calibrate(&bin).expect("calibrates");
    let gauge = cell::simcell::height_gauge(&bin, &calibration, &Default::default(), None)
        .expect("two eyes")
        .expect("gauge");
    let policy = cell::stereo::StereoSection::default().policy();
    (Arc::new(Mutex::new(bin)), calibration, cell::pick::Heights { gauge, policy })
}

/// The point of a 32 px grid in the calibrated workspace farthest from
/// every part of `truth`: bare floor.
fn farthest_floor_point(truth: &[sim::truth::PartTruth], calibration: &Calibration) -> [f32; 2] {
    (0..20u32)
        .flat_map(|i| (0..15u32).map(move |j| [16.0 + 32.0 * i as f32, 16.0 + 32.0 * j as f32]))
        .filter(|p| calibration.check(robot_xy(*p)[0], robot_xy(*p)[1], template_loop().pick_z_mm).is_ok())
        .max_by(|a, b| {
            let clear = |p: &[f32; 2]| {
                truth
                    .iter()
                    .map(|t| (t.grasp_px[0] as f32 - p[0]).hypot(t.grasp_px[1] as f32 - p[1]))
                    .fold(f32::MAX, f32::min)
            };
            clear(a).total_cmp(&clear(b))
        })
        .expect("a floor point")
}

/// One trial of a loop over `camera` that measures heights, every pick a success.
async fn stereo_trial(
    config: LoopConfig,
    camera: impl Camera,
    arm: LoggingArm,
    script: Vec<Scripted>,
    calibration: Calibration,
    heights: cell::pick::Heights,
) -> Trial {
    stereo_trial_asked(config, camera, arm, script, calibration, heights).await.0
}

/// [`stereo_trial`], and what the scripted detector was asked, in order.
async fn stereo_trial_asked(
    config: LoopConfig,
    camera: impl Camera,
    arm: LoggingArm,
    script: Vec<Scripted>,
    calibration: Calibration,
    heights: cell::pick::Heights,
) -> (Trial, Vec<Asked>) {
    let detector = ScriptedDetector::new(script);
    let judge = Box::new(Outcomes(vec![]));
    let board = StatusBoard::default();
    let mut pick = PickLoop::new(config, camera, arm, detector, calibration, judge, None, board, "t".into())
        .with_heights(heights);
    let trial = pick.run().await;
    (trial, pick.into_parts().2.asked)
}

#[tokio::test]
async fn with_stereo_the_top_most_of_near_equal_candidates_is_picked_at_its_own_height() {
    let (bin, calibration, heights) = stacked_bin(21);
    let truth = {
        let bin = bin.lock().expect("bin");
        bin.truth()
    };
    // Two nuts on the table and two on other nuts, all scoring alike, the
    // stacked ones listed last.
    let mut nuts: Vec<_> = truth.iter().filter(|t| t.graspable).collect();
    nuts.sort_by(|a, b| a.grasp_mm[2].total_cmp(&b.grasp_mm[2]));
    let chosen: Vec<_> = nuts.iter().take(2).chain(nuts.iter().rev().take(2)).collect();
    assert!(chosen[3].grasp_mm[2] > chosen[0].grasp_mm[2] + 5.0, "a stacked nut: {chosen:?}");
    let peaks: Vec<api::MatchPeak> =
        chosen.iter().map(|t| peak([t.grasp_px[0] as f32, t.grasp_px[1] as f32], 0.9, 0.99)).collect();
    let config = policy(|p| p.max_attempts = 1);
    let arm = LoggingArm::default();
    let pick_z = config.pick_z_mm;
    let camera = cell::simcell::SimCamera::new(Arc::clone(&bin));
    let script = vec![template(&peaks)];
    let trial = stereo_trial(config, camera, arm.clone(), script, calibration.clone(), heights).await;
    assert_eq!((trial.report.attempts, trial.report.stereo_heights), (1, 1), "{:?}", trial.report);
    let target = arm.picks()[0];
    let top = chosen
        .iter()
        .min_by(|a, b| {
            let d = |t: &&&sim::truth::PartTruth| {
                let [x, y] = calibration.pixel_to_robot(t.grasp_px);
                (x - target[0]).hypot(y - target[1])
            };
            d(a).total_cmp(&d(b))
        })
        .expect("a nut under the target");
    let highest = chosen.iter().map(|t| t.grasp_mm[2]).fold(f64::MIN, f64::max);
    assert!(
        (top.grasp_mm[2] - highest).abs() < 2.0,
        "picked a nut {:.1} mm up, the top one is {highest:.1}",
        top.grasp_mm[2]
    );
    // pick_z_mm is where a nut lying flat on the table is picked: its
    // height above the markers' plane is added.
    let want = pick_z + (top.grasp_mm[2] - cell::simbin::MARKER_HEIGHT_MM);
    assert!((target[2] - want).abs() < 1.5, "z {:.1}, want {want:.1}", target[2]);
    assert!(trial.report.depth_ms > 0.0);
}

#[tokio::test]
async fn with_stereo_and_stir_at_raised_a_stir_goes_through_a_raised_nut() {
    let (bin, calibration, heights) = stacked_bin(21);
    let (truth, bin_mm) = {
        let bin = bin.lock().expect("bin");
        (bin.truth(), bin.scene().bin_mm)
    };
    let raised: Vec<[f64; 2]> = truth
        .iter()
        .filter(|t| t.grasp_mm[2] > cell::simbin::MARKER_HEIGHT_MM + 5.0)
        .map(|t| cell::simbin::workspace_to_robot(bin_mm, [t.grasp_mm[0], t.grasp_mm[1]]))
        .collect();
    assert!(!raised.is_empty(), "the bin has stacked nuts");
    // A weak match on bare floor, away from every part: the one sweep
    // through it moves nothing, so the next sweep stirs.
    let floor = farthest_floor_point(&truth, &calibration);
    let weak = [peak(floor, 0.5, 0.99)];
    let script = || {
        let mut script = vec![template(&weak)];
        for _ in 0..3 {
            script.extend([matched(&weak), template(&weak)]);
        }
        script
    };
    let mut strokes = Vec::new();
    // The third run's grasp settings refuse every match (no margin reaches
    // 2.5): the stir's survey matches with its own, and still finds the stack.
    for (at_raised, refusing) in [(true, false), (false, false), (true, true)] {
        let mut heights = heights.clone();
        heights.policy.stir_at_raised = at_raised;
        if refusing {
            let params = cell::stereo::DepthParams { min_uniqueness: 2.5, ..*heights.gauge.params() };
            heights.gauge = heights.gauge.with_params(params);
        }
        let config =
            policy(|p| (p.sweep_after, p.max_sweeps, p.halt_after, p.stir_unmoved) = (1, 2, 2, true));
        let arm = LoggingArm::default();
        let camera = cell::simcell::SimCamera::new(Arc::clone(&bin));
        let trial = stereo_trial(config, camera, arm.clone(), script(), calibration.clone(), heights).await;
        assert_eq!(trial.report.sweeps, 2, "{:?}", trial.report);
        // No candidate was measured (none passed): only a stir at raised
        // points measures depths, and its time is the report's.
        assert_eq!(trial.report.depth_ms > 0.0, at_raised, "depth time {}", trial.report.depth_ms);
        let Some(&Motion::Sweep(from, to)) = arm.log().last() else { panic!("{:?}", arm.log()) };
        // The stroke's middle is its aim (the stroke fits the workspace).
        let mid = [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0];
        strokes.push(raised.iter().map(|&n| distance(n, mid)).fold(f64::MAX, f64::min));
    }
    // The stir's grid is 32 px, about 9 mm: its aim lies on a stacked nut
    // to within a grid step, and without the setting elsewhere.
    let [at_raised, farthest, surveyed] = strokes[..] else { unreachable!() };
    assert!(at_raised < 12.0, "the stir aims {at_raised:.1} mm from the nearest stacked nut");
    assert!(farthest > 15.0, "without it the stir aims elsewhere ({farthest:.1} mm from one)");
    assert!(surveyed < 12.0, "with grasp settings that refuse, the stir aims {surveyed:.1} mm from one");
}

#[tokio::test]
async fn with_stereo_a_one_eyed_camera_fails_the_trial_with_a_clear_error() {
    let (_, _, heights) = stacked_bin(21);
    let trial =
        stereo_trial(template_loop(), Blank, LoggingArm::default(), vec![], calibration(), heights).await;
    let e = trial.error.expect("no right eye").to_string();
    assert!(e.contains("no right eye") && e.contains("side_by_side"), "{e}");
}

#[tokio::test]
async fn with_stereo_a_candidate_without_a_height_waits_for_those_with_one_then_gets_the_fixed_z() {
    let (bin, calibration, heights) = stacked_bin(21);
    let (nut, bin_mm) = {
        let bin = bin.lock().expect("bin");
        let truth = bin.truth();
        (truth.into_iter().find(|t| t.graspable).expect("a graspable nut"), bin.scene().bin_mm)
    };
    let nut_px = [nut.grasp_px[0] as f32, nut.grasp_px[1] as f32];
    // In the frame's corner the ring leaves the frame: no height there.
    let corner = peak([3.0, 3.0], 0.99, 0.99);
    let config = || policy(|p| p.max_attempts = 1);
    let camera = || cell::simcell::SimCamera::new(Arc::clone(&bin));
    let arm = LoggingArm::default();
    let script = vec![template(&[corner, peak(nut_px, 0.8, 0.99)])];
    let trial =
        stereo_trial(config(), camera(), arm.clone(), script, calibration.clone(), heights.clone()).await;
    assert_eq!((trial.report.stereo_heights, trial.report.height_fallbacks), (1, 0), "{:?}", trial.report);
    // At the nut's true robot XY, from its 3-D point.
    let [x, y] = cell::simbin::workspace_to_robot(bin_mm, [nut.grasp_mm[0], nut.grasp_mm[1]]);
    let off = (arm.picks()[0][0] - x).hypot(arm.picks()[0][1] - y);
    assert!(off < 1.5, "the nut with a height went first: {off:.2} mm off");
    let alone = LoggingArm::default();
    let script = vec![template(&[corner])];
    let trial = stereo_trial(config(), camera(), alone.clone(), script, calibration.clone(), heights).await;
    assert_eq!((trial.report.stereo_heights, trial.report.height_fallbacks), (0, 1), "{:?}", trial.report);
    assert_eq!(alone.picks()[0][2], template_loop().pick_z_mm, "alone, it is picked at the fixed Z");
}

#[tokio::test]
async fn with_stereo_a_match_only_the_left_right_check_refused_is_picked_at_its_height_not_the_fixed_z() {
    let (bin, calibration, heights) = stacked_bin(21);
    let nut = {
        let bin = bin.lock().expect("bin");
        let truth = bin.truth();
        truth.into_iter().filter(|t| t.graspable).max_by(|a, b| a.grasp_mm[2].total_cmp(&b.grasp_mm[2]))
    }
    .expect("a graspable nut");
    let height = nut.grasp_mm[2] - cell::simbin::MARKER_HEIGHT_MM;
    assert!(height > 5.0, "a stacked nut: {height:.1} mm up");
    // A strict check that refuses every match as inconsistent (no
    // disagreement is under -1 px), so that the nut has no strict height.
    let strict = cell::stereo::DepthParams { max_left_right_px: -1.0, ..*heights.gauge.params() };
    let heights = cell::pick::Heights { gauge: heights.gauge.with_params(strict), ..heights };
    let run = |loose: f64| {
        let mut heights = heights.clone();
        heights.policy.loose_left_right_px = loose;
        let arm = LoggingArm::default();
        let script = vec![template(&[peak([nut.grasp_px[0] as f32, nut.grasp_px[1] as f32], 0.9, 0.99)])];
        let camera = cell::simcell::SimCamera::new(Arc::clone(&bin));
        let config = policy(|p| p.max_attempts = 1);
        let calibration = calibration.clone();
        async move { (stereo_trial(config, camera, arm.clone(), script, calibration, heights).await, arm) }
    };
    let pick_z = policy(|_| {}).pick_z_mm;
    let (trial, arm) = run(3.0).await;
    let r = &trial.report;
    assert_eq!((r.stereo_heights, r.loose_heights, r.height_fallbacks), (0, 1, 0), "{r:?}");
    let z = arm.picks()[0][2];
    assert!((z - (pick_z + height)).abs() < 1.5, "picked at z {z:.1}, the nut's is {:.1}", pick_z + height);
    let (trial, arm) = run(0.0).await;
    let r = &trial.report;
    assert_eq!((r.stereo_heights, r.loose_heights, r.height_fallbacks), (0, 0, 1), "{r:?}");
    assert_eq!(arm.picks()[0][2], pick_z, "without the loose match, the fixed Z");
}

#[tokio::test]
async fn with_stereo_a_nut_measured_tilted_is_passed_over_while_a_sweep_is_left() {
    // The first stacked bin with a top-most nut in full view that is
    // tilted past the gripper's limit and measured so, and a graspable one.
    let (bin, calibration, heights, tilted, flat) = (21..40)
        .find_map(|seed| {
            let (bin, calibration, mut heights) = stacked_bin(seed);
            heights.policy.max_tilt_deg = 25.0;
            let (tilted, flat) = {
                let mut b = bin.lock().expect("bin");
                let (l, r) = b.capture_stereo().expect("two eyes");
                let truth = b.truth();
                let px = |t: &sim::truth::PartTruth| [t.grasp_px[0] as f32, t.grasp_px[1] as f32];
                let measured = |t: &sim::truth::PartTruth| {
                    heights.gauge.height_and_tilt_at(&l, &r, px(t)).ok().and_then(|h| h.tilt_deg)
                };
                let limit = heights.policy.max_tilt_deg;
                let tilted = truth.iter().find(|t| {
                    t.top_most
                        && t.visible_fraction >= sim::truth::MIN_VISIBLE_FRACTION
                        && t.tilt_deg > sim::truth::MAX_GRASP_TILT_DEG
                        && measured(t).is_some_and(|m| m > limit)
                })?;
                let flat = truth.iter().find(|t| t.graspable && measured(t).is_some_and(|m| m < limit))?;
                (px(tilted), px(flat))
            };
            Some((bin, calibration, heights, tilted, flat))
        })
        .expect("a stacked bin with a tilted nut in seeds 21-39");
    let script = || vec![template(&[peak(tilted, 0.95, 0.99), peak(flat, 0.8, 0.99)])];
    let camera = || cell::simcell::SimCamera::new(Arc::clone(&bin));
    // Nearer the one than the other (a raised nut's robot XY is its 3-D
    // point's, off its pixel's map on the table).
    let near = |target: [f64; 3], px: [f32; 2]| {
        let off = |p: [f32; 2]| {
            let [x, y] = calibration.pixel_to_robot([f64::from(p[0]), f64::from(p[1])]);
            (target[0] - x).hypot(target[1] - y)
        };
        let other = if px == tilted { flat } else { tilted };
        off(px) < off(other)
    };
    // With a sweep left, the tilted nut (the better match) is passed over.
    let arm = LoggingArm::default();
    let config = policy(|p| (p.max_attempts, p.max_sweeps) = (1, 5));
    let trial =
        stereo_trial(config, camera(), arm.clone(), script(), calibration.clone(), heights.clone()).await;
    assert_eq!(trial.report.tilt_refusals, 1, "{:?}", trial.report);
    assert!(near(arm.picks()[0], flat), "the flat nut: {:?}", arm.picks());
    // With none left, it is tried like any other.
    let arm = LoggingArm::default();
    let config = policy(|p| (p.max_attempts, p.max_sweeps) = (1, 0));
    let trial = stereo_trial(config, camera(), arm.clone(), script(), calibration.clone(), heights).await;
    assert_eq!(trial.report.tilt_refusals, 0, "{:?}", trial.report);
    assert!(near(arm.picks()[0], tilted), "the tilted nut: {:?}", arm.picks());
}

#[tokio::test]
async fn with_min_raised_depth_score_a_raised_nut_that_matches_weakly_waits_for_a_sweep() {
    let (bin, calibration, heights) = stacked_bin(21);
    // A graspable nut on another and one on the floor, as the gauge
    // measures them.
    let (raised, floor, raised_score) = {
        let mut b = bin.lock().expect("bin");
        let (l, r) = b.capture_stereo().expect("two eyes");
        let truth = b.truth();
        let px = |t: &sim::truth::PartTruth| [t.grasp_px[0] as f32, t.grasp_px[1] as f32];
        let measured = |t: &sim::truth::PartTruth| heights.gauge.height_and_tilt_at(&l, &r, px(t)).ok();
        let raised = truth
            .iter()
            .filter(|t| t.graspable)
            .find_map(|t| measured(t).filter(|h| h.height_mm > 5.0).map(|h| (px(t), h.depth.score)))
            .expect("a raised nut with a height");
        let floor = truth
            .iter()
            .filter(|t| t.graspable)
            .find(|t| measured(t).is_some_and(|h| h.height_mm.abs() < 1.5))
            .map(px)
            .expect("a floor nut with a height");
        (raised.0, floor, raised.1)
    };
    let script = || vec![template(&[peak(raised, 0.95, 0.99), peak(floor, 0.8, 0.99)])];
    let camera = || cell::simcell::SimCamera::new(Arc::clone(&bin));
    let picked_raised = |arm: &LoggingArm| {
        let target = arm.picks()[0];
        let off = |p: [f32; 2]| {
            let [x, y] = calibration.pixel_to_robot([f64::from(p[0]), f64::from(p[1])]);
            (target[0] - x).hypot(target[1] - y)
        };
        off(raised) < off(floor)
    };
    let with = |floor_score: f32, sweeps: u32| {
        let mut heights = heights.clone();
        heights.policy.min_raised_depth_score = floor_score;
        (policy(|p| (p.max_attempts, p.max_sweeps) = (1, sweeps)), heights)
    };
    // Its match under the floor, a sweep left: the floor nut goes first.
    let (config, h) = with(raised_score + 0.01, 5);
    let arm = LoggingArm::default();
    let trial = stereo_trial(config, camera(), arm.clone(), script(), calibration.clone(), h).await;
    assert_eq!((trial.report.leaning_refusals, trial.report.tilt_refusals), (1, 0), "{:?}", trial.report);
    assert!(!picked_raised(&arm), "the floor nut: {:?}", arm.picks());
    // Its match over the floor: picked, the top-most first.
    let (config, h) = with(raised_score - 0.01, 5);
    let arm = LoggingArm::default();
    let trial = stereo_trial(config, camera(), arm.clone(), script(), calibration.clone(), h).await;
    assert_eq!(trial.report.leaning_refusals, 0, "{:?}", trial.report);
    assert!(picked_raised(&arm), "the raised nut: {:?}", arm.picks());
    // No sweep left: tried like any other.
    let (config, h) = with(raised_score + 0.01, 0);
    let arm = LoggingArm::default();
    stereo_trial(config, camera(), arm.clone(), script(), calibration.clone(), h).await;
    assert!(picked_raised(&arm), "the raised nut once sweeps are spent: {:?}", arm.picks());
}

#[tokio::test]
async fn with_stereo_and_fixed_z_after_sweeps_a_candidate_without_a_height_waits_for_a_sweep() {
    let (bin, calibration, mut heights) = stacked_bin(21);
    heights.policy.fallback = cell::stereo::HeightFallback::FixedZAfterSweeps;
    // In the frame's corner the ring leaves the frame: no height there.
    let corner = peak([3.0, 3.0], 0.99, 0.99);
    let config = policy(|p| (p.max_attempts, p.max_sweeps, p.sweep_after, p.halt_after) = (1, 1, 1, 5));
    let camera = cell::simcell::SimCamera::new(Arc::clone(&bin));
    let arm = LoggingArm::default();
    // The first frame is searched for a template, the next matched with it.
    let script = vec![template(&[corner]), matched(&[corner])];
    let trial = stereo_trial(config, camera, arm.clone(), script, calibration, heights).await;
    // The first frame sweeps where the candidate is instead of picking it;
    // with no sweep left, the next one picks it at the fixed Z.
    let log = arm.log();
    assert!(matches!(log.first(), Some(Motion::Sweep(..))), "{log:?}");
    assert_eq!((trial.report.sweeps, trial.report.height_fallbacks), (1, 1), "{:?}", trial.report);
    assert_eq!(arm.picks()[0][2], template_loop().pick_z_mm, "then at the fixed Z");
}

#[tokio::test]
async fn with_sweeps_restart_on_pick_a_successful_pick_gives_the_sweep_budget_back() {
    let (weak, strong) = ([peak([100.0, 100.0], 0.5, 0.99)], [peak([400.0, 300.0], 0.9, 0.99)]);
    let budget = |restart: bool| {
        policy(|p| {
            (p.sweep_after, p.max_sweeps, p.halt_after, p.max_attempts) = (1, 1, 2, 5);
            p.sweeps_restart_on_pick = restart;
        })
    };
    // Frame 1 shows only a weak match (a sweep); frame 2 picks a nut; the
    // frames after show only the weak match again.
    let script = || {
        let mut script = vec![template(&weak), matched(&strong)];
        for _ in 0..3 {
            script.extend([matched(&weak), template(&weak)]);
        }
        script
    };
    let per_trial = run(budget(false), script(), vec![], Default::default()).await;
    let log = per_trial.arm.log();
    assert!(matches!(log.as_slice(), [Motion::Sweep(..), Motion::Pick(_)]), "one sweep a trial: {log:?}");
    assert_eq!(per_trial.trial.report.stopped, "2 frames in a row below threshold");
    let restarted = run(budget(true), script(), vec![], Default::default()).await;
    let log = restarted.arm.log();
    assert!(
        matches!(log.as_slice(), [Motion::Sweep(..), Motion::Pick(_), Motion::Sweep(..)]),
        "one sweep since the pick: {log:?}"
    );
    let report = &restarted.trial.report;
    assert_eq!(
        (report.sweeps, report.successes, report.stopped.as_str()),
        (2, 1, "2 frames in a row below threshold")
    );
}

#[tokio::test]
async fn with_halt_after_failures_failed_attempts_with_no_sweep_left_end_the_trial() {
    let (weak, strong) = (peak([100.0, 100.0], 0.5, 0.99), |x: f32| peak([x, 300.0], 0.9, 0.99));
    let config = |halt: u32| {
        policy(|p| {
            (p.sweep_after, p.max_sweeps, p.halt_after, p.max_attempts) = (1, 1, 2, 10);
            (p.sweeps_restart_on_pick, p.halt_after_failures) = (false, halt);
        })
    };
    // A failed pick while the sweep is left; a frame with only a weak
    // match (the one sweep); two failed picks with none left; a success.
    let script = || {
        let mut script = vec![template(&[strong(200.0)]), matched(&[weak]), template(&[weak])];
        script.extend([matched(&[strong(300.0)]), matched(&[strong(400.0)]), matched(&[strong(500.0)])]);
        for _ in 0..2 {
            script.extend([matched(&[weak]), template(&[weak])]);
        }
        script
    };
    let outcomes = vec![false, false, false, true];
    let halted = run(config(2), script(), outcomes.clone(), Default::default()).await;
    let log = halted.arm.log();
    assert!(
        matches!(log.as_slice(), [Motion::Pick(_), Motion::Sweep(..), Motion::Pick(_), Motion::Pick(_)]),
        "{log:?}"
    );
    let report = &halted.trial.report;
    assert!(halted.trial.error.is_none(), "{:?}", halted.trial.error);
    assert_eq!(report.stopped, "2 failed attempts in a row with no sweep left");
    assert_eq!((report.attempts, report.successes), (3, 0), "the failure with a sweep left did not count");
    let off = run(config(0), script(), outcomes, Default::default()).await;
    let report = &off.trial.report;
    assert_eq!((report.attempts, report.successes), (4, 1));
    assert_eq!(report.stopped, "2 frames in a row below threshold");
    assert_eq!(off.detector.left(), 0);
}

#[tokio::test]
async fn with_sweep_aims_from_search_a_box_refused_for_its_height_is_swept_where_a_template_search_aims() {
    let (bin, calibration, mut heights) = stacked_bin(21);
    heights.policy.fallback = cell::stereo::HeightFallback::FixedZAfterSweeps;
    // A box in the frame's corner passes, but its ring leaves the frame: no
    // height, so it waits for a sweep; the template search finds a peak
    // in the middle of the bin.
    let corner = api::RefinedDetection {
        bbox: [0.0, 0.0, 40.0, 40.0],
        grasp_point: Some([3.0, 3.0]),
        seal_score: Some(0.99),
        score: 0.9,
        accepted: true,
        latent: Some([1.0, 0.0, 0.0, 0.0]),
        ..Default::default()
    };
    let refined = || {
        Scripted::Refine(Ok(api::RefineResponse { detections: vec![corner.clone()], ..Default::default() }))
    };
    let middle = [320.0, 240.0];
    let sweep_mid = |arm: &LoggingArm| {
        let log = arm.log();
        let Some(Motion::Sweep(from, to)) = log.first() else { panic!("{log:?}") };
        [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0]
    };
    // (aims from the search, sweeps before they do, sweeps in all)
    let hybrid = |(aims_from_search, after, sweeps): (bool, u32, u32)| {
        policy(|p| {
            (p.mode, p.threshold, p.max_attempts) = (Mode::Hybrid, Some(0.5), 1);
            (p.max_sweeps, p.sweep_after, p.halt_after) = (sweeps, 1, 5);
            (p.sweep_aims_from_search, p.sweep_aims_from_search_after) = (aims_from_search, after);
        })
    };
    let run_with = |option: (bool, u32, u32), script: Vec<Scripted>| {
        let camera = cell::simcell::SimCamera::new(Arc::clone(&bin));
        let arm = LoggingArm::default();
        let (calibration, heights) = (calibration.clone(), heights.clone());
        async move {
            let (trial, asked) =
                stereo_trial_asked(hybrid(option), camera, arm.clone(), script, calibration, heights).await;
            (trial, arm, asked)
        }
    };

    let (trial, arm, _) =
        run_with((true, 0, 1), vec![refined(), template(&[peak(middle, 0.6, 0.9)]), refined()]).await;
    assert!(trial.error.is_none(), "{:?}", trial.error);
    let aim = calibration.pixel_to_robot([f64::from(middle[0]), f64::from(middle[1])]);
    let mid = sweep_mid(&arm);
    assert!(
        (mid[0] - aim[0]).hypot(mid[1] - aim[1]) < 1e-6,
        "swept through the search's peak: {mid:?}, {aim:?}"
    );
    assert_eq!((trial.report.sweeps, trial.report.height_fallbacks), (1, 1), "{:?}", trial.report);

    // Off, the refused box is the sweep's only aim, and no search is asked.
    let (trial, arm, _) = run_with((false, 0, 1), vec![refined(), refined()]).await;
    assert_eq!(trial.report.sweeps, 1, "{:?}", trial.report);
    let mid = sweep_mid(&arm);
    assert!((mid[0] - aim[0]).hypot(mid[1] - aim[1]) > 20.0, "swept at the corner box: {mid:?}");

    // After one sweep: the first is aimed at the box without a search, the
    // second (no pick between) where the search aims.
    let script = vec![refined(), refined(), template(&[peak(middle, 0.6, 0.9)]), refined()];
    let (trial, arm, asked) = run_with((true, 1, 2), script).await;
    assert!(trial.error.is_none(), "{:?}", trial.error);
    assert_eq!(trial.report.sweeps, 2, "{:?}", trial.report);
    let kinds: Vec<&str> = asked.iter().map(Asked::kind).collect();
    assert_eq!(kinds[..3], ["refine", "refine", "template"], "no search before the second sweep");
    let mids: Vec<[f64; 2]> = arm
        .log()
        .iter()
        .filter_map(|m| match m {
            Motion::Sweep(from, to) => Some([(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0]),
            _ => None,
        })
        .collect();
    let off_aim = |m: [f64; 2]| (m[0] - aim[0]).hypot(m[1] - aim[1]);
    assert!(off_aim(mids[0]) > 20.0, "first sweep at the corner box: {mids:?}");
    assert!(off_aim(mids[1]) < 1e-6, "second sweep through the search's peak: {mids:?}");
}

#[tokio::test]
async fn with_pass_over_floor_a_match_on_bare_floor_is_not_picked_even_once_sweeps_are_spent() {
    let (bin, calibration, heights) = stacked_bin(21);
    let truth = {
        let bin = bin.lock().expect("bin");
        bin.truth()
    };
    let floor = farthest_floor_point(&truth, &calibration);
    let strong = [peak(floor, 0.95, 0.99)];
    let mut reports = Vec::new();
    for pass_over in [false, true] {
        let mut heights = heights.clone();
        heights.policy.pass_over_floor = pass_over;
        // No sweep at all: a candidate without a height gets the fixed Z at once.
        let config = policy(|p| (p.max_attempts, p.max_sweeps, p.halt_after) = (1, 0, 2));
        let arm = LoggingArm::default();
        let camera = cell::simcell::SimCamera::new(Arc::clone(&bin));
        let script = (0..4).flat_map(|_| [template(&strong), matched(&strong)]).collect();
        let trial = stereo_trial(config, camera, arm.clone(), script, calibration.clone(), heights).await;
        reports.push((trial.report, arm.picks().len()));
    }
    let [(off, off_picks), (on, on_picks)] = &reports[..] else { unreachable!() };
    // Off, the floor match is picked at the fixed Z; on, it is never
    // picked and the halt rule ends the trial.
    assert_eq!((off.attempts, off.height_fallbacks, *off_picks), (1, 1, 1), "{off:?}");
    assert_eq!((on.attempts, *on_picks), (0, 0), "{on:?}");
    assert!(on.floor_refusals >= 2 && on.stopped.contains("below threshold"), "{on:?}");
}

/// `answer` with the server's symmetry score of its template set.
fn with_symmetry(answer: Scripted, symmetry: f32) -> Scripted {
    match answer {
        Scripted::Template(Ok(t)) => {
            Scripted::Template(Ok(api::TemplateResponse { template_symmetry: Some(symmetry), ..t }))
        }
        Scripted::Match(Ok(m)) => {
            Scripted::Match(Ok(api::MatchResponse { template_symmetry: Some(symmetry), ..m }))
        }
        other => other,
    }
}

#[tokio::test]
async fn a_template_that_is_not_point_symmetric_is_not_picked_with_and_the_next_frame_searches_afresh() {
    // The search fits a blur of nuts (symmetry 0.54) whose best peak, A,
    // lies beside them; a later search on a fresh frame fits a nut (0.97)
    // and finds B.
    let (a, b) = ([200.0, 150.0], [420.0, 300.0]);
    let blur = || with_symmetry(template(&[peak(a, 0.9, 0.99)]), 0.54);
    let nut = Scripted::Template(Ok(api::TemplateResponse {
        latent: [0.5, 0.6, 0.7, 0.8],
        best_score: 0.9,
        detections: vec![peak(b, 0.9, 0.99)],
        template_symmetry: Some(0.97),
        ..Default::default()
    }));
    let config = |min| {
        policy(|p| {
            (p.min_template_symmetry, p.max_attempts) = (Some(min), 1);
            p.update_strategy = api::UpdateStrategyName::CemWarm;
        })
    };
    let script = vec![blur(), with_symmetry(matched(&[peak(a, 0.9, 0.99)]), 0.54), nut];
    let r = run(config(0.6), script, vec![], Default::default()).await;
    let picks = r.arm.picks();
    assert_eq!(picks.len(), 1, "{:?}", r.trial.report);
    assert_eq!([picks[0][0], picks[0][1]], robot_xy(b), "picked with the nut's template, not the blur's");
    assert_eq!((r.trial.report.first_attempt_frame, r.trial.report.asymmetric_templates), (Some(2), 1));
    assert_eq!(r.detector.left(), 0);
    // The second frame's search starts afresh, not warm from the blur.
    let searches: Vec<_> = r
        .detector
        .asked
        .iter()
        .filter_map(|a| if let Asked::Template(t) = a { Some(t.latent) } else { None })
        .collect();
    assert_eq!(searches, vec![None, None]);
    // 0.6 is template mode's default; off, the blur's peak is picked on the first frame.
    assert_eq!(LoopConfig::new(Mode::Template).pick.min_template_symmetry(), 0.6);
    let r = run(config(0.0), vec![blur()], vec![], Default::default()).await;
    let picks = r.arm.picks();
    assert_eq!((picks.len(), r.trial.report.asymmetric_templates), (1, 0));
    assert_eq!([picks[0][0], picks[0][1]], robot_xy(a));
}

#[tokio::test]
async fn in_hybrid_mode_a_box_whose_own_template_is_not_point_symmetric_is_not_picked() {
    // Two accepted boxes: A's template, the better match, was fitted to a
    // blur (symmetry 0.4); B's to a nut (0.95).
    let (a, b) = ([200.0, 150.0], [420.0, 300.0]);
    let boxed = |grasp: [f32; 2], score: f32, symmetry: f32| api::RefinedDetection {
        bbox: [grasp[0] - 40.0, grasp[1] - 40.0, grasp[0] + 40.0, grasp[1] + 40.0],
        grasp_point: Some(grasp),
        seal_score: Some(0.99),
        template_symmetry: Some(symmetry),
        score,
        yolo_confidence: 0.9,
        accepted: true,
        latent: Some([1.0, 0.0, 0.0, 0.0]),
        ..Default::default()
    };
    let refined = || {
        Scripted::Refine(Ok(api::RefineResponse {
            detections: vec![boxed(a, 0.9, 0.4), boxed(b, 0.8, 0.95)],
            ..Default::default()
        }))
    };
    let config = |min| {
        policy(|p| {
            (p.mode, p.threshold, p.max_attempts, p.min_template_symmetry) =
                (Mode::Hybrid, Some(0.5), 1, Some(min))
        })
    };
    let r = run(config(0.6), vec![refined()], vec![], Default::default()).await;
    let picks = r.arm.picks();
    assert_eq!(picks.len(), 1, "{:?}", r.trial.report);
    assert_eq!([picks[0][0], picks[0][1]], robot_xy(b), "the nut's box, not the blur's");
    assert_eq!(r.trial.report.asymmetric_templates, 1);
    // Off (hybrid mode's default), the better match is picked.
    assert_eq!(LoopConfig::new(Mode::Hybrid).pick.min_template_symmetry(), 0.0);
    let r = run(config(0.0), vec![refined()], vec![], Default::default()).await;
    let picks = r.arm.picks();
    assert_eq!([picks[0][0], picks[0][1]], robot_xy(a));
    assert_eq!(r.trial.report.asymmetric_templates, 0);
}
