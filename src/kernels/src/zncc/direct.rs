//! Direct correlation by dot products: the fast path when there are few
//! positions to score (a template the size of its target, or a small window
//! around a candidate box).

use pulp::{Simd, WithSimd};

use super::simd;
use crate::image::ImageView;

/// The frame (mean removed) and the template size it will be scored with.
#[derive(Debug, Clone)]
pub(crate) struct DirectCorrelator {
    frame: Vec<f32>,
    frame_sum: f64,
    frame_width: usize,
    out_width: usize,
    out_height: usize,
    template_width: usize,
    template_height: usize,
}

impl DirectCorrelator {
    pub(crate) fn new(centered: ImageView<'_>, tw: usize, th: usize) -> Self {
        Self {
            frame: centered.pixels().to_vec(),
            frame_sum: centered.pixels().iter().map(|&v| f64::from(v)).sum(),
            frame_width: centered.width(),
            out_width: centered.width() - tw + 1,
            out_height: centered.height() - th + 1,
            template_width: tw,
            template_height: th,
        }
    }

    /// Calls `sink(y, numerators)` for every valid row, where numerators are
    /// `Σ T'·I` at each position of that row.
    pub(crate) fn correlate(&self, template: &[f32], sink: &mut dyn FnMut(usize, &[f32])) {
        simd::dispatch(Rows { correlator: self, template, sink });
    }
}

/// One template's correlation, run inside [`simd::dispatch`] so the row
/// dot products pay for the instruction-set choice once.
struct Rows<'a, 'b> {
    correlator: &'a DirectCorrelator,
    template: &'a [f32],
    sink: &'a mut (dyn FnMut(usize, &[f32]) + 'b),
}

impl WithSimd for Rows<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Rows { correlator: c, template, sink } = self;
        let (tw, th) = (c.template_width, c.template_height);
        let mut row = vec![0.0f32; c.out_width];
        for y in 0..c.out_height {
            for (x, out) in row.iter_mut().enumerate() {
                let mut total = 0.0f64;
                for v in 0..th {
                    let start = (y + v) * c.frame_width + x;
                    total += f64::from(simd::dot_lanes(
                        simd,
                        &template[v * tw..(v + 1) * tw],
                        &c.frame[start..start + tw],
                    ));
                }
                *out = total as f32;
            }
            sink(y, &row);
        }
    }
}

impl DirectCorrelator {
    /// The frame with its mean removed, row-major.
    pub(crate) fn centered_frame(&self) -> &[f32] {
        &self.frame
    }

    /// `Σ I` over the centred frame (zero up to rounding).
    pub(crate) fn frame_sum(&self) -> f64 {
        self.frame_sum
    }
}
