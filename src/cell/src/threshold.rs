//! The match threshold, fixed or calibrated from the cell's own frames.
//!
//! A candidate is picked only if its match score reaches the threshold:
//! the paper's 0.68 for full-frame matching and 0.5 for refined YOLO boxes,
//! both chosen on the paper's renderer. A camera the models never saw
//! scores every nut lower, free ones included: where the paper style gives
//! a fresh bin's best nut 0.98–0.99 in full-frame matching, our own
//! randomized training style gave 0.69–0.83 and a style no model was
//! trained on 0.62–0.82, and a loop with the fixed 0.68 stalled there with
//! nuts left in the bin.
//!
//! The calibrated threshold scales the tuned one by how well free nuts
//! match on this cell. From the trial's first frames it takes the
//! reference `R` ([`crate::reference`]: the highest of each frame's best
//! match score; the first frame's is a template search fitted to a free
//! nut, while the next ones may be matches of that template after its nut
//! was picked, which in our own styles scored as low as 0.76), and asks a
//! candidate to score at least the tuned threshold's share of it:
//! `threshold = tuned · R / R_tuned`, where `R_tuned` is the reference
//! measured where the threshold was tuned. It never rises above the tuned
//! threshold (a camera on which nuts match better keeps it) and never falls
//! more than [`MAX_DROP`] below it (a trial that starts on an empty bin sets
//! a reference of an empty bin, and should not then pick at floor
//! texture). Until the first frame has been seen, a frame is judged by its
//! own best score.

use crate::reference::FirstFrames;

/// The most the calibration may lower the tuned threshold, as a share of it.
/// On our training styles an empty bin's best full-frame match scores
/// 0.06–0.11, a sixth of the tuned 0.68; at 0.41, the lowest threshold
/// this allows, such a frame stays well below.
pub const MAX_DROP: f32 = 0.4;

/// How the match threshold is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MatchThreshold {
    /// A fixed threshold.
    Fixed(f32),
    /// Calibrated from the trial's first frames.
    Calibrated {
        /// The threshold as tuned, and the highest the calibration may set.
        tuned: f32,
        /// The reference score where `tuned` was chosen.
        tuned_reference: f32,
    },
}

impl MatchThreshold {
    /// The lowest threshold this mode can ever set.
    pub fn lowest(self) -> f32 {
        match self {
            MatchThreshold::Fixed(t) => t,
            MatchThreshold::Calibrated { tuned, .. } => tuned * (1.0 - MAX_DROP),
        }
    }
}

/// The threshold a reference score gives.
pub fn threshold_for(reference: f32, tuned: f32, tuned_reference: f32) -> f32 {
    let scaled = tuned * reference / tuned_reference;
    if scaled.is_finite() {
        scaled.clamp(tuned * (1.0 - MAX_DROP), tuned)
    } else {
        tuned
    }
}

/// The calibration's state over one trial.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ThresholdCalibration {
    first_frames: FirstFrames,
}

impl ThresholdCalibration {
    /// Notes a frame's best match score (during the first frames only).
    pub fn observe(&mut self, best: Option<f32>) {
        self.first_frames.observe(best);
    }

    /// The reference match score so far, if a frame has been seen.
    pub fn reference(&self) -> Option<f32> {
        self.first_frames.highest()
    }

    /// The threshold `mode` sets for a frame whose best score is
    /// `frame_best`: the fixed one, or from the reference (the frame's own
    /// best until a frame has been observed; the tuned threshold when
    /// neither is known).
    pub fn threshold(&self, mode: MatchThreshold, frame_best: Option<f32>) -> f32 {
        match mode {
            MatchThreshold::Fixed(t) => t,
            MatchThreshold::Calibrated { tuned, tuned_reference } => self
                .reference()
                .or(frame_best.filter(|b| b.is_finite()))
                .map_or(tuned, |r| threshold_for(r, tuned, tuned_reference)),
        }
    }

    /// The threshold to ask the server to report from: the one in force once
    /// the reference is final, and until then the lowest the calibration
    /// could still set, so that no candidate it will accept goes unreported.
    pub fn request_threshold(&self, mode: MatchThreshold) -> f32 {
        if self.first_frames.settled() {
            self.threshold(mode, None)
        } else {
            mode.lowest()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEMPLATE: MatchThreshold = MatchThreshold::Calibrated { tuned: 0.68, tuned_reference: 0.98 };

    #[test]
    fn the_threshold_scales_with_the_reference_between_its_bounds() {
        assert!(
            (threshold_for(0.98, 0.68, 0.98) - 0.68).abs() < 1e-6,
            "the tuned camera keeps the tuned threshold"
        );
        assert!((threshold_for(0.72, 0.68, 0.98) - 0.68 * 0.72 / 0.98).abs() < 1e-6);
        assert_eq!(threshold_for(0.999, 0.68, 0.98), 0.68, "never above the tuned threshold");
        assert!(
            (threshold_for(0.1, 0.68, 0.98) - 0.408).abs() < 1e-6,
            "an empty bin's reference: the lowest"
        );
        assert_eq!(
            threshold_for(0.7, 0.68, 0.0),
            0.68,
            "a degenerate tuned reference keeps the tuned threshold"
        );
        assert!((TEMPLATE.lowest() - 0.408).abs() < 1e-6);
        assert_eq!(MatchThreshold::Fixed(0.5).lowest(), 0.5);
    }

    #[test]
    fn a_trial_is_judged_by_its_first_frames_and_the_server_asked_for_the_lowest_until_then() {
        let mut c = ThresholdCalibration::default();
        assert_eq!(c.threshold(TEMPLATE, None), 0.68, "nothing known: the tuned threshold");
        let own = c.threshold(TEMPLATE, Some(0.72));
        assert!((own - threshold_for(0.72, 0.68, 0.98)).abs() < 1e-6, "the first frame judges itself");
        assert!((c.request_threshold(TEMPLATE) - TEMPLATE.lowest()).abs() < 1e-6);
        for best in [Some(0.72), None, Some(0.60), Some(0.70), Some(0.90)] {
            c.observe(best);
        }
        assert_eq!(c.reference(), Some(0.72), "the highest of the first three frames' best");
        let settled = c.threshold(TEMPLATE, Some(0.1));
        assert!(
            (settled - threshold_for(0.72, 0.68, 0.98)).abs() < 1e-6,
            "a later frame's own score counts for nothing"
        );
        assert_eq!(
            c.request_threshold(TEMPLATE),
            settled,
            "once settled, the server is asked for the threshold in force"
        );
        c.observe(Some(0.2));
        assert_eq!(c.threshold(TEMPLATE, None), settled);
        assert_eq!(c.threshold(MatchThreshold::Fixed(0.68), Some(0.3)), 0.68);
        assert_eq!(c.request_threshold(MatchThreshold::Fixed(0.68)), 0.68);
    }
}
