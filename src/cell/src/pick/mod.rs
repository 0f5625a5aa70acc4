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
//!
//! The module's parts: [`config`] the settings, `sense` the frames (both
//! eyes when heights are measured), `ask` what is sent and how answers
//! become candidates, `policy` which candidate is picked, `sweep` where
//! a sweep goes, [`height`] the order and Z of candidates from the stereo pair,
//! [`report`] the records and figures. The loop reaches the
//! server through [`Detector`], so the policy can be tested against a
//! [`crate::detector::ScriptedDetector`] without a server or models.

mod ask;
pub mod config;
pub mod height;
pub mod mode;
mod policy;
pub mod report;
mod sense;
mod sweep;

use std::time::Instant;

use rand::SeedableRng;
use tokio_util::sync::CancellationToken;

pub use config::{
    pixels_per_mm_to_send, BoxOrder, LoopConfig, Mode, PickSettings, MIN_SEAL_SCORE, SCALE_SNAP, SWEEP_AIMS,
    SWEEP_HINT_SCORE, TEMPLATE_PIXELS_PER_MM,
};
pub use height::{Heights, PickHeight};
pub use policy::{Answer, Candidate, Chosen, SpotMemory};
pub use report::{AttemptRecord, CellError, Outcome, Trial, TrialReport};

use crate::calibration::Calibration;
use crate::camera::Camera;
use crate::client::ServerClient;
use crate::detector::Detector;
use crate::record::{LabelBox, Recorder};
use crate::robot::Robot;
use crate::seal::SealCalibration;
use crate::status::{CellState, StatusBoard};
use crate::threshold::ThresholdCalibration;
use ask::Asked;
use dobot::RobotError;
use report::Counters;
use sense::Frame;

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

