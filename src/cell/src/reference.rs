//! A trial's reference score: what the best candidate of a fresh bin
//! scores on this cell, from the trial's first frames.
//!
//! A fresh bin's best candidate is nearly always a free nut on top of the
//! pile, so the best score of each of the first [`CALIBRATION_FRAMES`]
//! frames says what a free nut scores on this camera. The seal floor
//! ([`crate::seal`]) takes their median (one frame whose best is a covered
//! nut does not move a median of three); the match threshold
//! ([`crate::threshold`]) takes the highest (a frame matched with a
//! template fitted to a nut since picked scores low, and only the
//! reference's falling lowers the threshold).

/// Frames of a trial that set a reference.
pub const CALIBRATION_FRAMES: usize = 3;

/// The best scores of a trial's first frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FirstFrames {
    /// One finite best score per calibration frame seen so far.
    samples: Vec<f32>,
}

/// The median of `values` (which must not be empty).
fn median(values: &mut [f32]) -> f32 {
    values.sort_by(f32::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}

/// The highest finite value of `scores`, if any.
pub fn best_finite(scores: impl IntoIterator<Item = f32>) -> Option<f32> {
    scores.into_iter().filter(|s| s.is_finite()).max_by(f32::total_cmp)
}

impl FirstFrames {
    /// Notes a frame's best score (during the first [`CALIBRATION_FRAMES`]
    /// frames that have one; a frame without a finite score does not count,
    /// and later frames change nothing).
    pub fn observe(&mut self, best: Option<f32>) {
        if let Some(b) = best.filter(|b| b.is_finite()) {
            if !self.settled() {
                self.samples.push(b);
            }
        }
    }

    /// The median of the frames' best scores so far, if a frame has been seen.
    pub fn median(&self) -> Option<f32> {
        (!self.samples.is_empty()).then(|| median(&mut self.samples.clone()))
    }

    /// The highest of the frames' best scores so far, if a frame has been seen.
    pub fn highest(&self) -> Option<f32> {
        best_finite(self.samples.iter().copied())
    }

    /// Whether any frame has been seen.
    pub fn seen(&self) -> bool {
        !self.samples.is_empty()
    }

    /// Whether the reference is final.
    pub fn settled(&self) -> bool {
        self.samples.len() >= CALIBRATION_FRAMES
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_references_come_from_the_first_frames_best_scores_only() {
        let mut f = FirstFrames::default();
        assert_eq!((f.median(), f.highest(), f.seen()), (None, None, false));
        f.observe(Some(0.88));
        f.observe(None);
        f.observe(Some(f32::NAN));
        assert!(f.seen() && !f.settled(), "frames without a finite score do not count");
        f.observe(Some(0.92));
        assert_eq!(f.median(), Some(0.90));
        f.observe(Some(0.65));
        assert!(f.settled());
        assert_eq!(f.median(), Some(0.88), "one low frame does not move the median");
        assert_eq!(f.highest(), Some(0.92));
        f.observe(Some(0.99));
        assert_eq!(
            (f.median(), f.highest()),
            (Some(0.88), Some(0.92)),
            "frames after the first three change nothing"
        );
        assert_eq!(best_finite([0.2, f32::NAN, 0.7, 0.4]), Some(0.7));
        assert_eq!(best_finite([f32::NAN]), None);
    }
}
