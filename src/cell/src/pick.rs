//! The pick loop (paper §4.1 and §4.2).
//!
//! Template mode: capture → `/v1/match` with the current latent → the best
//! detection ≥ threshold → pixel to robot → JUMP pick → place → again. When
//! nothing reaches the threshold (or every match fails the seal check:
//! another part over the grasp point) the cell asks `/v1/template` for a
//! new template on the same frame; after `halt_after` frames in a row below
//! threshold it halts, sweeping the pile in between when sweeps are on.
//! Hybrid mode sends `/v1/refine` and picks the best accepted box that
//! passes the seal check, at its template's grasp point. When no box can
//! be picked (YOLO proposes none, as once the nuts left are covered or
//! tilted, which it was trained to pass over, or every box fails the seal
//! check) and sweeps are left, it asks `/v1/template` for a full-frame
//! search warm from the last accepted box's latent; the peaks only aim
//! sweeps and are never picked.
//!
//! An answer is acted on only if its frame is younger than `max_frame_age`
//! and the arm has not moved since the frame was taken; a failed request is
//! retried with backoff and jitter, on a fresh frame once the old one is
//! stale. Every attempt is logged with t_sense, t_compute and t_robot.

use std::time::{Duration, Instant};

use image::GrayImage;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::calibration::Calibration;
use crate::camera::{crop, Camera, CameraError};
use crate::client::{latent_query, Backoff, ClientError, ServerClient};
use crate::dobot::RobotError;
use crate::record::{LabelBox, Recorder};
use crate::robot::Robot;
use crate::seal::{SealCalibration, SealFloor};
use crate::status::{CellState, StatusBoard};

/// Which of the paper's loops to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// §4.1: full-frame matching of an adaptive template.
    Template,
    /// §4.2: YOLO proposals refined by templates.
    Hybrid,
}

impl Mode {
    /// The paper's threshold for the mode (0.68 full frame, 0.5 hybrid).
    pub fn default_threshold(self) -> f32 {
        match self {
            Mode::Template => 0.68,
            Mode::Hybrid => 0.5,
        }
    }

    /// The mode's name.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Template => "template",
            Mode::Hybrid => "hybrid",
        }
    }
}

/// Tells the loop how a pick went. In the simulator the bin knows; on a
/// real cell without a sensor the outcome stays unverified for review.
pub trait PickJudge: Send {
    /// The outcome of the pick just made: `Some(success)`, or `None` when unknown.
    fn outcome(&mut self) -> Option<(bool, String)>;
    /// `(moved to the container, initially in the bin)`, when known.
    fn cleared(&self) -> Option<(usize, usize)>;
}

/// A judge that knows nothing: outcomes await a person's review.
#[derive(Debug, Default)]
pub struct Unverified;

impl PickJudge for Unverified {
    fn outcome(&mut self) -> Option<(bool, String)> {
        None
    }
    fn cleared(&self) -> Option<(usize, usize)> {
        None
    }
}

/// Settings of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopConfig {
    /// Template or hybrid.
    pub mode: Mode,
    /// Score a detection needs to be picked.
    pub threshold: f32,
    /// Frames in a row below threshold before halting (the paper's 5).
    pub halt_after: u32,
    /// Most pick attempts per trial.
    pub max_attempts: u32,
    /// Template-update strategy when the score drops (`cem`, `cem_warm`, `linear:N`).
    pub update_strategy: String,
    /// Hybrid-mode refine strategy (`cem_warm`, `cem`, `reconstruction`, `none`).
    pub refine_strategy: String,
    /// Pick height, robot z mm (a fixed table-plane Z; no depth).
    pub pick_z_mm: f64,
    /// Where parts go: x, y, z, r.
    pub place: [f64; 4],
    /// Workspace crop of the camera frame `[x, y, width, height]`.
    pub crop: Option<[u32; 4]>,
    /// Oldest a frame may be when its answer is acted on.
    pub max_frame_age: Duration,
    /// Retry delays after a server failure.
    pub backoff: Backoff,
    /// Longest the loop waits for the server before failing the trial.
    pub server_patience: Duration,
    /// Camera errors in a row before stopping.
    pub camera_retries: u32,
    /// Pause between camera retries.
    pub camera_retry_delay: Duration,
    /// Robot time is multiplied by this for picks per hour (a simulated arm
    /// running N times faster than real reports with N).
    pub robot_time_scale: f64,
    /// Seed of the server's CEM (reproducible trials), if any.
    pub seed: Option<u64>,
    /// Pass over candidates this close (pixels) to a spot where an attempt
    /// failed within the last `avoid_repeat_frames` frames.
    pub avoid_repeat_px: f32,
    /// How many frames a failed spot is passed over (0: never, the paper's loop).
    pub avoid_repeat_frames: u64,
    /// After this many frames in a row below threshold, sweep the tool
    /// through the strongest weak match to spread the pile (0: never).
    pub sweep_after: u32,
    /// Most sweeps per trial (0: the paper's loop, which only halts).
    pub max_sweeps: u32,
    /// Length of a sweep stroke, mm.
    pub sweep_length_mm: f64,
    /// After this many failed attempts at one spot (within
    /// `avoid_repeat_px`) since the last sweep, pass over it until the pile
    /// changes: a part that keeps its high score but cannot be grasped would
    /// otherwise take every attempt left (0: never, the paper's loop).
    pub stuck_after: u32,
    /// Seal score a candidate needs to be picked, in either mode (0: off,
    /// the paper's loop); see [`MIN_SEAL_SCORE`]. With `calibrate_seal`
    /// the floor is measured instead, and this is the highest it may be.
    pub min_seal_score: f32,
    /// Set the seal floor from this trial's first frames
    /// ([`crate::seal`]) rather than to `min_seal_score`.
    pub calibrate_seal: bool,
    /// The calibrated floor's margin ([`crate::seal::DEFAULT_MARGIN`]).
    pub seal_margin: f32,
    /// The frame's pixels per millimetre, sent so the server matches at the
    /// right scale; `None`: measured from the calibration.
    pub pixels_per_mm: Option<f64>,
}

