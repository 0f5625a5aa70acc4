//! The loop's settings: its policy ([`PickSettings`], the `[pick]` section
//! of the cell's configuration, defaults included), the rest of what it
//! needs ([`LoopConfig`], which [`crate::config::CellConfig::loop_config`]
//! builds), and the constants its policy is tuned with; the two modes are
//! [`super::mode`]'s.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::client::Backoff;
use crate::seal::SealFloor;
use crate::threshold::MatchThreshold;

pub use super::mode::{Mode, HYBRID_REFERENCE, TEMPLATE_REFERENCE};

/// Hybrid mode: the order in which the boxes that pass are tried. The
/// thresholds and seal floor judge the match score either way; only the
/// order changes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BoxOrder {
    /// Best match score first.
    #[default]
    Match,
    /// Best match score times YOLO's confidence first, the server's own
    /// ranking (`rank=combined`): YOLO was trained to pass over tilted and
    /// covered nuts, which a template may still match well.
    MatchTimesConfidence,
}

/// The pick loop's policy: the `[pick]` section of the cell's
/// configuration, read as it is by the loop ([`LoopConfig::pick`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PickSettings {
    /// `template` (§4.1) or `hybrid` (§4.2).
    pub mode: Mode,
    /// Score a detection needs to be picked; the paper's 0.68 (template) or
    /// 0.5 (hybrid) when unset ([`LoopConfig::threshold`]). With
    /// `calibrate_threshold` it is the threshold on a camera where a fresh
    /// bin's best nut scores `threshold_reference`, and the highest it may be.
    pub threshold: Option<f32>,
    /// Scale the threshold by what a fresh bin's best nut scores on this
    /// cell, measured on each trial's first frames ([`crate::threshold`]),
    /// rather than use it as it is; unset: the mode's default
    /// ([`Mode::calibrates_threshold`]: on in hybrid mode, off in template mode).
    pub calibrate_threshold: Option<bool>,
    /// The best score of a fresh bin where `threshold` was chosen; the
    /// mode's ([`Mode::default_reference`]: 0.987 template, 0.994 hybrid)
    /// when unset.
    pub threshold_reference: Option<f32>,
    /// Frames in a row below threshold before halting (the paper's 5; at least 1).
    pub halt_after: u32,
    /// Most pick attempts per trial.
    pub max_attempts: u32,
    /// Template update strategy when the score drops: `cem` (the paper's),
    /// `cem_warm` or `linear:N`.
    pub update_strategy: api::UpdateStrategyName,
    /// Hybrid refine strategy: `cem_warm`, `cem`, `reconstruction` or `none`.
    pub refine_strategy: api::RefineStrategyName,
    /// Hybrid mode: which boxes are tried first, `match` (the default) or
    /// `match_times_confidence` ([`BoxOrder`]).
    pub box_order: BoxOrder,
    /// Oldest a frame may be when its answer is acted on, ms.
    pub max_frame_age_ms: u64,
    /// Seed of the server's searches, XOR each frame's number (so trials
    /// reproduce, and each frame is searched with a seed of its own); unset
    /// is 0. Before 2026-12-25 an unset seed sent none, and the server
    /// searched every frame with its default 0: a cell looking at a pile
    /// that did not change ran the same search again and again.
    pub seed: Option<u64>,
    /// Pass over candidates this close (pixels) to a spot where an attempt
    /// failed within the last `avoid_repeat_frames` frames.
    pub avoid_repeat_px: f32,
    /// How many frames a failed spot is passed over (0: never, the paper's loop).
    pub avoid_repeat_frames: u64,
    /// After this many frames in a row below threshold, sweep the tool
    /// through the strongest weak match to spread the pile (0: never).
    pub sweep_after: u32,
    /// Most sweeps per trial (0: the paper's loop, which only halts), or,
    /// with `sweeps_restart_on_pick`, in a row without a successful pick.
    pub max_sweeps: u32,
    /// `max_sweeps` counts the sweeps since the last successful pick, not
    /// the trial's: a long bin whose frames dip below threshold now and
    /// then (a template search that needs a frame) no longer spends the
    /// budget before its hardest pile (a stack the last sweeps might break
    /// up) is left. The trial still ends after `max_sweeps` sweeps without
    /// a pick, or at `max_attempts`. On by default since 2026-12-22 (see
    /// `models/eval/README.md`, "The sweep budget, restarted at each pick",
    /// and "The two sweep options on the shipped rows").
    pub sweeps_restart_on_pick: bool,
    /// Length of a sweep stroke, mm.
    pub sweep_length_mm: f64,
    /// A weak match the frame's edge cuts, or one within 15 mm of the
    /// calibrated workspace's edge, is swept along that edge, on its outer
    /// side, rather than through its centre at a turning angle: the part
    /// lies outwards of a window held inside the frame, and a stroke
    /// through the centre pushed it against the wall, where no whole
    /// window reaches it (or left it leaning there). On by default since
    /// 2026-12-22 (see `models/eval/README.md`, "Sweeping parts at the edge
    /// inwards").
    pub sweep_edge_inward: bool,
    /// After this many failed attempts at one spot (within
    /// `avoid_repeat_px`) since the last sweep, pass over it until the pile
    /// changes: a part that keeps its high score but cannot be grasped would
    /// otherwise take every attempt left (0: never, the paper's loop).
    pub stuck_after: u32,
    /// A sweep starts failure counts afresh (and frees stuck spots) only
    /// within `sweep_length_mm` of its stroke, and only where the next
    /// frame shows the pile changed around the spot; off: every sweep
    /// starts every count afresh. On by default since 2026-12-24: off, a
    /// cell on the fifth held-out family's floors tried three empty spots
    /// 91 times in one bin, each freed by every sweep; on, it changed no
    /// attempt on the tuning seeds (see `models/eval/held_out_5/`).
    pub stuck_until_changed: bool,
    /// A sweep aim that the next frame shows as it was (bare floor the
    /// template matches, or a part the stroke cannot move) is not aimed at
    /// again while it looks so; a frame whose every aim is such is stirred
    /// where the trial has not swept yet. On by default since 2026-12-24.
    pub stir_unmoved: bool,
    /// Seal score (the match's ZNCC over the cup's seal disk) a candidate
    /// needs to be picked, in either mode; below it another part likely
    /// lies over the grasp point, and the frame counts as below threshold,
    /// so the pile gets swept (0: off, the paper's loop); see
    /// [`MIN_SEAL_SCORE`]. With `calibrate_seal` the floor is measured on
    /// the cell, and this is the highest it may be.
    pub min_seal_score: f32,
    /// The seal floor once no sweep is left (and the seal check is on):
    /// the full floor is dropped then, so that a nut it passes over (one
    /// lit oddly against the wall) is still tried, but a match whose seal
    /// disk scores under this is not a nut's face at all (an empty bin's
    /// floor texture, at 0.0–0.3). 0 (the default): no floor, as before.
    /// Of 266 attempts on record at seal scores under 0.5 (2026-12-20 to
    /// 22) one succeeded; an in-style template bin spent 12 attempts on
    /// its empty floor at 0.16–0.23 (see
    /// `models/eval/README.md`, "A seal floor once the sweeps are spent").
    pub min_seal_after_sweeps: f32,
    /// Once no sweep is left, this many failed attempts in a row end the
    /// trial. With the sweeps spent the seal floor is dropped, and a bin
    /// whose last nut has gone (or whose last parts cannot be had) is
    /// otherwise tried at its floor's matches until `max_attempts`: on the
    /// fifth held-out family's floors, 37 of 40 empty attempts came after
    /// each bin's last success. Only judged failures count, and only those
    /// made with no sweep left (an unverified pick counts neither way); a
    /// success starts the count afresh. 0: never (the paper's loop). The
    /// default, 3, was set from the records of the rows on record: no bin
    /// in style, of the fourth family or on the tuning seeds has three
    /// failures in a row with no sweep left (`models/eval/failure_halt/`).
    pub halt_after_failures: u32,
    /// While a sweep is left, a candidate scoring under this share of the
    /// trial's reference score (the highest best match of its first
    /// frames, [`crate::reference`]) waits as one under the threshold
    /// does: the frame counts as below threshold, and the pile is swept
    /// through its weak matches. Once no sweep is left, the threshold
    /// alone decides. A share rather than a score, so that a camera on
    /// which every nut matches lower keeps it in proportion. 0: off.
    pub wait_below_reference_share: f32,
    /// Hybrid mode: while a sweep is left, a box YOLO is less confident of
    /// than this is not picked: the frame counts as below threshold and the
    /// sweep aims at its boxes (unlike a frame whose boxes all fail the
    /// threshold, it runs no fallback template search); once no sweep is
    /// left the match alone decides. 0: off,
    /// the default. At 0.5 (YOLO's own operating point) it lifted the
    /// fifth held-out family's success from 53.3 to 64.5 %, where the
    /// template matches empty floor and tilted nuts as well as free ones
    /// and YOLO doubts them, but it left a stacked pair in a tuning-seed
    /// bin and cost an attempt in style and on the fourth family, so it
    /// is not on (`models/eval/box_confidence/README.md`).
    pub min_box_confidence: f32,
    /// Hybrid mode: when a frame's boxes pass the threshold and the seal
    /// floor but the loop picks none of them (no stereo height, a leaning
    /// nut) and sweeps, run the full-frame template search and aim the
    /// sweep at its peaks, as for a frame where no box passes. Off, those
    /// boxes are the only aims, and when they sit at the frame's edge
    /// their sweeps may never reach a tangle the detector does not see
    /// (`models/eval/round5/README.md`). On by default since 2026-12-24,
    /// with `sweep_aims_from_search_after` 3.
    pub sweep_aims_from_search: bool,
    /// With `sweep_aims_from_search`: how many sweeps since the last
    /// successful pick (or the trial's start) come first, aimed as without
    /// it; only the sweeps after them are aimed by the search. 0: every
    /// such sweep is. A bin that yields to its boxes' sweeps then runs no
    /// extra search; a tangle they do not reach gets one after this many.
    /// The default, 3, is one round of the [`SWEEP_AIMS`] box aims; with
    /// it the shipped hybrid rows came out as without the option but for
    /// one attempt in 905, and the detectors that lost a stacked bin to
    /// their boxes' sweeps clear it (`models/eval/input_size/README.md`).
    pub sweep_aims_from_search_after: u32,
    /// Set the seal floor from each trial's first frames, what free nuts
    /// seal at on this camera ([`crate::seal`]), rather than to
    /// `min_seal_score` as it is.
    pub calibrate_seal: bool,
    /// The calibrated floor's margin: how many times more dissimilar than
    /// a free nut a candidate may seal ([`crate::seal::DEFAULT_MARGIN`]).
    pub seal_margin: f32,
    /// The workspace image's pixels per millimetre, sent with each request
    /// so the server matches its templates at this camera's scale; unset:
    /// measured from the calibration (the usual case).
    pub pixels_per_mm: Option<f64>,
    /// Hybrid mode, a frame where no box can be picked (YOLO proposes none,
    /// or none passes): the full-frame template search runs even with no
    /// sweep left, and its peaks at or above this score (template mode's
    /// threshold, fixed: [`FALLBACK_PICK_THRESHOLD`]) are picked, subject
    /// to the seal floor, as template mode would; weaker ones only aim
    /// sweeps. `None`: its peaks only aim sweeps.
    pub fallback_pick_threshold: Option<f32>,
    /// How far, in template pixels, the full-frame template searches'
    /// windows may reach past the frame's edges (the server repeats the
    /// edge there; at most [`api::MAX_PAST_EDGE_PX`]): a nut within half a
    /// template (32 px) of the edge is found only so. 0 (the default) keeps
    /// them inside. Measured in template mode on tuning seeds 300 000–
    /// 300 004 (randomized `overlap`), 24 against 0: alone, 97.6 against
    /// 92.0 % cleared but 73.5 against 89.8 % success (the nuts it finds
    /// at the edge often lean on the bin's wall, too tilted to seal); with
    /// stereo and `stereo.max_tilt_deg = 25`, 94.4 against 84.8 % cleared
    /// at 90.1 against 88.7 % success. Off by default since stereo is.
    pub past_edge_px: u32,
    /// `past_edge_px` once no sweep is left (the larger of the two
    /// applies; [`PAST_EDGE_PX_AFTER_SWEEPS`] by default, 0: as
    /// `past_edge_px`): the last frames of a trial also search the frame's
    /// edges and corners, where a flat nut the windows inside never reach
    /// would otherwise stay in the bin. The nuts found there before the
    /// sweeps are spent are mostly ones leaning on the bin's wall, which a
    /// sweep frees (see `past_edge_px`).
    pub past_edge_px_after_sweeps: u32,
    /// A template whose symmetry score (the server's `template_symmetry`)
    /// is under this is not picked with. Template mode: its peaks only aim
    /// sweeps, and the next frame searches afresh, not warm from it.
    /// Hybrid mode: a box whose own template scores under it is not
    /// picked (nor are fallback peaks of such a template). A template of a
    /// nut seen square-on scores 0.9 and over; one the search fitted to a
    /// tilted nut or a blur of several about 0.5, and matched at a low
    /// threshold its peaks land beside the nuts. 0: off; unset: the
    /// mode's ([`Mode::default_min_template_symmetry`]: 0.6 in template
    /// mode, off in hybrid mode).
    pub min_template_symmetry: Option<f32>,
    /// Template mode: where a frame's candidates reach the threshold and
    /// the seal floor but the loop passes over every one (stuck spots,
    /// stereo's tilt or height checks), the next frame searches for a new
    /// template instead of matching the same one, which would find the
    /// same candidates again. Off: the template changes only when nothing
    /// reaches the threshold.
    pub search_after_passed_over: bool,
}

