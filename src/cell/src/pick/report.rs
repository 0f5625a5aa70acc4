//! What a trial leaves behind: each attempt's record, the trial's
//! figures, and the errors that stop a trial.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::camera::CameraError;
use crate::client::ClientError;
use dobot::RobotError;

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
    /// The stereo pair does not fit its calibration.
    #[error("stereo: {0}")]
    Stereo(crate::stereo::StereoError),
    /// A stop was asked for (SIGTERM, Ctrl-C) mid-trial; `arm` says
    /// whether the arm then stopped.
    #[error("interrupted: {}", match arm { Ok(()) => "the arm was stopped where it was".to_string(), Err(e) => format!("could not stop the arm: {e}") })]
    Interrupted {
        /// `Ok` when the arm took the stop; the error's text when not.
        arm: Result<(), String>,
    },
    /// Records could not be written.
    #[error("recording: {0}")]
    Record(#[from] std::io::Error),
}

/// How a pick attempt went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The part reached the container.
    Success,
    /// The judge saw the pick fail.
    Failure,
    /// No grasp sensor: a person reviews it.
    Unverified,
    /// The arm failed mid-pick (it was stopped).
    RobotError,
}

impl Outcome {
    /// The name records use: `success`, `failure`, `unverified`, `robot_error`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Failure => "failure",
            Outcome::Unverified => "unverified",
            Outcome::RobotError => "robot_error",
        }
    }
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
    /// How it went.
    pub outcome: Outcome,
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
    /// How point symmetric the template that found the target is (the
    /// box's own in hybrid mode), where the server reports it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub template_symmetry: Option<f32>,
    /// Whether this frame needed a template update.
    pub updated: bool,
    /// How the target's Z was had from the stereo pair (absent without stereo).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<super::height::PickHeight>,
}

/// A trial's figures.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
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
    /// The match threshold in force at the end (calibrated or fixed).
    #[serde(default)]
    pub threshold: Option<f32>,
    /// The seal floor's reference: the median of the first frames' best
    /// seal scores (those that count, `crate::seal`), when the floor is
    /// calibrated.
    #[serde(default)]
    pub seal_reference: Option<f32>,
    /// Attempts picked at a height from the stereo pair.
    #[serde(default)]
    pub stereo_heights: u64,
    /// Attempts picked at the height of a match only the strict
    /// left-right check refused (`stereo.loose_left_right_px`).
    #[serde(default)]
    pub loose_heights: u64,
    /// Attempts picked at the fallback Z (no height could be had).
    #[serde(default)]
    pub height_fallbacks: u64,
    /// Candidates passed over because the stereo pair measured their face
    /// tilted past `stereo.max_tilt_deg`.
    #[serde(default)]
    pub tilt_refusals: u64,
    /// Candidates passed over because they lie over `stereo.raised_mm` up
    /// and their depth match scores under `stereo.min_raised_depth_score`
    /// (a nut leaning on another).
    #[serde(default)]
    pub leaning_refusals: u64,
    /// Candidates never picked because their depth match lies at the
    /// floor (`stereo.pass_over_floor`).
    #[serde(default)]
    pub floor_refusals: u64,
    /// Template searches whose template was not picked with, and accepted
    /// boxes not picked, as not point symmetric enough
    /// (`pick.min_template_symmetry`).
    #[serde(default)]
    pub asymmetric_templates: u64,
    /// Milliseconds spent measuring heights, all frames together.
    #[serde(default)]
    pub depth_ms: f64,
    /// Total sensing seconds.
    pub t_sense_s: f64,
    /// Total computation seconds.
    pub t_compute_s: f64,
    /// Total robot seconds (scaled).
    pub t_robot_s: f64,
    /// Wall-clock seconds of the trial as run.
    pub wall_s: f64,
}

impl TrialReport {
    /// An empty report of trial `trial` in `mode`.
    pub fn new(trial: String, mode: &str) -> Self {
        Self { trial, mode: mode.into(), ..Self::default() }
    }

    /// Attempts picked at a stereo height, at a loose match's height and
    /// at the fallback Z, then candidates passed over as tilted, as
    /// leaning and as the floor, in that order.
    pub fn height_counts(&self) -> [u64; 6] {
        [
            self.stereo_heights,
            self.loose_heights,
            self.height_fallbacks,
            self.tilt_refusals,
            self.leaning_refusals,
            self.floor_refusals,
        ]
    }

    /// Counts how an attempt's Z was had (nothing without stereo).
    pub fn count_height(&mut self, height: Option<&super::height::PickHeight>) {
        match height {
            Some(h) if h.height_mm.is_some() && h.refused.is_some() => self.loose_heights += 1,
            Some(h) if h.height_mm.is_some() => self.stereo_heights += 1,
            Some(_) => self.height_fallbacks += 1,
            None => {}
        }
    }

    /// Counts an attempt on frame `seq` that went `outcome` and took `t_robot` seconds.
    pub fn count_attempt(&mut self, seq: u64, outcome: Outcome, t_robot: f64) {
        self.t_robot_s += t_robot;
        self.attempts += 1;
        self.first_attempt_frame.get_or_insert(seq);
        match outcome {
            Outcome::Success => self.successes += 1,
            Outcome::Unverified => self.unverified += 1,
            Outcome::Failure | Outcome::RobotError => {}
        }
    }

    /// The rates, from the counts: success over verified attempts, percent
    /// cleared from the judge's `cleared` (moved, initially in the bin),
    /// picks per hour of sensing, computation and robot time.
    pub fn complete_figures(&mut self, cleared: Option<(usize, usize)>, wall_s: f64) {
        let verified = self.attempts - self.unverified;
        self.success_rate = (verified > 0).then(|| self.successes as f64 / verified as f64);
        self.percent_cleared =
            cleared.filter(|(_, n)| *n > 0).map(|(moved, n)| 100.0 * moved as f64 / n as f64);
        let cycle_hours = (self.t_sense_s + self.t_compute_s + self.t_robot_s) / 3600.0;
        self.picks_per_hour = (cycle_hours > 0.0).then(|| self.successes as f64 / cycle_hours);
        self.wall_s = wall_s;
    }
}

/// A finished trial: its figures, and the error that stopped it, if any.
#[derive(Debug)]
pub struct Trial {
    /// What was done.
    pub report: TrialReport,
    /// Why it stopped early, if it did.
    pub error: Option<CellError>,
}

/// Counts kept by the loop for one trial, most for its report (the status
/// board that also counts them is shared by every trial of a daemon).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Counters {
    pub(super) template_updates: u64,
    /// Searches whose template was not symmetric enough to pick with.
    pub(super) asymmetric_templates: u64,
    pub(super) server_retries: u64,
    /// Sweeps since the last successful pick (`pick.sweeps_restart_on_pick`).
    pub(super) sweeps_since_pick: u64,
    /// Failed attempts since the last success made with no sweep left.
    pub(super) failures_unswept: u32,
}