/// The default seal score a candidate needs. Chosen by running 3 trials ×
/// 3 conditions on tuning seeds 300 000–300 002 (away from the
/// evaluation's) at 0.9 and at 0.95: both cleared every bin, with success
/// 86–95 % at 0.9 and 94–98 % at 0.95. (The first look at seal scores, which
/// found the check, used evaluation seeds: at 0.9 it kept 196 of 201
/// successful picks and passed over 29 of 37 covered nuts.) Without the
/// check, a part over the grasp point or a nut tilted too far to seal was
/// the main cause of failed picks.
pub const MIN_SEAL_SCORE: f32 = 0.95;

/// Where attempts failed: the loop passes over a spot for
/// `avoid_repeat_frames` frames after any failed attempt there (retry
/// memory), and until the pile changes (a sweep) once `stuck_after`
/// attempts there have failed (a stuck spot).
#[derive(Debug, Clone)]
pub struct SpotMemory {
    radius: f32,
    window: u64,
    stuck_after: u32,
    /// Recent failed attempts: (pixel, frame).
    missed: Vec<([f32; 2], u64)>,
    /// Failed attempts per spot since the last sweep.
    failures: Vec<([f32; 2], u32)>,
}

impl SpotMemory {
    /// Empty memory with `config`'s radius, window and stuck count.
    pub fn new(config: &LoopConfig) -> Self {
        Self {
            radius: config.avoid_repeat_px,
            window: config.avoid_repeat_frames,
            stuck_after: config.stuck_after,
            missed: Vec::new(),
            failures: Vec::new(),
        }
    }

    fn near(&self, a: [f32; 2], b: [f32; 2]) -> bool {
        (a[0] - b[0]).hypot(a[1] - b[1]) <= self.radius
    }

    /// Notes an attempt at `at` on frame `seq` and its outcome (`success`,
    /// `failure`, `unverified`, `robot_error`). Only a judged `failure`
    /// counts towards a stuck spot; a success there forgets the spot.
    pub fn attempted(&mut self, at: [f32; 2], seq: u64, outcome: &str) {
        if outcome != "success" && self.window > 0 {
            self.missed.push((at, seq));
        }
        if self.stuck_after == 0 {
            return;
        }
        let spot = self.failures.iter().position(|(m, _)| self.near(*m, at));
        match (spot, outcome) {
            (Some(i), "failure") => self.failures[i].1 += 1,
            (None, "failure") => self.failures.push((at, 1)),
            (Some(i), "success") => {
                self.failures.swap_remove(i);
            }
            _ => {}
        }
    }

    /// Drops failed attempts older than the window, as of frame `now`.
    pub fn forget_old(&mut self, now: u64) {
        let window = self.window;
        self.missed.retain(|(_, seq)| now.saturating_sub(*seq) <= window);
    }

    /// Whether a candidate at `center` is passed over.
    pub fn passes_over(&self, center: [f32; 2]) -> bool {
        self.missed.iter().any(|(m, _)| self.near(*m, center))
            || (self.stuck_after > 0
                && self.failures.iter().any(|(m, n)| *n >= self.stuck_after && self.near(*m, center)))
    }

    /// The pile has changed (a sweep): stuck spots get another chance.
    pub fn pile_changed(&mut self) {
        self.failures.clear();
    }
}

/// Pixels per millimetre of the shipped templates (the manifest's
/// `template_pixels_per_mm`); frames this close to it go unscaled.
pub const TEMPLATE_PIXELS_PER_MM: f64 = 3.4;

/// Relative scale difference under which a frame is sent unscaled.
pub const SCALE_SNAP: f64 = 0.02;

/// The pixels per millimetre a cell sends for the server to scale its
/// templates by: `configured` when set, else the calibration's; `None`
/// (the templates' own scale) for one within [`SCALE_SNAP`] of the
/// templates' pixels per millimetre, where resampling would only soften
/// the frame, or for one that is not a positive number.
pub fn pixels_per_mm_to_send(configured: Option<f64>, calibrated: f64) -> Option<f64> {
    let ppm = configured.unwrap_or(calibrated);
    let near = (ppm / TEMPLATE_PIXELS_PER_MM - 1.0).abs() <= SCALE_SNAP;
    (ppm.is_finite() && ppm > 0.0 && !near).then_some(ppm)
}

/// How many of the strongest weak matches successive sweeps aim at in turn.
pub const SWEEP_AIMS: usize = 3;

/// Weak peaks down to this score come back with an answer, to aim sweeps.
pub const SWEEP_HINT_SCORE: f32 = 0.3;

impl LoopConfig {
    /// The loop's defaults for `mode`: what a default cell configuration
    /// gives ([`crate::config::CellConfig::loop_config`], so the defaults
    /// live in one place), with robot time unscaled. They include our four
    /// additions to the paper's loop; [`LoopConfig::paper_loop`] removes them.
    pub fn new(mode: Mode) -> Self {
        let mut config = crate::config::CellConfig::default();
        config.pick.mode = mode;
        Self { robot_time_scale: 1.0, ..config.loop_config() }
    }

