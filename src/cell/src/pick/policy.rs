//! The loop's picking policy over the server's [`Answer`]: which
//! [`Candidate`] to pick ([`PickLoop`]'s `choose`), which spots to pass
//! over ([`SpotMemory`]), and what seal and score a candidate needs
//! (where the pile is swept when nothing can be picked is `sweep`'s).

use serde::Serialize;

use super::config::{BoxOrder, PickSettings};
use super::height::{PickHeight, ZChoice};
use super::report::{Outcome, TrialReport};
use super::PickLoop;
use crate::camera::Camera;
use crate::detector::Detector;
use crate::reference::best_finite;
use crate::robot::Robot;

/// Where attempts failed: the loop passes over a spot for
/// `avoid_repeat_frames` frames after any failed attempt there (retry
/// memory), and until the pile changes (a sweep; with
/// `pick.stuck_until_changed`, one within reach after which the frame
/// around the spot looks different) once `stuck_after` attempts there
/// have failed (a stuck spot).
#[derive(Debug, Clone)]
pub struct SpotMemory {
    radius: f32,
    window: u64,
    stuck_after: u32,
    /// Recent failed attempts: (pixel, frame).
    missed: Vec<([f32; 2], u64)>,
    /// Failed attempts per spot since the last sweep.
    failures: Vec<([f32; 2], u32)>,
    /// Failed spots a sweep passed within reach of, with the frame's patch
    /// around each from before it: the next frame shows whether the pile
    /// changed there.
    swept: Vec<([f32; 2], Vec<f32>)>,
    /// The last sweep's aim, with the frame's patch around it from before:
    /// the next frame shows whether the sweep moved anything there.
    aim: Option<([f32; 2], Vec<f32>)>,
    /// Aims a sweep left as they were (bare floor, or a part it cannot
    /// move), with their patches: not aimed at while they still look so.
    unmoved: Vec<([f32; 2], Vec<f32>)>,
    /// Every sweep aim of the trial, pixels.
    aimed: Vec<[f32; 2]>,
    /// Sweeps in a row that moved nothing at their aims.
    unmoved_in_a_row: u32,
}

/// Half the side of the patch compared around a stuck spot before and
/// after a sweep, pixels (an M8 nut is about 45 px across at 3.4 px/mm).
const PATCH_HALF_PX: i64 = 24;

/// How far, pixels, a stuck part may have been nudged by a sweep and still
/// count as left as it was.
const PATCH_SHIFT_PX: i64 = 3;

/// A stuck spot's patch that still correlates this well with itself after
/// a sweep shows a pile unchanged there: the spot stays stuck. (Sensor
/// noise alone keeps a textured patch above 0.95; a patch too plain to
/// tell falls below it and is forgiven, as every stuck spot once was.)
const PILE_UNCHANGED_ZNCC: f32 = 0.9;

/// The gray levels of `image` in the square of half side
/// [`PATCH_HALF_PX`] around `at` (NaN outside the frame).
fn patch(image: &image::GrayImage, at: [f32; 2]) -> Vec<f32> {
    let (cx, cy) = (at[0].round() as i64, at[1].round() as i64);
    let (w, h) = (i64::from(image.width()), i64::from(image.height()));
    (-PATCH_HALF_PX..=PATCH_HALF_PX)
        .flat_map(|dy| (-PATCH_HALF_PX..=PATCH_HALF_PX).map(move |dx| (cx + dx, cy + dy)))
        .map(|(x, y)| {
            if (0..w).contains(&x) && (0..h).contains(&y) {
                f32::from(image.get_pixel(x as u32, y as u32)[0])
            } else {
                f32::NAN
            }
        })
        .collect()
}

