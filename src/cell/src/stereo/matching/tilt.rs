//! The top face's tilt at a matched ring.
//!
//! The whole ring is matched at one disparity, its centre's. A tilted
//! face's disparity changes across it: a plane's disparity is affine in
//! the rectified image, `d = d₀ + g_x·dx + g_y·dy`. So the ring is matched
//! again with such a disparity per pixel (the right strip read between its
//! whole columns linearly), over a grid of slopes `(g_x, g_y)` and centre
//! disparities near the whole ring's best, coarse then fine; the best
//! slope's plane, put through the rectified geometry, is the face, and its
//! normal the one [`GraspDepth::face`](super::GraspDepth) gives.
//! (Matching the ring's halves on their own, tried first, put each half's
//! disparity at its pixels' mean offset, where its texture is not, and
//! measured nuts tilted 30–50° at 5–17°.)

use super::{zncc, Ring, Strip, Template};

impl Template {
    /// Every `stride`th value, less their own mean, and their norm.
    pub(super) fn strided(&self, stride: usize) -> (Vec<f32>, f32) {
        let picked: Vec<f32> = self.values.iter().step_by(stride).copied().collect();
        let mean = picked.iter().sum::<f32>() / picked.len().max(1) as f32;
        let values: Vec<f32> = picked.iter().map(|v| v - mean).collect();
        let norm = values.iter().map(|v| v * v).sum::<f32>().sqrt();
        (values, norm)
    }
}
use crate::stereo::calibration::{cross, dot, norm, Rectified};

/// Largest disparity slope searched, pixels per pixel: a face tilted 50°
/// at 330 mm (`g = B·tan θ / Z`, B = 120 mm).
pub const MAX_SLOPE: f64 = 0.45;

/// Every how many of the ring's pixels the slope search reads (a ring
/// has about 1 700; a quarter of them decide a slope as well).
pub const PIXEL_STRIDE: usize = 4;

/// The coarse grid's step in slope, and the fine grid's around the best.
const COARSE_STEP: f64 = 0.1125;
const FINE_STEP: f64 = 0.0375;

/// Where the ring was matched: its centre in the rectified left image,
/// the left template, the right strip it was matched in, the disparity
/// of the strip's shift 0 (`d_hi`; shift `s` is disparity `d_hi − s`),
/// and the whole ring's best shift (sub-pixel).
pub(super) struct Matched<'a> {
    pub rect: &'a Rectified,
    pub ring: &'a Ring,
    /// The left ring's values less their mean, every [`PIXEL_STRIDE`]th.
    pub template: Vec<f32>,
    /// Their norm.
    pub template_norm: f32,
    pub right_strip: &'a Strip,
    pub centre: (f64, f64),
    pub d_hi: i64,
    pub s_best: f64,
}

/// The top face's plane as the slope search found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceFit {
    /// Its unit normal in the left eye's coordinates, towards the camera.
    pub normal: [f64; 3],
    /// The ring's score with the plane's disparities (on a quarter of its
    /// pixels).
    pub score: f32,
}

/// A slope and centre shift, and what they score.
#[derive(Clone, Copy)]
struct Fit {
    gx: f64,
    gy: f64,
    s: f64,
    score: f32,
}

impl Matched<'_> {
    /// The right strip's value at row `row`, fractional column `col`
    /// (NaN outside it).
    fn right_at(&self, row: usize, col: f64) -> f32 {
        let c0 = col.floor();
        if c0 < 0.0 || c0 + 1.0 >= self.right_strip.width as f64 {
            return f32::NAN;
        }
        let t = (col - c0) as f32;
        let i = c0 as usize;
        self.right_strip.at(row, i) * (1.0 - t) + self.right_strip.at(row, i + 1) * t
    }

    /// The ring's score with centre shift `s` and slope `(gx, gy)`, over
    /// every [`PIXEL_STRIDE`]th of its pixels; NaN where it leaves the strip.
    fn score(&self, s: f64, gx: f64, gy: f64, buffer: &mut Vec<f32>) -> f32 {
        let r = self.ring.r;
        buffer.clear();
        for &(dx, dy) in self.ring.offsets.iter().step_by(PIXEL_STRIDE) {
            // Disparity d = (d_hi − s) + gx·dx + gy·dy puts the pixel on
            // column r + (d_hi − d) + dx.
            let col = r as f64 + s - gx * dx as f64 - gy * dy as f64 + dx as f64;
            let v = self.right_at((dy + r) as usize, col);
            if v.is_nan() {
                return f32::NAN;
            }
            buffer.push(v);
        }
        zncc(&self.template, self.template_norm, buffer.iter().copied())
    }

    /// The best fit over slopes `centre ± half` at `step` and centre
    /// shifts `s ± ½`.
    fn grid(&self, centre: (f64, f64), half: f64, step: f64, s: f64) -> Option<Fit> {
        let n = (half / step).round() as i64;
        let mut best: Option<Fit> = None;
        let mut buffer = Vec::with_capacity(self.template.len());
        for i in -n..=n {
            for j in -n..=n {
                let (gx, gy) = (centre.0 + i as f64 * step, centre.1 + j as f64 * step);
                for k in -1..=1 {
                    let s = s + 0.5 * k as f64;
                    let score = self.score(s, gx, gy, &mut buffer);
                    if score.is_finite() && best.is_none_or(|b| score > b.score) {
                        best = Some(Fit { gx, gy, s, score });
                    }
                }
            }
        }
        best
    }

    /// The face's plane, or `None` when the ring left the strip at every
    /// slope.
    pub fn face(&self) -> Option<FaceFit> {
        let coarse = self.grid((0.0, 0.0), MAX_SLOPE, COARSE_STEP, self.s_best)?;
        let fine = self.grid((coarse.gx, coarse.gy), COARSE_STEP, FINE_STEP, coarse.s)?;
        let (u, v) = self.centre;
        let d = (self.d_hi as f64) - fine.s;
        let reach = self.ring.r as f64;
        let at = |du: f64, dv: f64| self.rect.point(u + du, v + dv, d + fine.gx * du + fine.gy * dv);
        let (left, right) = (at(-reach, 0.0), at(reach, 0.0));
        let (upper, lower) = (at(0.0, -reach), at(0.0, reach));
        let across = [0, 1, 2].map(|i| right[i] - left[i]);
        let down = [0, 1, 2].map(|i| lower[i] - upper[i]);
        let n = cross(across, down);
        let length = norm(n);
        if length.is_nan() || length <= 1e-9 {
            return None;
        }
        // Towards the camera (at the origin): against the point's direction.
        let sign = if dot(n, at(0.0, 0.0)) > 0.0 { -1.0 } else { 1.0 };
        Some(FaceFit { normal: n.map(|x| sign * x / length), score: fine.score })
    }
}
