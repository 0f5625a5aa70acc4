//! The loop's settings ([`LoopConfig`]), its two modes, and the constants
//! its policy is tuned with. [`crate::config::CellConfig::loop_config`]
//! builds a `LoopConfig` from a cell's TOML file, so the defaults live in
//! one place, the configuration.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::client::Backoff;
use crate::seal::SealFloor;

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
    pub update_strategy: api::UpdateStrategyName,
    /// Hybrid-mode refine strategy (`cem_warm`, `cem`, `reconstruction`, `none`).
    pub refine_strategy: api::RefineStrategyName,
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

#[cfg(test)]
mod tests {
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
}