impl Default for PickSettings {
    fn default() -> Self {
        Self {
            mode: Mode::Template,
            threshold: None,
            calibrate_threshold: None,
            threshold_reference: None,
            halt_after: 5,
            max_attempts: 100,
            update_strategy: api::UpdateStrategyName::Cem,
            refine_strategy: api::RefineStrategyName::CemWarm,
            box_order: BoxOrder::Match,
            max_frame_age_ms: 3000,
            seed: None,
            avoid_repeat_px: 15.0,
            avoid_repeat_frames: 3,
            sweep_after: 2,
            max_sweeps: 20,
            sweeps_restart_on_pick: true,
            sweep_length_mm: 40.0,
            sweep_edge_inward: true,
            stuck_after: 3,
            stuck_until_changed: true,
            stir_unmoved: true,
            min_seal_score: MIN_SEAL_SCORE,
            min_seal_after_sweeps: 0.0,
            halt_after_failures: 3,
            wait_below_reference_share: 0.0,
            min_box_confidence: 0.0,
            sweep_aims_from_search: true,
            sweep_aims_from_search_after: SWEEP_AIMS as u32,
            calibrate_seal: true,
            seal_margin: crate::seal::DEFAULT_MARGIN,
            pixels_per_mm: None,
            fallback_pick_threshold: None,
            past_edge_px: 0,
            past_edge_px_after_sweeps: PAST_EDGE_PX_AFTER_SWEEPS,
            min_template_symmetry: None,
            search_after_passed_over: false,
        }
    }
}