    /// The paper's loop as written: no retry memory, no stuck spots, no
    /// sweeps and no seal check.
    pub fn paper_loop(self) -> Self {
        Self {
            avoid_repeat_frames: 0,
            stuck_after: 0,
            max_sweeps: 0,
            min_seal_score: 0.0,
            calibrate_seal: false,
            ..self
        }
    }

    /// How the seal floor is set.
    pub fn seal_mode(&self) -> SealFloor {
        match (self.min_seal_score > 0.0, self.calibrate_seal) {
            (false, _) => SealFloor::Off,
            (true, false) => SealFloor::Fixed(self.min_seal_score),
            (true, true) => SealFloor::Calibrated { margin: self.seal_margin, at_most: self.min_seal_score },
        }
    }
}

/// Why a trial stopped early.
#[derive(Debug, Error)]
pub enum CellError {
    /// The camera kept failing.
    #[error("camera failed {attempts} times in a row, last: {last}")]
    Camera {
        /// Failures in a row.
        attempts: u32,
        /// The last error.
        last: CameraError,
    },
    /// The arm failed; it was stopped.
    #[error("arm: {0} (motion stopped)")]
    Robot(RobotError),
    /// The server rejected a request (a configuration error) or stayed away too long.
    #[error("server: {0}")]
    Server(ClientError),
    /// The frame is not the size the calibration was made for.
    #[error("the workspace image is {got:?} but the calibration was made for {want:?}: check camera.crop or recalibrate")]
    FrameSize {
        /// Width and height of the (cropped) frame.
        got: [u32; 2],
        /// The calibration's image size.
        want: [u32; 2],
    },
    /// Records could not be written.
    #[error("recording: {0}")]
    Record(#[from] std::io::Error),
}

/// One candidate grasp from the server's answer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    /// Grasp pixel in the workspace image.
    pub center: [f32; 2],
    /// Box `[x1, y1, x2, y2]`.
    pub bbox: [f32; 4],
    /// Match (template) or combined (hybrid) score.
    pub score: f32,
    /// The match's score over the cup's seal disk (from servers that
    /// report it).
    pub seal_score: Option<f32>,
}

impl Candidate {
    /// A full-frame matching peak as a candidate, at its own score.
    fn from_peak(p: &api::MatchPeak) -> Self {
        Self { center: p.center, bbox: p.bbox, score: p.score, seal_score: p.seal_score }
    }

    /// Whether the loop may pick it: its score reaches `threshold` and its
    /// seal score (when the server reports one) reaches `min_seal_score`
    /// (0 or less: no seal check).
    pub fn pickable(&self, threshold: f32, min_seal_score: f32) -> bool {
        let sealed = min_seal_score <= 0.0 || self.seal_score.is_none_or(|s| s >= min_seal_score);
        self.score >= threshold && sealed
    }
}

/// What the server said about one frame.
#[derive(Debug, Clone, Serialize)]
pub struct Answer {
    /// Candidates, best first.
    pub candidates: Vec<Candidate>,
    /// The template after this frame (template mode).
    pub latent: Option<api::Latent>,
    /// Whether a template update was asked for.
    pub updated: bool,
    /// Best match score anywhere in the frame (template mode).
    pub best_score: Option<f32>,
    /// Server-side compute time, ms (sum over the requests).
    pub server_ms: f64,
}

/// One pick attempt, as `attempts.jsonl` records it.
#[derive(Debug, Clone, Serialize)]
pub struct AttemptRecord {
    /// Trial id.
    pub trial: String,
    /// Attempt number, from 1.
    pub attempt: u64,
    /// The frame it acted on.
    pub frame_seq: u64,
    /// Seconds capturing (and cropping) the frame.
    pub t_sense: f64,
    /// Seconds from the frame to the chosen target (server and retries).
    pub t_compute: f64,
    /// Seconds of arm motion (scaled by `robot_time_scale`).
    pub t_robot: f64,
    /// Age of the frame when the arm was sent, seconds.
    pub frame_age: f64,
    /// `success`, `failure`, `unverified` or `robot_error`.
    pub outcome: String,
    /// The judge's words.
    pub detail: String,
    /// The chosen candidate's score and those of the others.
    pub scores: Vec<f32>,
    /// Grasp pixel.
    pub pixel: [f32; 2],
    /// Robot target x, y, z (mm).
    pub target_mm: [f64; 3],
    /// The template in use (template mode).
    pub latent: Option<api::Latent>,
    /// Whether this frame needed a template update.
    pub updated: bool,
}

/// A trial's figures.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrialReport {
    /// Trial id.
    pub trial: String,
    /// `template` or `hybrid`.
    pub mode: String,
    /// Why it ended.
    pub stopped: String,
    /// Pick attempts.
    pub attempts: u64,
    /// Successful picks.
    pub successes: u64,
    /// Attempts with no known outcome.
    pub unverified: u64,
    /// successes / attempts (verified ones).
    pub success_rate: Option<f64>,
    /// Objects moved to the container / objects initially in the bin, percent.
    pub percent_cleared: Option<f64>,
    /// Successful picks per hour of sensing + computation + robot motion.
    pub picks_per_hour: Option<f64>,
    /// Frames captured.
    pub frames: u64,
    /// Template updates asked for.
    pub template_updates: u64,
    /// Answers discarded as stale.
    pub stale_discarded: u64,
    /// Requests retried.
    pub server_retries: u64,
    /// Targets refused by the calibration.
    pub refused_targets: u64,
    /// Sweeps made to spread a pile.
    pub sweeps: u64,
    /// The frame the first pick attempt acted on (1 = the first frame).
    #[serde(default)]
    pub first_attempt_frame: Option<u64>,
    /// Total sensing seconds.
    pub t_sense_s: f64,
    /// Total computation seconds.
    pub t_compute_s: f64,
    /// Total robot seconds (scaled).
    pub t_robot_s: f64,
    /// Wall-clock seconds of the trial as run.
    pub wall_s: f64,
}

