//! The test oracle: ZNCC by its definition, in plain `f64` loops.
//!
//! Slow (every window recomputes its mean and variance) and obviously
//! right; the fast paths in this module are property-tested against it.

use super::{finish_score, ScoreMap, VARIANCE_FLOOR};
use crate::image::ImageView;
use crate::KernelError;

/// The full valid ZNCC map of `template` over `frame`, `(W-w+1) x (H-h+1)`.
pub fn score_map(frame: ImageView<'_>, template: ImageView<'_>) -> Result<ScoreMap, KernelError> {
    let (tw, th) = (template.width(), template.height());
    let (out_w, out_h) = super::valid_size(frame.width(), frame.height(), tw, th)?;
    let n = (tw * th) as f64;
    let t_mean = template.pixels().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let t_var: f64 = template.pixels().iter().map(|&v| (f64::from(v) - t_mean).powi(2)).sum();
    let mut data = Vec::with_capacity(out_w * out_h);
    for y in 0..out_h {
        for x in 0..out_w {
            let window = |u: usize, v: usize| f64::from(frame.row(y + v)[x + u]);
            let mut sum = 0.0;
            for v in 0..th {
                for u in 0..tw {
                    sum += window(u, v);
                }
            }
            let w_mean = sum / n;
            let (mut num, mut w_var) = (0.0, 0.0);
            for v in 0..th {
                for u in 0..tw {
                    let i = window(u, v) - w_mean;
                    let t = f64::from(template.row(v)[u]) - t_mean;
                    num += t * i;
                    w_var += i * i;
                }
            }
            let degenerate = w_var <= n * VARIANCE_FLOOR || t_var <= n * VARIANCE_FLOOR;
            let score = if degenerate { 0.0 } else { finish_score(num / (w_var * t_var).sqrt()) };
            data.push(score as f32);
        }
    }
    ScoreMap::new(out_w, out_h, data)
}