/// The pick loop over a camera, an arm and a detector (the server, by default).
pub struct PickLoop<C, R, D = ServerClient> {
    /// Settings.
    pub config: LoopConfig,
    /// `None` only once a capture thread has failed and lost it.
    camera: Option<C>,
    robot: R,
    detector: D,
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
    /// What a fresh bin's best nut matches at, from the trial's first frames.
    threshold_calibration: ThresholdCalibration,
    /// Sweeps made this trial (the report's count, kept here because the
    /// seal floor and the hybrid fallback read it mid-trial).
    sweeps: u64,
    /// Weak matches of the last frame that showed any: sweep aims for a
    /// frame that shows none ([`PickLoop::plan_sweep`]).
    remembered_aims: Vec<Candidate>,
    counters: Counters,
    rng: rand_chacha::ChaCha8Rng,
    /// Heights from the stereo pair, when the loop picks at them.
    heights: Option<Heights>,
    /// The last frame's candidates passed threshold and seal but were all
    /// passed over: template mode searches anew instead of matching again.
    search_next: bool,
    /// Cancelled to stop the trial (SIGTERM): the arm is stopped where it is.
    stop: CancellationToken,
}

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// A loop; `recorder` keeps the data-engine records when given.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        config: LoopConfig,
        camera: C,
        robot: R,
        detector: D,
        calibration: Calibration,
        judge: Box<dyn PickJudge>,
        recorder: Option<Recorder>,
        status: StatusBoard,
        trial: String,
    ) -> Self {
        let rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.pick.seed.unwrap_or(0) ^ 0xb4c0ff);
        let spots = SpotMemory::new(&config.pick);
        Self {
            config,
            camera: Some(camera),
            robot,
            detector,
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
            threshold_calibration: ThresholdCalibration::default(),
            sweeps: 0,
            remembered_aims: Vec::new(),
            counters: Counters::default(),
            rng,
            heights: None,
            search_next: false,
            stop: CancellationToken::new(),
        }
    }

    /// The loop ending its trial when `stop` is cancelled: whatever it was
    /// doing (a motion, a request) is dropped, the arm is stopped where it
    /// is, and the trial ends with [`CellError::Interrupted`], its report
    /// and records written.
    pub fn with_stop(self, stop: CancellationToken) -> Self {
        Self { stop, ..self }
    }

    /// The loop picking each part at its height from the stereo pair.
    pub fn with_heights(self, heights: Heights) -> Self {
        Self { heights: Some(heights), ..self }
    }

    /// Gives back the camera (unless a failed capture thread lost it), the
    /// arm and the detector.
    pub fn into_parts(self) -> (Option<C>, R, D) {
        (self.camera, self.robot, self.detector)
    }

    fn update_status(&self, f: impl FnOnce(&mut crate::status::CellStatus)) {
        if let Ok(mut s) = self.status.lock() {
            f(&mut s);
        }
    }

    /// Prepares the arm and runs one trial until the halt rule, the attempt
    /// limit or an error; the report covers what was done either way.
    pub async fn run(&mut self) -> Trial {
        let started = Instant::now();
        self.sweeps = 0;
        self.remembered_aims.clear();
        self.counters = Counters::default();
        self.seal_calibration = SealCalibration::default();
        self.threshold_calibration = ThresholdCalibration::default();
        self.update_status(|s| {
            s.state = CellState::Starting;
            s.mode = self.config.pick.mode.name().into();
            s.trial = self.trial.clone();
        });
        let mut report = TrialReport::new(self.trial.clone(), self.config.pick.mode.name());
        let stop = self.stop.clone();
        let result = {
            let work = self.prepare_and_pick(&mut report);
            tokio::select! {
                result = work => Some(result),
                () = stop.cancelled() => None,
            }
        };
        let result = match result {
            Some(result) => result,
            None => Err(self.interrupted().await),
        };
        self.finish(report, result, started)
    }

    async fn prepare_and_pick(&mut self, report: &mut TrialReport) -> Result<String, CellError> {
        self.robot.prepare().await.map_err(CellError::Robot)?;
        self.update_status(|s| s.state = CellState::Running);
        self.pick_until_done(report).await
    }

    /// Stops the arm after the trial was cancelled mid-step.
    async fn interrupted(&mut self) -> CellError {
        tracing::warn!("stop requested: stopping the arm where it is");
        CellError::Interrupted { arm: self.stop_arm().await }
    }

    /// Frame after frame until the attempt limit, the halt rule or an error.
    async fn pick_until_done(&mut self, report: &mut TrialReport) -> Result<String, CellError> {
        let mut below = 0u32;
        loop {
            if report.attempts >= u64::from(self.config.pick.max_attempts) {
                return Ok(format!("attempt limit {}", self.config.pick.max_attempts));
            }
            if let Some(halted) = self.frame_step(report, &mut below).await? {
                return Ok(halted);
            }
        }
    }

    /// One frame: capture, ask, choose, then pick, or count it below
    /// threshold (and halt or sweep). `Some(reason)` when the halt rule ends
    /// the trial.
    async fn frame_step(
        &mut self,
        report: &mut TrialReport,
        below: &mut u32,
    ) -> Result<Option<String>, CellError> {
        let frame = self.capture().await?;
        report.t_sense_s += frame.t_sense;
        let compute_started = Instant::now();
        let answer = match self.ask(&frame).await? {
            Asked::Answer(a) => a,
            Asked::Stale => {
                report.t_compute_s += compute_started.elapsed().as_secs_f64();
                self.discard_stale(report);
                return Ok(None);
            }
        };
        self.take_in(&answer);
        self.spots.review(&frame.image);
        let chosen = self.choose(&answer, frame.eyes.as_ref(), report);
        self.search_next = self.config.pick.search_after_passed_over
            && chosen.is_none()
            && self.any_pickable(&answer.candidates);
        let t_compute = compute_started.elapsed().as_secs_f64();
        report.t_compute_s += t_compute;
        let Some(chosen) = chosen else {
            *below += 1;
            return self.nothing_to_pick(&frame, &answer, report, below).await;
        };
        *below = 0;
        // Never act on a stale frame.
        let age = frame.captured_at.elapsed();
        if age > self.config.max_frame_age() || frame.motion_epoch != self.motion_epoch {
            self.discard_stale(report);
            return Ok(None);
        }
        self.attempt(&frame, &answer, chosen, t_compute, report).await?;
        Ok(self.failure_halt())
    }

    fn discard_stale(&mut self, report: &mut TrialReport) {
        report.stale_discarded += 1;
        self.update_status(|s| s.stale_discarded += 1);
    }

    /// Keeps what an answer says beyond its candidates: the template, the
    /// seal scores of free nuts, the status.
    fn take_in(&mut self, answer: &Answer) {
        if answer.latent.is_some() {
            self.latent = answer.latent;
        }
        self.threshold_calibration.observe(answer.best_score);
        // Frames answered by a template search for sweep aims carry no
        // pick candidates and say nothing of how free nuts seal.
        if !(self.config.pick.mode == Mode::Hybrid && answer.updated) {
            let seals = self.seal_samples(&answer.candidates);
            self.seal_calibration.observe(self.config.seal_mode(), &seals);
        }
        let best = answer.best_score;
        self.update_status(|s| {
            s.latent = self.latent;
            s.last_best_score = best;
        });
    }

    /// A frame with nothing to pick: recorded, then the halt rule, then a
    /// sweep when one is due.
    async fn nothing_to_pick(
        &mut self,
        frame: &Frame,
        answer: &Answer,
        report: &mut TrialReport,
        below: &mut u32,
    ) -> Result<Option<String>, CellError> {
        let n = *below;
        self.update_status(|s| s.consecutive_below = n);
        self.record_frame(frame, answer, None, "none_above_threshold")?;
        if n >= self.config.halt_after() {
            return Ok(Some(format!("{n} frames in a row below threshold")));
        }
        let due = self.config.pick.sweep_after > 0 && n.is_multiple_of(self.config.pick.sweep_after);
        if !(due && self.sweeps_left()) {
            return Ok(None);
        }
        let Some(((from, to), aim)) = self.sweep_for(frame, answer, &mut report.depth_ms).await else {
            return Ok(None);
        };
        self.motion_epoch += 1;
        let robot_started = Instant::now();
        let swept = self.robot.sweep(from, to).await;
        report.t_robot_s += robot_started.elapsed().as_secs_f64() * self.config.robot_time_scale;
        self.sweeps += 1;
        self.counters.sweeps_since_pick += 1;
        self.note_sweep(&frame.image, ((from, to), aim));
        // A new pile: the halt rule counts its frames afresh.
        *below = 0;
        if let Err(e) = swept {
            return Err(self.stopped_after(e).await);
        }
        tracing::info!(?from, ?to, "swept the pile");
        Ok(None)
    }

    /// Stops the arm where it is; a failure is logged and given back as text.
    async fn stop_arm(&mut self) -> Result<(), String> {
        let stopped = self.robot.stop().await.map_err(|e| e.to_string());
        if let Err(e) = &stopped {
            tracing::error!("could not stop the arm: {e}");
        }
        stopped
    }

    /// Stops the arm where it is after `e` (a second failure is only logged).
    async fn stopped_after(&mut self, e: RobotError) -> CellError {
        let _ = self.stop_arm().await;
        CellError::Robot(e)
    }

    /// Picks candidate `index` at `target`, judges and records it.
    async fn attempt(
        &mut self,
        frame: &Frame,
        answer: &Answer,
        Chosen { index, target, height }: Chosen,
        t_compute: f64,
        report: &mut TrialReport,
    ) -> Result<(), CellError> {
        let frame_age = frame.captured_at.elapsed().as_secs_f64();
        let candidate = answer.candidates[index];
        self.motion_epoch += 1;
        let robot_started = Instant::now();
        let moved = self.robot.pick_and_place(target, self.config.place).await;
        let t_robot = robot_started.elapsed().as_secs_f64() * self.config.robot_time_scale;
        let (outcome, detail) = self.judge_pick(&moved);
        self.count_outcome(outcome);
        self.spots.attempted(candidate.center, frame.seq, outcome);
        report.count_attempt(frame.seq, outcome, t_robot);
        let record = AttemptRecord {
            trial: self.trial.clone(),
            attempt: report.attempts,
            frame_seq: frame.seq,
            t_sense: frame.t_sense,
            t_compute,
            t_robot,
            frame_age,
            outcome,
            detail,
            scores: answer.candidates.iter().map(|c| c.score).collect(),
            pixel: candidate.center,
            target_mm: target,
            latent: self.latent,
            template_symmetry: candidate.template_symmetry,
            updated: answer.updated,
            height,
        };
        report.count_height(record.height.as_ref());
        self.record_attempt(frame, answer, index, &record, report)?;
        match moved {
            Ok(()) => Ok(()),
            Err(e) => Err(self.stopped_after(e).await),
        }
    }

    /// The attempt on the status board and in the records.
    fn record_attempt(
        &mut self,
        frame: &Frame,
        answer: &Answer,
        index: usize,
        record: &AttemptRecord,
        report: &TrialReport,
    ) -> Result<(), CellError> {
        let (attempts, successes) = (report.attempts, report.successes);
        self.update_status(|s| {
            s.attempts = attempts;
            s.successes = successes;
            s.consecutive_below = 0;
        });
        self.record_frame(frame, answer, Some(index), record.outcome.name())?;
        if let Some(r) = self.recorder.as_mut() {
            r.attempt(record)?;
        }
        Ok(())
    }

    /// The trial's figures, the status and the records once it has ended.
    fn finish(
        &mut self,
        mut report: TrialReport,
        result: Result<String, CellError>,
        started: Instant,
    ) -> Trial {
        report.frames = self.seq;
        report.sweeps = self.sweeps;
        report.template_updates = self.counters.template_updates;
        report.asymmetric_templates = self.counters.asymmetric_templates;
        report.server_retries = self.counters.server_retries;
        report.threshold = Some(self.threshold(&[]));
        report.seal_reference = self.seal_calibration.reference();
        report.complete_figures(self.judge.cleared(), started.elapsed().as_secs_f64());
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

    fn record_frame(
        &mut self,
        frame: &Frame,
        answer: &Answer,
        chosen: Option<usize>,
        outcome: &str,
    ) -> Result<(), CellError> {
        let threshold = self.threshold(&answer.candidates);
        let Some(recorder) = self.recorder.as_mut() else { return Ok(()) };
        let accepted: Vec<LabelBox> = answer
            .candidates
            .iter()
            .filter(|c| c.score >= threshold)
            .map(|c| LabelBox { bbox: c.bbox, score: c.score })
            .collect();
        let line = serde_json::json!({
            "trial": self.trial,
            "seq": frame.seq,
            "image": format!("images/{:06}.png", frame.seq),
            "mode": self.config.pick.mode.name(),
            "threshold": threshold,
            "answer": answer,
            "chosen": chosen,
            "outcome": outcome,
            "reviewed": false,
        });
        recorder.frame(frame.seq, &frame.image, &accepted, &line)?;
        Ok(())
    }
}
