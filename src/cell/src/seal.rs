//! The seal check's floor, fixed or calibrated from the cell's own frames.
//!
//! A candidate is picked only if its template matches the frame well over
//! the suction cup's seal disk (its seal score); below the floor another
//! part likely lies over the grasp point, or the nut is tilted too far to
//! seal. On the frames we trained and tuned on, free nuts seal at
//! 0.97–0.99 and a fixed floor of 0.95 works. A camera the models never
//! saw scores everything lower (free nuts at 0.77–0.90 on another
//! renderer's frames), and a fixed floor then refuses every candidate.
//!
//! The calibrated floor measures what a free nut scores on this cell. From
//! the first frames of a trial (a fresh bin, whose best candidate is
//! nearly always a free nut on top of the pile) it takes the reference `R`
//! ([`crate::reference`]): the median, over the first
//! [`CALIBRATION_FRAMES`] frames, of each frame's best seal score. (The
//! median of each frame's best five, tried first, let covered nuts set the
//! reference in `overlap` bins, where a frame holds one or two free nuts and
//! several covered ones: the floor fell to its lowest and the cell picked
//! covered nuts.) The floor then asks a candidate to be no more than
//! `1 + margin` times as dissimilar as the reference:
//! `floor = 1 − (1 + margin)·(1 − R)`. With the default margin of 2.3 a
//! reference of 0.985 (our training styles) gives 0.95, the fixed floor
//! that was tuned there; a reference of 0.88 gives 0.60. The calibration
//! only ever lowers the tuned floor (`at_most`, the cell's
//! `pick.min_seal_score`): a camera on which free nuts seal better than
//! 0.985 keeps 0.95, which a reference of 0.995 would otherwise raise to
//! 0.98, refusing free nuts that seal at 0.95-0.97 (seen in paper-style
//! picking trials). Until the first frame has been seen, and for a frame
//! with no candidate, the reference is that frame's own.
//!
//! A frame whose best seal score is under [`LOWEST_FLOOR`] does not count
//! towards the reference: the lowest floor would refuse its own best
//! candidate, so it shows no free nut the calibration could measure (a
//! template search fitted to a washer on another renderer's frame sealed
//! at 0.24; floor texture seals at 0.0–0.3). While such a frame counted it
//! held the floor at its lowest for the whole trial, however well the free
//! nuts of later frames sealed. It is judged by its own best score, and a
//! later frame sets the reference. (A higher bound, 0.79, under which a
//! reference sets the lowest floor anyway, was tried and not adopted: on a
//! style whose free nuts seal at 0.7–0.8 it raised the floor over them;
//! `models/eval/seal_reference/README.md`.)

use crate::reference::{best_finite, FirstFrames};

pub use crate::reference::CALIBRATION_FRAMES;

/// How much more dissimilar than the reference a candidate may be, by default.
pub const DEFAULT_MARGIN: f32 = 2.3;

/// Lowest floor a calibration may set: below it a seal score says nothing.
pub const LOWEST_FLOOR: f32 = 0.3;

/// How the seal floor is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SealFloor {
    /// No seal check (the paper's loop).
    Off,
    /// A fixed floor.
    Fixed(f32),
    /// Calibrated from the trial's first frames with this margin, never
    /// above `at_most`.
    Calibrated {
        /// `floor = 1 − (1 + margin)·(1 − reference)`.
        margin: f32,
        /// The highest floor the calibration may set (the tuned fixed floor).
        at_most: f32,
    },
}

/// The calibration's state over one trial.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SealCalibration {
    first_frames: FirstFrames,
}

/// The floor a reference seal score gives with `margin`.
pub fn floor_for(reference: f32, margin: f32) -> f32 {
    (1.0 - (1.0 + margin) * (1.0 - reference)).clamp(LOWEST_FLOOR, 1.0)
}

impl SealCalibration {
    /// Notes a frame's candidates' seal scores for a floor set as `mode`
    /// says: its best one counts, during the first [`CALIBRATION_FRAMES`]
    /// frames whose best reaches [`LOWEST_FLOOR`] (later frames change
    /// nothing).
    pub fn observe(&mut self, mode: SealFloor, seal_scores: &[f32]) {
        if matches!(mode, SealFloor::Calibrated { .. }) {
            let best = best_finite(seal_scores.iter().copied());
            self.first_frames.observe(best.filter(|&b| b >= LOWEST_FLOOR));
        }
    }

    /// The reference seal score so far, if a frame has been seen.
    pub fn reference(&self) -> Option<f32> {
        self.first_frames.median()
    }

    /// Whether the reference is final.
    pub fn settled(&self) -> bool {
        self.first_frames.settled()
    }