/// A finished trial: its figures, and the error that stopped it, if any.
#[derive(Debug)]
pub struct Trial {
    /// What was done.
    pub report: TrialReport,
    /// Why it stopped early, if it did.
    pub error: Option<CellError>,
}

/// The pick loop over a camera, an arm and the server.
pub struct PickLoop<C, R> {
    /// Settings.
    pub config: LoopConfig,
    camera: C,
    robot: R,
    server: ServerClient,
    calibration: Calibration,
    judge: Box<dyn PickJudge>,
    recorder: Option<Recorder>,
    status: StatusBoard,
    trial: String,
    latent: Option<api::Latent>,
    motion_epoch: u64,
    seq: u64,
    spots: SpotMemory,
    /// What free nuts seal at on this cell, from the trial's first frames.
    seal_calibration: SealCalibration,
    /// Sweeps made this trial (the report's count, kept here because the
    /// seal floor and the hybrid fallback read it mid-trial).
    sweeps: u64,
    rng: rand_chacha::ChaCha8Rng,
}

/// A captured workspace frame.
struct Frame {
    seq: u64,
    image: GrayImage,
    captured_at: Instant,
    motion_epoch: u64,
    t_sense: f64,
}

enum Asked {
    Answer(Answer),
    Stale,
}

impl<C: Camera, R: Robot> PickLoop<C, R> {
    /// A loop; `recorder` keeps the data-engine records when given.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        config: LoopConfig,
        camera: C,
        robot: R,
        server: ServerClient,
        calibration: Calibration,
        judge: Box<dyn PickJudge>,
        recorder: Option<Recorder>,
        status: StatusBoard,
        trial: String,
    ) -> Self {
        let rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed.unwrap_or(0) ^ 0xb4c0ff);
        let spots = SpotMemory::new(&config);
        Self {
            config,
            camera,
            robot,
            server,
            calibration,
            judge,
            recorder,
            status,
            trial,
            latent: None,
            motion_epoch: 0,
            seq: 0,
            spots,
            seal_calibration: SealCalibration::default(),
            sweeps: 0,
            rng,
        }
    }

    /// Gives back the camera and the arm.
    pub fn into_parts(self) -> (C, R) {
        (self.camera, self.robot)
    }

    fn update_status(&self, f: impl FnOnce(&mut crate::status::CellStatus)) {
        if let Ok(mut s) = self.status.lock() {
            f(&mut s);
        }
    }

    async fn capture(&mut self) -> Result<Frame, CellError> {
        let mut failures = 0;
        loop {
            let started = Instant::now();
            let result = self.camera.capture().and_then(|f| match self.config.crop {
                Some(rect) => crop(&f, rect),
                None => Ok(f),
            });
            match result {
                Ok(image) => {
                    let got = [image.width(), image.height()];
                    if got != self.calibration.image_size {
                        return Err(CellError::FrameSize { got, want: self.calibration.image_size });
                    }
                    self.seq += 1;
                    let seq = self.seq;
                    self.update_status(|s| s.frames = seq);
                    return Ok(Frame {
                        seq,
                        image,
                        captured_at: Instant::now(),
                        motion_epoch: self.motion_epoch,
                        t_sense: started.elapsed().as_secs_f64(),
                    });
                }
                Err(e) => {
                    failures += 1;
                    let message = e.to_string();
                    self.update_status(|s| {
                        s.camera_errors += 1;
                        s.last_error = Some(message);
                    });
                    let give_up =
                        failures > self.config.camera_retries || matches!(e, CameraError::Exhausted(_));
                    if give_up {
                        return Err(CellError::Camera { attempts: failures, last: e });
                    }
                    tracing::warn!("camera: {e}; retrying");
                    tokio::time::sleep(self.config.camera_retry_delay).await;
                }
            }
        }
    }

    /// Whether this trial may still sweep the pile (`max_sweeps` not reached).
    fn sweeps_left(&self) -> bool {
        self.sweeps < u64::from(self.config.max_sweeps)
    }

    /// The seal score a candidate needs now, judging a frame whose
    /// candidates are `candidates`: the configured or calibrated floor
    /// while a sweep can still change the pile, then none (a nut the check
    /// passes over, such as one lit oddly against the wall, is tried rather
    /// than left).
    fn seal_floor(&self, candidates: &[Candidate]) -> f32 {
        if !self.sweeps_left() {
            return 0.0;
        }
        self.seal_calibration.floor(self.config.seal_mode(), &self.seal_samples(candidates))
    }

    /// The seal scores of the candidates at or above the threshold.
    fn seal_samples(&self, candidates: &[Candidate]) -> Vec<f32> {
        candidates.iter().filter(|c| c.score >= self.config.threshold).filter_map(|c| c.seal_score).collect()
    }

    fn frame_query(&self) -> Vec<(&'static str, String)> {
        let mut q = Vec::new();
        if let Some(seed) = self.config.seed {
            q.push(("seed", (seed ^ self.seq).to_string()));
        }
        if let Some(ppm) = self.frame_pixels_per_mm() {
            q.push(("pixels_per_mm", format!("{ppm:.4}")));
        }
        q
    }

    /// The frame's pixels per millimetre for the server ([`pixels_per_mm_to_send`]).
    fn frame_pixels_per_mm(&self) -> Option<f64> {
        pixels_per_mm_to_send(self.config.pixels_per_mm, self.calibration.pixels_per_mm())
    }

    async fn query(&mut self, image: &GrayImage) -> Result<Answer, ClientError> {
        let threshold = self.config.threshold;
        // Weaker peaks come back too: they show where a pile is to sweep.
        let report_from =
            if self.config.max_sweeps > 0 { threshold.min(SWEEP_HINT_SCORE) } else { threshold };
        match self.config.mode {
            Mode::Hybrid => {
                let mut q = self.frame_query();
                q.push(("strategy", self.config.refine_strategy.clone()));
                q.push(("accept_threshold", threshold.to_string()));
                let r: api::RefineResponse = self.server.post_frame("/v1/refine", image, &q).await?;
                let mut candidates: Vec<Candidate> = r
                    .detections
                    .iter()
                    .filter(|d| d.accepted || self.config.max_sweeps > 0)
                    .map(|d| Candidate {
                        // The template's aligned centre where the server
                        // reports it, else the box's centre.
                        center: d
                            .grasp_point
                            .unwrap_or([(d.bbox[0] + d.bbox[2]) / 2.0, (d.bbox[1] + d.bbox[3]) / 2.0]),
                        bbox: d.bbox,
                        // A box the server did not accept never counts as above threshold.
                        score: if d.accepted { d.score } else { d.score.min(threshold - f32::EPSILON) },
                        seal_score: d.seal_score,
                    })
                    .collect();
                candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
                let best_score = candidates.first().map(|c| c.score);
                // The best accepted box's template: the warm start of a
                // search for sweep aims when no box can be picked.
                let latent = r
                    .detections
                    .iter()
                    .filter(|d| d.accepted)
                    .max_by(|a, b| a.score.total_cmp(&b.score))
                    .and_then(|d| d.latent)
                    .or(self.latent);
                let mut server_ms = r.timings.total_ms;
                let floor = self.seal_floor(&candidates);
                let pickable = candidates.iter().any(|c| c.pickable(threshold, floor));
                if !pickable && self.sweeps_left() {
                    // No box to pick: YOLO proposes none (the nuts left are
                    // covered or tilted, which it was trained to pass over)
                    // or every box fails the seal check. A full-frame
                    // template search shows where the nuts lie, so a sweep
                    // can free them; its peaks are aims only, never picks.
                    let aims = self.template_search(image, latent, SWEEP_HINT_SCORE).await?;
                    server_ms += aims.timings.total_ms;
                    candidates = aims
                        .detections
                        .iter()
                        .map(|p| Candidate {
                            score: p.score.min(threshold - f32::EPSILON),
                            ..Candidate::from_peak(p)
                        })
                        .collect();
                    return Ok(Answer {
                        candidates,
                        latent: Some(aims.latent),
                        updated: true,
                        best_score,
                        server_ms,
                    });
                }
                Ok(Answer { candidates, latent, updated: false, best_score, server_ms })
            }
            Mode::Template => {
                let peaks = |d: &[api::MatchPeak]| {
                    let mut c: Vec<Candidate> = d.iter().map(Candidate::from_peak).collect();
                    c.sort_by(|a, b| b.score.total_cmp(&a.score));
                    c
                };
                let mut server_ms = 0.0;
                if let Some(z) = self.latent {
                    let mut q = self.frame_query();
                    q.push(("latent", latent_query(&z)));
                    q.push(("threshold", report_from.to_string()));
                    let r: api::MatchResponse = self.server.post_frame("/v1/match", image, &q).await?;
                    server_ms += r.timings.total_ms;
                    // Keep the template while it finds something to pick;
                    // otherwise update it on this frame.
                    let candidates = peaks(&r.detections);
                    let floor = self.seal_floor(&candidates);
                    if candidates.iter().any(|c| c.pickable(threshold, floor)) {
                        return Ok(Answer {
                            candidates,
                            latent: Some(z),
                            updated: false,
                            best_score: Some(r.best_score),
                            server_ms,
                        });
                    }
                }
                let r = self.template_search(image, self.latent, report_from).await?;
                server_ms += r.timings.total_ms;
                Ok(Answer {
                    candidates: peaks(&r.detections),
                    latent: Some(r.latent),
                    updated: true,
                    best_score: Some(r.best_score),
                    server_ms,
                })
            }
        }
    }

    /// A template update on `image` (`/v1/template` with the configured
    /// strategy, warm from `latent` for `cem_warm`), reporting its peaks
    /// from `report_from`. (`&mut self`: the loop holds a judge that is
    /// `Send` but not `Sync`, so its futures may not share `&self`.)
    async fn template_search(
        &mut self,
        image: &GrayImage,
        latent: Option<api::Latent>,
        report_from: f32,
    ) -> Result<api::TemplateResponse, ClientError> {
        let mut q = self.frame_query();
        q.push(("strategy", self.config.update_strategy.clone()));
        q.push(("threshold", report_from.to_string()));
        if let (Some(z), "cem_warm") = (latent, self.config.update_strategy.as_str()) {
            q.push(("latent", latent_query(&z)));
        }
        let r: api::TemplateResponse = self.server.post_frame("/v1/template", image, &q).await?;
        self.update_status(|s| s.template_updates += 1);
        Ok(r)
    }

    /// Asks the server about `frame`, retrying with backoff; `Stale` once
    /// the frame is too old to act on.
    async fn ask(&mut self, frame: &Frame) -> Result<Asked, CellError> {
        let mut attempt = 0u32;
        let waiting_since = Instant::now();
        loop {
            match self.query(&frame.image).await {
                Ok(answer) => {
                    self.update_status(|s| {
                        s.server_up = true;
                        if s.state == CellState::WaitingForServer {
                            s.state = CellState::Running;
                        }
                    });
                    return Ok(Asked::Answer(answer));
                }
                Err(e) if e.retryable() => {
                    let message = e.to_string();
                    self.update_status(|s| {
                        s.server_up = false;
                        s.server_retries += 1;
                        s.state = CellState::WaitingForServer;
                        s.last_error = Some(message);
                    });
                    if waiting_since.elapsed() > self.config.server_patience {
                        return Err(CellError::Server(e));
                    }
                    let delay = self.config.backoff.delay(attempt, &mut self.rng);
                    tracing::warn!(retry_in_ms = delay.as_millis() as u64, "{e}");
                    tokio::time::sleep(delay).await;
                    attempt += 1;
                    if frame.captured_at.elapsed() > self.config.max_frame_age {
                        return Ok(Asked::Stale);
                    }
                }
                Err(e) => return Err(CellError::Server(e)),
            }
        }
    }

    fn record_frame(
        &mut self,
        frame: &Frame,
        answer: &Answer,
        chosen: Option<usize>,
        outcome: &str,
    ) -> Result<(), CellError> {
        let Some(recorder) = self.recorder.as_mut() else { return Ok(()) };
        let accepted: Vec<LabelBox> = answer
            .candidates
            .iter()
            .filter(|c| c.score >= self.config.threshold)
            .map(|c| LabelBox { bbox: c.bbox, score: c.score })
            .collect();
        let line = serde_json::json!({
            "trial": self.trial,
            "seq": frame.seq,
            "image": format!("images/{:06}.png", frame.seq),
            "mode": self.config.mode.name(),
            "threshold": self.config.threshold,
            "answer": answer,
            "chosen": chosen,
            "outcome": outcome,
            "reviewed": false,
        });
        recorder.frame(frame.seq, &frame.image, &accepted, &line)?;
        Ok(())
    }

    /// The best candidate above threshold whose target the calibration
    /// accepts, passing over spots where one of the last attempts did not
    /// succeed: a covered or stuck part keeps its high score, and trying
    /// the next one first often frees it. Candidates whose seal score is
    /// below `min_seal_score` (another part over the grasp point) are passed
    /// over too. A frame whose only candidates are such spots counts as
    /// below threshold.
    fn choose(&mut self, answer: &Answer, report: &mut TrialReport) -> Option<(usize, [f64; 3])> {
        self.spots.forget_old(self.seq);
        let spots = &self.spots;
        let near_miss = |c: &Candidate| spots.passes_over(c.center);
        let floor = self.seal_floor(&answer.candidates);
        let above: Vec<(usize, Candidate)> = answer
            .candidates
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, c)| c.pickable(self.config.threshold, floor))
            .collect();
        let mut refused = 0;
        let mut pick = None;
        for (i, c) in above.iter().filter(|(_, c)| !near_miss(c)) {
            match self
                .calibration
                .target([f64::from(c.center[0]), f64::from(c.center[1])], self.config.pick_z_mm)
            {
                Ok(t) => {
                    pick = Some((*i, t));
                    break;
                }
                Err(e) => {
                    refused += 1;
                    tracing::info!("target refused: {e}");
                }
            }
        }
        report.refused_targets += refused;
        self.update_status(|s| s.refused_targets += refused);
        pick
    }

    /// A sweep stroke through one of the [`SWEEP_AIMS`] strongest weak
    /// matches, taken in turn (a part against the wall may not move, and
    /// the next one gets its turn): `sweep_length_mm` long, turned 67° more
    /// each time, shortened until both ends lie in the calibrated
    /// workspace, or else from the match towards the middle of the
    /// workspace. `None` when there is nothing to aim at.
    fn sweep_stroke(&self, answer: &Answer, done: u64) -> Option<([f64; 3], [f64; 3])> {
        let aims = answer.candidates.len().min(SWEEP_AIMS);
        let aim = answer.candidates.get(done as usize % aims.max(1))?;
        let [cx, cy] = self.calibration.pixel_to_robot([f64::from(aim.center[0]), f64::from(aim.center[1])]);
        let angle = (done as f64 * 67.0).to_radians();
        let z = self.config.pick_z_mm;
        let mut half = self.config.sweep_length_mm / 2.0;
        while half >= 5.0 {
            let from = [cx - half * angle.cos(), cy - half * angle.sin(), z];
            let to = [cx + half * angle.cos(), cy + half * angle.sin(), z];
            if self.calibration.check(from[0], from[1], z).is_ok()
                && self.calibration.check(to[0], to[1], z).is_ok()
            {
                return Some((from, to));
            }
            half *= 0.7;
        }
        // Near the wall: push from the aim point towards the middle of the workspace.
        let ws = &self.calibration.workspace_mm;
        let n = ws.len().max(1) as f64;
        let (mx, my) = ws.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0] / n, b + p[1] / n));
        let (dx, dy) = (mx - cx, my - cy);
        let d = dx.hypot(dy);
        if d < 1e-6 {
            return None;
        }
        let length = self.config.sweep_length_mm.min(d);
        let to = [cx + dx / d * length, cy + dy / d * length, z];
        let from = [cx, cy, z];
        (self.calibration.check(from[0], from[1], z).is_ok()
            && self.calibration.check(to[0], to[1], z).is_ok())
        .then_some((from, to))
    }

    /// Prepares the arm and runs one trial until the halt rule, the attempt
    /// limit or an error; the report covers what was done either way.
    pub async fn run(&mut self) -> Trial {
        let started = Instant::now();
        self.sweeps = 0;
        self.seal_calibration = SealCalibration::default();
        self.update_status(|s| {
            s.state = CellState::Starting;
            s.mode = self.config.mode.name().into();
            s.trial = self.trial.clone();
        });
        let mut startup_error = self.robot.prepare().await.err().map(CellError::Robot);
        self.update_status(|s| s.state = CellState::Running);
        let mut report = TrialReport {
            trial: self.trial.clone(),
            mode: self.config.mode.name().into(),
            stopped: String::new(),
            attempts: 0,
            successes: 0,
            unverified: 0,
            success_rate: None,
            percent_cleared: None,
            picks_per_hour: None,
            frames: 0,
            template_updates: 0,
            stale_discarded: 0,
            server_retries: 0,
            refused_targets: 0,
            sweeps: 0,
            first_attempt_frame: None,
            t_sense_s: 0.0,
            t_compute_s: 0.0,
            t_robot_s: 0.0,
            wall_s: 0.0,
        };
        let mut below = 0u32;
        let result = loop {
            if let Some(e) = startup_error.take() {
                break Err(e);
            }
            if report.attempts >= u64::from(self.config.max_attempts) {
                break Ok(format!("attempt limit {}", self.config.max_attempts));
            }
            let frame = match self.capture().await {
                Ok(f) => f,
                Err(e) => break Err(e),
            };
            report.t_sense_s += frame.t_sense;
            let compute_started = Instant::now();
            let answer = match self.ask(&frame).await {
                Ok(Asked::Answer(a)) => a,
                Ok(Asked::Stale) => {
                    report.stale_discarded += 1;
                    report.t_compute_s += compute_started.elapsed().as_secs_f64();
                    self.update_status(|s| s.stale_discarded += 1);
                    continue;
                }
                Err(e) => break Err(e),
            };
            if answer.latent.is_some() {
                self.latent = answer.latent;
            }
            // Frames answered by a template search for sweep aims carry no
            // pick candidates and say nothing of how free nuts seal.
            if !(self.config.mode == Mode::Hybrid && answer.updated) {
                let seals = self.seal_samples(&answer.candidates);
                self.seal_calibration.observe(&seals);
            }
            let best = answer.best_score;
            self.update_status(|s| {
                s.latent = self.latent;
                s.last_best_score = best;
            });
            // The best candidate above threshold whose target the calibration accepts.
            let chosen = self.choose(&answer, &mut report);
            let t_compute = compute_started.elapsed().as_secs_f64();
            report.t_compute_s += t_compute;
            let Some((index, target)) = chosen else {
                below += 1;
                self.update_status(|s| s.consecutive_below = below);
                if let Err(e) = self.record_frame(&frame, &answer, None, "none_above_threshold") {
                    break Err(e);
                }
                if below >= self.config.halt_after {
                    break Ok(format!("{below} frames in a row below threshold"));
                }
                let due = self.config.sweep_after > 0 && below.is_multiple_of(self.config.sweep_after);
                if due && self.sweeps_left() {
                    if let Some((from, to)) = self.sweep_stroke(&answer, self.sweeps) {
                        self.motion_epoch += 1;
                        let robot_started = Instant::now();
                        let swept = self.robot.sweep(from, to).await;
                        report.t_robot_s +=
                            robot_started.elapsed().as_secs_f64() * self.config.robot_time_scale;
                        self.sweeps += 1;
                        self.spots.pile_changed();
                        // A new pile: the halt rule counts its frames afresh.
                        below = 0;
                        if let Err(e) = swept {
                            if let Err(stop) = self.robot.stop().await {
                                tracing::error!("could not stop the arm: {stop}");
                            }
                            break Err(CellError::Robot(e));
                        }
                        tracing::info!(?from, ?to, "swept the pile");
                    }
                }
                continue;
            };
            below = 0;
            // Never act on a stale frame.
            let age = frame.captured_at.elapsed();
            if age > self.config.max_frame_age || frame.motion_epoch != self.motion_epoch {
                report.stale_discarded += 1;
                self.update_status(|s| s.stale_discarded += 1);
                continue;
            }
            let candidate = answer.candidates[index];
            self.motion_epoch += 1;
            let robot_started = Instant::now();
            let moved = self.robot.pick_and_place(target, self.config.place).await;
            let t_robot = robot_started.elapsed().as_secs_f64() * self.config.robot_time_scale;
            report.t_robot_s += t_robot;
            report.attempts += 1;
            report.first_attempt_frame.get_or_insert(frame.seq);
            let (outcome, detail) = match &moved {
                Err(e) => ("robot_error".to_string(), e.to_string()),
                Ok(()) => match self.judge.outcome() {
                    Some((true, d)) => ("success".into(), d),
                    Some((false, d)) => ("failure".into(), d),
                    None => ("unverified".into(), "no grasp sensor: awaiting review".into()),
                },
            };
            self.spots.attempted(candidate.center, frame.seq, &outcome);
            match outcome.as_str() {
                "success" => report.successes += 1,
                "unverified" => report.unverified += 1,
                _ => {}
            }
            let record = AttemptRecord {
                trial: self.trial.clone(),
                attempt: report.attempts,
                frame_seq: frame.seq,
                t_sense: frame.t_sense,
                t_compute,
                t_robot,
                frame_age: age.as_secs_f64(),
                outcome: outcome.clone(),
                detail,
                scores: answer.candidates.iter().map(|c| c.score).collect(),
                pixel: candidate.center,
                target_mm: target,
                latent: self.latent,
                updated: answer.updated,
            };
            let (attempts, successes) = (report.attempts, report.successes);
            self.update_status(|s| {
                s.attempts = attempts;
                s.successes = successes;
                s.consecutive_below = 0;
            });
            if let Err(e) = self.record_frame(&frame, &answer, Some(index), &outcome) {
                break Err(e);
            }
            if let Some(r) = self.recorder.as_mut() {
                if let Err(e) = r.attempt(&record) {
                    break Err(e.into());
                }
            }
            if let Err(e) = moved {
                // Stop the arm where it is; a second failure is only logged.
                if let Err(stop) = self.robot.stop().await {
                    tracing::error!("could not stop the arm: {stop}");
                }
                break Err(CellError::Robot(e));
            }
        };
        report.frames = self.seq;
        report.sweeps = self.sweeps;
        if let Ok(s) = self.status.lock() {
            report.template_updates = s.template_updates;
            report.server_retries = s.server_retries;
        }
        let verified = report.attempts - report.unverified;
        report.success_rate = (verified > 0).then(|| report.successes as f64 / verified as f64);
        report.percent_cleared =
            self.judge.cleared().filter(|(_, n)| *n > 0).map(|(moved, n)| 100.0 * moved as f64 / n as f64);
        let cycle_hours = (report.t_sense_s + report.t_compute_s + report.t_robot_s) / 3600.0;
        report.picks_per_hour = (cycle_hours > 0.0).then(|| report.successes as f64 / cycle_hours);
        report.wall_s = started.elapsed().as_secs_f64();
        let failed = result.is_err();
        report.stopped = match &result {
            Ok(reason) => reason.clone(),
            Err(e) => e.to_string(),
        };
        self.update_status(|s| {
            s.state = if failed { CellState::Failed } else { CellState::Halted };
            if failed {
                s.last_error = Some(report.stopped.clone());
            }
        });
        let mut error = result.err();
        if let Some(r) = self.recorder.as_mut() {
            if let Err(e) = r.finish(&report) {
                error.get_or_insert(CellError::Record(e));
            }
        }
        Trial { report, error }
    }
}