impl PickSettings {
    /// Whether the threshold is calibrated: as `calibrate_threshold` says,
    /// else as the mode does by default.
    pub fn calibrates_threshold(&self) -> bool {
        self.calibrate_threshold.unwrap_or(self.mode.calibrates_threshold())
    }

    /// The template symmetry under which nothing is picked: as
    /// `min_template_symmetry` says, else the mode's default.
    pub fn min_template_symmetry(&self) -> f32 {
        self.min_template_symmetry.unwrap_or(self.mode.default_min_template_symmetry())
    }

    /// Turns off what our loop adds to the paper's: retry memory, stuck
    /// spots, sweeps (and their aims from a template search), the seal
    /// check and the calibrated threshold.
    pub fn paper_loop(&mut self) {
        self.calibrate_threshold = Some(false);
        self.avoid_repeat_frames = 0;
        self.stuck_after = 0;
        self.stuck_until_changed = false;
        self.stir_unmoved = false;
        self.max_sweeps = 0;
        self.min_seal_score = 0.0;
        self.min_seal_after_sweeps = 0.0;
        self.halt_after_failures = 0;
        self.wait_below_reference_share = 0.0;
        self.min_box_confidence = 0.0;
        self.sweep_aims_from_search = false;
        self.calibrate_seal = false;
        self.fallback_pick_threshold = None;
        self.past_edge_px = 0;
        self.past_edge_px_after_sweeps = 0;
        self.min_template_symmetry = Some(0.0);
        self.search_after_passed_over = false;
    }
}