    /// The floor `mode` sets for a frame whose candidates seal at
    /// `frame_scores`: fixed, off (0), or from the reference (the frame's
    /// own best score until a frame has been observed).
    pub fn floor(&self, mode: SealFloor, frame_scores: &[f32]) -> f32 {
        match mode {
            SealFloor::Off => 0.0,
            SealFloor::Fixed(f) => f,
            SealFloor::Calibrated { margin, at_most } => self
                .reference()
                .or(best_finite(frame_scores.iter().copied()))
                .map_or(0.0, |r| floor_for(r, margin).min(at_most)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_reproduces_the_tuned_one_in_style_and_follows_a_darker_camera() {
        assert!((floor_for(0.985, DEFAULT_MARGIN) - 0.95).abs() < 0.002);
        assert!((floor_for(0.88, DEFAULT_MARGIN) - 0.604).abs() < 0.002);
        assert_eq!(floor_for(0.5, DEFAULT_MARGIN), LOWEST_FLOOR, "never below the lowest floor");
        assert_eq!(floor_for(1.0, DEFAULT_MARGIN), 1.0);
    }

    #[test]
    fn the_reference_comes_from_the_best_scores_of_the_first_frames_only() {
        let mut c = SealCalibration::default();
        let mode = SealFloor::Calibrated { margin: DEFAULT_MARGIN, at_most: 0.95 };
        // Before any frame, a frame is judged by its own best score.
        let first = [0.88, 0.70, 0.61, 0.40, 0.30];
        assert!((c.floor(mode, &first) - floor_for(0.88, DEFAULT_MARGIN)).abs() < 1e-6);
        assert_eq!(c.floor(mode, &[]), 0.0, "nothing to judge by: no floor");
        c.observe(mode, &first);
        c.observe(mode, &[f32::NAN]);
        assert!(!c.settled(), "a frame without a finite score does not count");
        assert_eq!(c.reference(), Some(0.88), "the covered nuts' 0.70 to 0.30 do not count");
        // A frame whose only candidates are covered nuts does not drag the
        // reference down: the median of the three frames' best is kept.
        c.observe(mode, &[0.92, 0.91]);
        c.observe(mode, &[0.65, 0.55]);
        assert_eq!(c.reference(), Some(0.88));
        assert!(c.settled());
        let settled = c.reference();
        c.observe(mode, &[0.2, 0.2, 0.2]);
        assert_eq!(c.reference(), settled, "frames after the first three change nothing");
        assert_eq!(c.floor(SealFloor::Fixed(0.95), &first), 0.95);
        let mut fixed = SealCalibration::default();
        fixed.observe(SealFloor::Fixed(0.95), &first);
        assert_eq!(fixed.reference(), None, "a fixed floor keeps no reference");
        assert_eq!(c.floor(SealFloor::Off, &first), 0.0);
    }

    #[test]
    fn the_calibration_lowers_the_tuned_floor_but_never_raises_it() {
        let mut c = SealCalibration::default();
        let mode = SealFloor::Calibrated { margin: DEFAULT_MARGIN, at_most: 0.95 };
        c.observe(mode, &[0.999, 0.998, 0.997, 0.996, 0.995]);
        assert!(floor_for(c.reference().expect("reference"), DEFAULT_MARGIN) > 0.98);
        assert_eq!(c.floor(mode, &[]), 0.95, "a camera that seals free nuts at 0.997 keeps the tuned 0.95");
        let mut dim = SealCalibration::default();
        dim.observe(mode, &[0.88; 5]);
        assert!((dim.floor(mode, &[]) - floor_for(0.88, DEFAULT_MARGIN)).abs() < 1e-6);
    }

    #[test]
    fn a_frame_whose_best_candidate_the_lowest_floor_refuses_does_not_set_the_reference() {
        let mode = SealFloor::Calibrated { margin: DEFAULT_MARGIN, at_most: 0.95 };
        let mut c = SealCalibration::default();
        // First frames whose best candidates are a washer the template
        // search fitted (0.24) and floor texture (0.1): no free nut to measure.
        let washer = [0.24, 0.1];
        c.observe(mode, &washer);
        c.observe(mode, &[0.1]);
        assert_eq!(c.reference(), None);
        assert_eq!(c.floor(mode, &washer), LOWEST_FLOOR, "such a frame is judged by its own best");
        // Then free nuts at 0.97: they set the reference, and a covered nut
        // at 0.6 no longer passes.
        for _ in 0..CALIBRATION_FRAMES {
            c.observe(mode, &[0.97, 0.6]);
        }
        assert!(c.settled());
        let floor = c.floor(mode, &[0.6]);
        assert!((floor - floor_for(0.97, DEFAULT_MARGIN)).abs() < 1e-6 && floor > 0.6, "{floor}");
        // A dark camera whose free nuts seal at the lowest floor still sets it.
        let mut dark = SealCalibration::default();
        dark.observe(mode, &[LOWEST_FLOOR, 0.2]);
        assert_eq!(dark.reference(), Some(LOWEST_FLOOR));
    }
}