/// Normalised cross-correlation of two patches over the pixels in view
/// in both (0 when either is flat there: under a hundredth of a gray
/// level of spread).
fn patch_zncc(a: &[f32], b: &[f32]) -> f32 {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| !x.is_nan() && !y.is_nan())
        .map(|(x, y)| (f64::from(*x), f64::from(*y)))
        .collect();
    let n = pairs.len().max(1) as f64;
    let (sa, sb) = pairs.iter().fold((0.0, 0.0), |(sa, sb), (x, y)| (sa + x, sb + y));
    let (ma, mb) = (sa / n, sb / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in &pairs {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    let flat = 1e-4 * n;
    if aa > flat && bb > flat {
        (ab / (aa * bb).sqrt()) as f32
    } else {
        0.0
    }
}

/// Whether `image` shows the pile as `before` (its patch around `at`)
/// did: a shift of up to [`PATCH_SHIFT_PX`] (a stroke that nudged a part a
/// pixel or two) still counts as unchanged, a plain patch never does.
fn unchanged(before: &[f32], image: &image::GrayImage, at: [f32; 2]) -> bool {
    let r = PATCH_SHIFT_PX as f32;
    let best = (-PATCH_SHIFT_PX..=PATCH_SHIFT_PX)
        .flat_map(|dy| (-PATCH_SHIFT_PX..=PATCH_SHIFT_PX).map(move |dx| (dx as f32, dy as f32)))
        .filter(|(dx, dy)| dx.hypot(*dy) <= r)
        .map(|(dx, dy)| patch_zncc(before, &patch(image, [at[0] + dx, at[1] + dy])))
        .fold(f32::NEG_INFINITY, f32::max);
    best >= PILE_UNCHANGED_ZNCC
}

impl SpotMemory {
    /// Empty memory with the policy's radius, window and stuck count.
    pub fn new(pick: &PickSettings) -> Self {
        Self {
            radius: pick.avoid_repeat_px,
            window: pick.avoid_repeat_frames,
            stuck_after: pick.stuck_after,
            missed: Vec::new(),
            failures: Vec::new(),
            swept: Vec::new(),
            aim: None,
            unmoved: Vec::new(),
            aimed: Vec::new(),
            unmoved_in_a_row: 0,
        }
    }

    fn near(&self, a: [f32; 2], b: [f32; 2]) -> bool {
        (a[0] - b[0]).hypot(a[1] - b[1]) <= self.radius
    }

    /// Notes an attempt at `at` on frame `seq` and its outcome. Only a
    /// judged failure counts towards a stuck spot; a success there forgets
    /// the spot.
    pub fn attempted(&mut self, at: [f32; 2], seq: u64, outcome: Outcome) {
        if outcome != Outcome::Success && self.window > 0 {
            self.missed.push((at, seq));
        }
        if self.stuck_after == 0 {
            return;
        }
        let spot = self.failures.iter().position(|(m, _)| self.near(*m, at));
        match (spot, outcome) {
            (Some(i), Outcome::Failure) => self.failures[i].1 += 1,
            (None, Outcome::Failure) => self.failures.push((at, 1)),
            (Some(i), Outcome::Success) => {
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

    /// The pile has changed (a sweep): every failed spot gets another chance.
    pub fn pile_changed(&mut self) {
        self.failures.clear();
    }

    /// A sweep passed within reach of the spots `reached` says, on a pile
    /// last seen in `image`: their failure counts start afresh (a stuck
    /// spot gets another chance) once the next frame shows the pile
    /// changed around them ([`SpotMemory::review`]). Spots out of reach
    /// keep their counts (a stroke elsewhere leaves their part as it was).
    pub fn swept(&mut self, image: &image::GrayImage, reached: impl Fn([f32; 2]) -> bool) {
        self.swept =
            self.failures.iter().filter(|(m, _)| reached(*m)).map(|&(m, _)| (m, patch(image, m))).collect();
    }

    /// Forgets the failures at the spots of the last sweep around which
    /// `image` (the frame after it) shows the pile changed; the others
    /// keep their counts, and a stuck one stays stuck.
    /// It also notes whether the last sweep moved anything at its aim.
    pub fn review(&mut self, image: &image::GrayImage) {
        for (at, before) in std::mem::take(&mut self.swept) {
            if unchanged(&before, image, at) {
                tracing::debug!(?at, "the sweep left a failed spot as it was: its failures still count");
            } else {
                self.failures.retain(|(m, _)| *m != at);
            }
        }
        if let Some((at, before)) = self.aim.take() {
            if unchanged(&before, image, at) {
                tracing::debug!(?at, "the sweep moved nothing at its aim");
                self.unmoved.push((at, before));
                self.unmoved_in_a_row += 1;
            } else {
                self.unmoved_in_a_row = 0;
            }
        }
    }

    /// A sweep is aimed at `at` on a pile last seen in `image`.
    pub fn aimed_at(&mut self, image: &image::GrayImage, at: [f32; 2]) {
        self.aim = Some((at, patch(image, at)));
        self.aimed.push(at);
    }

    /// Whether a sweep aimed near `at` moved nothing there, and `image`
    /// still shows it as it was.
    pub fn unmoved_aim(&self, image: &image::GrayImage, at: [f32; 2]) -> bool {
        self.unmoved.iter().any(|(u, before)| self.near(*u, at) && unchanged(before, image, *u))
    }

    /// The trial's sweep aims so far, pixels.
    pub fn aims(&self) -> &[[f32; 2]] {
        &self.aimed
    }

    /// How many sweeps in a row, up to the last one reviewed, moved
    /// nothing at their aims.
    pub fn unmoved_in_a_row(&self) -> u32 {
        self.unmoved_in_a_row
    }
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
    /// YOLO's confidence in the box (hybrid mode's boxes; `None` for
    /// template peaks).
    pub confidence: Option<f32>,
    /// How point symmetric the template that found it is (the box's own in
    /// hybrid mode; from servers that report it).
    pub template_symmetry: Option<f32>,
}

impl Candidate {
    /// A full-frame matching peak as a candidate, at its own score.
    pub(super) fn from_peak(p: &api::MatchPeak) -> Self {
        Self {
            center: p.center,
            bbox: p.bbox,
            score: p.score,
            seal_score: p.seal_score,
            confidence: None,
            template_symmetry: None,
        }
    }

    /// What `order` sorts it by, higher first: its score, times its
    /// confidence for [`BoxOrder::MatchTimesConfidence`] (a candidate
    /// without one counts as fully confident).
    pub fn order_key(&self, order: BoxOrder) -> f32 {
        match order {
            BoxOrder::Match => self.score,
            BoxOrder::MatchTimesConfidence => self.score * self.confidence.unwrap_or(1.0),
        }
    }

    /// Whether YOLO's confidence in it (a template peak has none) reaches
    /// `min_confidence`.
    pub fn confident(&self, min_confidence: f32) -> bool {
        self.confidence.is_none_or(|c| c >= min_confidence)
    }

    /// Whether the loop may pick it: its score reaches `threshold` and its
    /// seal score (when the server reports one) reaches `min_seal_score`
    /// (0 or less: no seal check).
    pub fn pickable(&self, threshold: f32, min_seal_score: f32) -> bool {
        let sealed = min_seal_score <= 0.0 || self.seal_score.is_none_or(|s| s >= min_seal_score);
        self.score >= threshold && sealed
    }
}

/// The candidate the loop picks, where, and how its Z was had.
#[derive(Debug, Clone)]
pub struct Chosen {
    /// Its index among the answer's candidates.
    pub index: usize,
    /// The robot target, mm.
    pub target: [f64; 3],
    /// Its height from the stereo pair (`None` without stereo).
    pub height: Option<PickHeight>,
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

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// The seal score a candidate needs now, judging a frame whose
    /// candidates are `candidates`: the configured or calibrated floor
    /// while a sweep can still change the pile, then that floor capped at
    /// `pick.min_seal_after_sweeps` (a nut the check passes over, such as
    /// one lit oddly against the wall, is tried rather than left; the bare
    /// floor is not). The cap only ever lowers the floor in use: a
    /// calibration under the cap keeps its own floor.
    pub(super) fn seal_floor(&self, candidates: &[Candidate]) -> f32 {
        let floor = self.seal_calibration.floor(self.config.seal_mode(), &self.seal_samples(candidates));
        if self.sweeps_left() {
            floor
        } else {
            floor.min(self.config.pick.min_seal_after_sweeps)
        }
    }

    /// The score under which a candidate waits for a sweep: while one is
    /// left, `pick.wait_below_reference_share` of the trial's reference
    /// score (0 when off, when no sweep is left, or before any frame).
    pub(super) fn wait_below(&self) -> f32 {
        let share = self.config.pick.wait_below_reference_share;
        match self.threshold_calibration.reference() {
            Some(reference) if share > 0.0 && reference.is_finite() && self.sweeps_left() => {
                share * reference
            }
            _ => 0.0,
        }
    }

    /// The match score a candidate needs now, judging a frame whose
    /// candidates are `candidates`: the configured threshold, or the one
    /// calibrated from the trial's first frames ([`crate::threshold`]).
    pub(super) fn threshold(&self, candidates: &[Candidate]) -> f32 {
        let best = best_finite(candidates.iter().map(|c| c.score));
        self.threshold_calibration.threshold(self.config.threshold_mode(), best)
    }

    /// The threshold the server is asked to report from (never above any
    /// threshold the calibration may still set).
    pub(super) fn request_threshold(&self) -> f32 {
        self.threshold_calibration.request_threshold(self.config.threshold_mode())
    }

    /// The seal scores of the candidates at or above the threshold.
    pub(super) fn seal_samples(&self, candidates: &[Candidate]) -> Vec<f32> {
        let threshold = self.threshold(candidates);
        candidates.iter().filter(|c| c.score >= threshold).filter_map(|c| c.seal_score).collect()
    }

    /// The best candidate above threshold whose target the calibration
    /// accepts, passing over spots where one of the last attempts did not
    /// succeed: a covered or stuck part keeps its high score, and trying
    /// the next one first often frees it. Candidates whose seal score is
    /// below `min_seal_score` (another part over the grasp point) are passed
    /// over too. A frame whose only candidates are such spots counts as
    /// below threshold. With stereo `eyes`, near-best candidates go
    /// top-most first, each at its own height ([`super::height`]).
    pub(super) fn choose(
        &mut self,
        answer: &Answer,
        eyes: Option<&(image::GrayImage, image::GrayImage)>,
        report: &mut TrialReport,
    ) -> Option<Chosen> {
        self.spots.forget_old(self.seq);
        let spots = &self.spots;
        let threshold = self.threshold(&answer.candidates).max(self.wait_below());
        let floor = self.seal_floor(&answer.candidates);
        let min_confidence = if self.sweeps_left() { self.config.pick.min_box_confidence } else { 0.0 };
        let eligible: Vec<(usize, Candidate)> = answer
            .candidates
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, c)| {
                c.pickable(threshold, floor) && c.confident(min_confidence) && !spots.passes_over(c.center)
            })
            .collect();
        let mut depth_ms = 0.0;
        let mut refused = 0;
        let mut pick = None;
        let mut fallbacks = Vec::new();
        for mut r in self.pick_order(eligible, eyes, &mut depth_ms) {
            let (z, xy, height) = match self.pick_z(&mut r, eyes, &mut depth_ms) {
                ZChoice::At(z, xy, height) => (z, xy, height),
                ZChoice::Fallback(z, xy, height) => {
                    fallbacks.push((r.index, r.candidate, z, xy, height));
                    continue;
                }
                ZChoice::Skip => continue,
                ZChoice::Tilted => {
                    report.tilt_refusals += 1;
                    continue;
                }
                ZChoice::Leaning => {
                    report.leaning_refusals += 1;
                    continue;
                }
                ZChoice::Floor => {
                    report.floor_refusals += 1;
                    continue;
                }
            };
            pick = self.target_of((r.index, r.candidate), xy, z, height, &mut refused);
            if pick.is_some() {
                break;
            }
        }
        for (index, candidate, z, xy, height) in fallbacks {
            if pick.is_some() {
                break;
            }
            pick = self.target_of((index, candidate), xy, z, Some(height), &mut refused);
        }
        report.refused_targets += refused;
        report.depth_ms += depth_ms;
        self.update_status(|s| s.refused_targets += refused);
        if !answer.candidates.is_empty() {
            let chosen = pick.as_ref().map(|c| c.index);
            self.remembered_aims = (0..answer.candidates.len())
                .filter(|i| Some(*i) != chosen)
                .map(|i| answer.candidates[i])
                .collect();
        }
        pick
    }

    /// How the pick went: a robot error, else what the judge says.
    pub(super) fn judge_pick(&mut self, moved: &Result<(), dobot::RobotError>) -> (Outcome, String) {
        match moved {
            Err(e) => (Outcome::RobotError, e.to_string()),
            Ok(()) => match self.judge.outcome() {
                Some((true, d)) => (Outcome::Success, d),
                Some((false, d)) => (Outcome::Failure, d),
                None => (Outcome::Unverified, "no grasp sensor: awaiting review".into()),
            },
        }
    }

    /// Candidate `index` picked at `z` and robot `xy` (when its 3-D point
    /// gives one; else the calibration's map of its pixel), if the
    /// calibration accepts the target (a refusal is counted in `refused`).
    fn target_of(
        &self,
        (index, c): (usize, Candidate),
        xy: Option<[f64; 2]>,
        z: f64,
        height: Option<PickHeight>,
        refused: &mut u64,
    ) -> Option<Chosen> {
        let target = match xy {
            Some([x, y]) => self.calibration.check(x, y, z).map(|()| [x, y, z]),
            None => self.calibration.target([f64::from(c.center[0]), f64::from(c.center[1])], z),
        };
        match target {
            Ok(target) => Some(Chosen { index, target, height }),
            Err(e) => {
                *refused += 1;
                tracing::info!("target refused: {e}");
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_candidate_needs_its_score_and_its_seal() {
        let c = |score, seal_score| Candidate {
            center: [0.0; 2],
            bbox: [0.0; 4],
            score,
            seal_score,
            confidence: None,
            template_symmetry: None,
        };
        assert!(c(0.9, Some(0.97)).pickable(0.68, 0.95));
        assert!(!c(0.9, Some(0.80)).pickable(0.68, 0.95), "another part over the grasp point");
        assert!(!c(0.6, Some(0.99)).pickable(0.68, 0.95), "below threshold");
        assert!(c(0.9, None).pickable(0.68, 0.95), "a server that reports no seal score");
        assert!(c(0.9, Some(-0.2)).pickable(0.68, 0.0), "0 turns the check off");
    }

    fn memory(window: u64, stuck_after: u32) -> SpotMemory {
        SpotMemory::new(&PickSettings {
            avoid_repeat_px: 15.0,
            avoid_repeat_frames: window,
            stuck_after,
            ..PickSettings::default()
        })
    }

    #[test]
    fn a_failed_spot_is_passed_over_for_the_window_only() {
        let mut m = memory(3, 0);
        m.attempted([100.0, 100.0], 1, Outcome::Failure);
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
            m.attempted([200.0, 50.0], seq, Outcome::Failure);
            assert!(!m.passes_over([200.0, 50.0]), "not stuck after {seq}");
        }
        m.attempted([204.0, 52.0], 3, Outcome::Failure);
        m.forget_old(100);
        assert!(m.passes_over([201.0, 49.0]), "stuck after 3 failures, however old");
        m.attempted([400.0, 300.0], 4, Outcome::Failure);
        for seq in 5..=6 {
            m.attempted([400.0, 300.0], seq, Outcome::Failure);
        }
        assert!(m.passes_over([400.0, 300.0]), "a second stuck spot");
        // A textured frame; after the sweep, the pile moved at the first
        // spot only.
        let before =
            image::GrayImage::from_fn(640, 480, |x, y| image::Luma([((x * 7 + y * 13) % 251) as u8]));
        m.swept(&before, |px| px[0] < 300.0);
        assert!(m.passes_over([201.0, 49.0]), "stuck until a frame shows the pile changed");
        let mut after = before.clone();
        for (x, y) in (180..230).flat_map(|x| (30..80).map(move |y| (x, y))) {
            after.put_pixel(x, y, image::Luma([((x * 3 + y * 29) % 241) as u8]));
        }
        m.review(&after);
        assert!(!m.passes_over([201.0, 49.0]), "a sweep that changed the pile there gives it another chance");
        assert!(m.passes_over([400.0, 300.0]), "one out of reach stays stuck");
    }

    #[test]
    fn a_stuck_spot_the_sweep_left_as_it_was_stays_stuck() {
        let mut m = memory(0, 1);
        m.attempted([320.0, 240.0], 1, Outcome::Failure);
        m.attempted([100.0, 100.0], 2, Outcome::Failure);
        let frame = image::GrayImage::from_fn(640, 480, |x, y| image::Luma([((x * 7 + y * 13) % 251) as u8]));
        m.swept(&frame, |_| true);
        m.review(&frame);
        assert!(m.passes_over([320.0, 240.0]) && m.passes_over([100.0, 100.0]), "the same pile: still stuck");
        let nudged = image::GrayImage::from_fn(640, 480, |x, y| {
            image::Luma([(((x + 2) * 7 + (y + 1) * 13) % 251) as u8])
        });
        m.swept(&frame, |_| true);
        m.review(&nudged);
        assert!(m.passes_over([320.0, 240.0]) && m.passes_over([100.0, 100.0]), "nudged 2 px: still stuck");
        let plain = image::GrayImage::from_pixel(640, 480, image::Luma([128]));
        m.swept(&plain, |px| px[0] > 200.0);
        m.review(&plain);
        assert!(!m.passes_over([320.0, 240.0]), "a patch too plain to tell is forgiven");
        assert!(m.passes_over([100.0, 100.0]));
    }

    #[test]
    fn only_judged_failures_count_and_a_success_forgets_the_spot() {
        let mut m = memory(0, 2);
        m.attempted([10.0, 10.0], 1, Outcome::Unverified);
        m.attempted([10.0, 10.0], 2, Outcome::RobotError);
        assert!(!m.passes_over([10.0, 10.0]));
        m.attempted([10.0, 10.0], 3, Outcome::Failure);
        m.attempted([10.0, 10.0], 4, Outcome::Success);
        m.attempted([10.0, 10.0], 5, Outcome::Failure);
        assert!(!m.passes_over([10.0, 10.0]), "the count restarted after the success");
        assert!(!memory(0, 0).passes_over([10.0, 10.0]));
    }
}