/// Settings of the loop: the policy, and what the rest of the cell's
/// configuration says about the arm, the camera and the server.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopConfig {
    /// The picking policy (`[pick]`).
    pub pick: PickSettings,
    /// Pick height, robot z mm (a fixed table-plane Z; no depth).
    pub pick_z_mm: f64,
    /// Where parts go: x, y, z, r.
    pub place: [f64; 4],
    /// Workspace crop of the camera frame `[x, y, width, height]`.
    pub crop: Option<[u32; 4]>,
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

/// The score a hybrid frame's fallback template peak needs to be picked
/// (`pick.fallback_pick_threshold`): template mode's tuned 0.68, not
/// scaled by the calibration, since in the randomized style a full-frame
/// match of a tilted or covered nut, or of the bare floor, reaches 0.5-0.6.
pub const FALLBACK_PICK_THRESHOLD: f32 = 0.68;

/// The default of [`PickSettings::past_edge_px_after_sweeps`], template
/// pixels: windows reach a nut whose centre lies 8 px inside the frame.
/// Since 2026-12-25: the fourth held-out family's template bins that
/// stopped one nut short at the frame's corner clear (`models/eval/corner/`).
pub const PAST_EDGE_PX_AFTER_SWEEPS: u32 = 24;

/// Weak peaks down to this score come back with an answer, to aim sweeps.
pub const SWEEP_HINT_SCORE: f32 = 0.3;