#[cfg(test)]
mod spot_tests {
    use super::*;

    #[test]
    fn the_frame_scale_is_sent_unless_it_is_the_templates_own() {
        assert_eq!(pixels_per_mm_to_send(None, 3.4), None);
        assert_eq!(pixels_per_mm_to_send(None, 3.45), None, "within 2 %");
        assert_eq!(pixels_per_mm_to_send(None, 2.9), Some(2.9));
        assert_eq!(pixels_per_mm_to_send(Some(4.0), 3.4), Some(4.0), "the configured value wins");
        assert_eq!(pixels_per_mm_to_send(None, 0.0), None, "a degenerate calibration sends nothing");
        assert_eq!(pixels_per_mm_to_send(Some(f64::NAN), 3.0), None);
    }

    #[test]
    fn a_candidate_needs_its_score_and_its_seal() {
        let c = |score, seal_score| Candidate { center: [0.0; 2], bbox: [0.0; 4], score, seal_score };
        assert!(c(0.9, Some(0.97)).pickable(0.68, 0.95));
        assert!(!c(0.9, Some(0.80)).pickable(0.68, 0.95), "another part over the grasp point");
        assert!(!c(0.6, Some(0.99)).pickable(0.68, 0.95), "below threshold");
        assert!(c(0.9, None).pickable(0.68, 0.95), "a server that reports no seal score");
        assert!(c(0.9, Some(-0.2)).pickable(0.68, 0.0), "0 turns the check off");
    }

