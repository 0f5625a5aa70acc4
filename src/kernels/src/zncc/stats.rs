//! Per-window normalisation from integral images, computed once per frame.

use super::VARIANCE_FLOOR;
use crate::image::ImageView;

/// `1 / sqrt(Σ (I - mean_window)²)` for every valid window position, or 0
/// where the window is flat. Built from `f64` integral images of the frame
/// with its global mean removed, which keeps the sums small and exact enough.
#[derive(Debug, Clone)]
pub(crate) struct WindowNorms {
    width: usize,
    inv_norm: Vec<f32>,
}

impl WindowNorms {
    /// Computes the map for windows of `tw x th` over `centered` (the frame
    /// minus its mean). The caller has checked that the window fits.
    pub(crate) fn new(centered: ImageView<'_>, tw: usize, th: usize) -> Self {
        let (fw, fh) = (centered.width(), centered.height());
        let stride = fw + 1;
        let mut sum = vec![0.0f64; stride * (fh + 1)];
        let mut sum_sq = vec![0.0f64; stride * (fh + 1)];
        for y in 0..fh {
            let (mut row_sum, mut row_sq) = (0.0, 0.0);
            for (x, &v) in centered.row(y).iter().enumerate() {
                let v = f64::from(v);
                row_sum += v;
                row_sq += v * v;
                let at = (y + 1) * stride + x + 1;
                sum[at] = sum[at - stride] + row_sum;
                sum_sq[at] = sum_sq[at - stride] + row_sq;
            }
        }
        let rect = |table: &[f64], x: usize, y: usize| {
            table[(y + th) * stride + x + tw] - table[y * stride + x + tw] - table[(y + th) * stride + x]
                + table[y * stride + x]
        };
        let n = (tw * th) as f64;
        let (out_w, out_h) = (fw - tw + 1, fh - th + 1);
        let mut inv_norm = Vec::with_capacity(out_w * out_h);
        for y in 0..out_h {
            for x in 0..out_w {
                let s = rect(&sum, x, y);
                let var_sum = rect(&sum_sq, x, y) - s * s / n;
                let inv = if var_sum > n * VARIANCE_FLOOR { 1.0 / var_sum.sqrt() } else { 0.0 };
                inv_norm.push(inv as f32);
            }
        }
        Self { width: out_w, inv_norm }
    }

    /// The inverse norms of valid row `y`.
    pub(crate) fn row(&self, y: usize) -> &[f32] {
        &self.inv_norm[y * self.width..(y + 1) * self.width]
    }

    /// Every inverse norm written twice in a row (`w0 w0 w1 w1 …`), to
    /// weight interleaved complex numerators of a template pair at once.
    pub(crate) fn interleaved(&self) -> Vec<f32> {
        self.inv_norm.iter().flat_map(|&v| [v, v]).collect()
    }
}