impl LoopConfig {
    /// The paper's loop as written: no retry memory, no stuck spots, no
    /// sweeps and no seal check.
    pub fn paper_loop(mut self) -> Self {
        self.pick.paper_loop();
        self
    }

    /// The score a candidate needs as tuned: the configured one, else the
    /// mode's (the calibration scales it, [`LoopConfig::threshold_mode`]).
    pub fn threshold(&self) -> f32 {
        self.pick.threshold.unwrap_or(self.pick.mode.default_threshold())
    }

    /// How the match threshold is set.
    pub fn threshold_mode(&self) -> MatchThreshold {
        let tuned = self.threshold();
        if self.pick.calibrates_threshold() {
            let tuned_reference = self.pick.threshold_reference.unwrap_or(self.pick.mode.default_reference());
            MatchThreshold::Calibrated { tuned, tuned_reference }
        } else {
            MatchThreshold::Fixed(tuned)
        }
    }

    /// Frames in a row below threshold before halting (at least 1).
    pub fn halt_after(&self) -> u32 {
        self.pick.halt_after.max(1)
    }

    /// Oldest a frame may be when its answer is acted on.
    pub fn max_frame_age(&self) -> Duration {
        Duration::from_millis(self.pick.max_frame_age_ms)
    }

    /// How the seal floor is set.
    pub fn seal_mode(&self) -> SealFloor {
        let p = &self.pick;
        match (p.min_seal_score > 0.0, p.calibrate_seal) {
            (false, _) => SealFloor::Off,
            (true, false) => SealFloor::Fixed(p.min_seal_score),
            (true, true) => SealFloor::Calibrated { margin: p.seal_margin, at_most: p.min_seal_score },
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