    fn memory(window: u64, stuck_after: u32) -> SpotMemory {
        SpotMemory::new(&LoopConfig {
            avoid_repeat_px: 15.0,
            avoid_repeat_frames: window,
            stuck_after,
            ..LoopConfig::new(Mode::Template)
        })
    }

    #[test]
    fn a_failed_spot_is_passed_over_for_the_window_only() {
        let mut m = memory(3, 0);
        m.attempted([100.0, 100.0], 1, "failure");
        m.forget_old(4);
        assert!(m.passes_over([110.0, 105.0]), "within 15 px and 3 frames");
        assert!(!m.passes_over([120.0, 100.0]), "20 px away");
        m.forget_old(5);
        assert!(!m.passes_over([100.0, 100.0]), "the window has passed");
    }

    #[test]
    fn a_spot_that_keeps_failing_waits_for_the_pile_to_change() {
        let mut m = memory(0, 3);
        for seq in 1..=2 {
            m.attempted([200.0, 50.0], seq, "failure");
            assert!(!m.passes_over([200.0, 50.0]), "not stuck after {seq}");
        }
        m.attempted([204.0, 52.0], 3, "failure");
        m.forget_old(100);
        assert!(m.passes_over([201.0, 49.0]), "stuck after 3 failures, however old");
        m.pile_changed();
        assert!(!m.passes_over([201.0, 49.0]), "a sweep gives it another chance");
    }

    #[test]
    fn only_judged_failures_count_and_a_success_forgets_the_spot() {
        let mut m = memory(0, 2);
        m.attempted([10.0, 10.0], 1, "unverified");
        m.attempted([10.0, 10.0], 2, "robot_error");
        assert!(!m.passes_over([10.0, 10.0]));
        m.attempted([10.0, 10.0], 3, "failure");
        m.attempted([10.0, 10.0], 4, "success");
        m.attempted([10.0, 10.0], 5, "failure");
        assert!(!m.passes_over([10.0, 10.0]), "the count restarted after the success");
        assert!(!memory(0, 0).passes_over([10.0, 10.0]));
    }
}
