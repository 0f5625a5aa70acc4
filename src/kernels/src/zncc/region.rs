//! Which pixels of a window a score compares: all of them, or the disk
//! around its centre, where a suction cup seals and the part itself lies.
//!
//! On a floor with strong texture of its own (a grid, perforated steel) a
//! whole-window score is held down by the floor around the part, which no
//! template reproduces; the disk leaves that floor out.

use std::ops::Range;

use super::VARIANCE_FLOOR;
use crate::image::ImageView;
use crate::KernelError;

/// The pixels of each window a [`super::MatchContext`] scores.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Region {
    /// Every pixel (OpenCV's `TM_CCOEFF_NORMED`, the paper's score).
    #[default]
    Window,
    /// The pixels whose centres lie within `radius` pixels of the window's
    /// centre `((w − 1)/2, (h − 1)/2)`, each side minus its own mean there:
    /// the full-frame form of [`super::disk_score`].
    Disk {
        /// Radius in pixels; at least 1.
        radius: f32,
    },
}

/// The smallest disk radius a [`Region::Disk`] may have: below it the disk
/// holds a handful of pixels, whose ZNCC says nothing.
pub const MIN_DISK_RADIUS: f32 = 1.0;

/// The disk of a `width × height` window, row by row: the columns of row
/// `y` that lie inside form one contiguous range (a disk is convex), empty
/// where the row misses it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DiskRuns {
    runs: Vec<Range<usize>>,
    count: usize,
}

impl DiskRuns {
    /// The disk of `radius` in a `width × height` window; a radius that is
    /// not finite or under [`MIN_DISK_RADIUS`] is refused.
    pub(crate) fn new(width: usize, height: usize, radius: f32) -> Result<Self, KernelError> {
        if !radius.is_finite() || radius < MIN_DISK_RADIUS {
            return Err(KernelError::DiskRadius { radius });
        }
        let r = f64::from(radius);
        let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
        let inside = |x: usize, y: usize| (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r;
        let runs: Vec<Range<usize>> = (0..height)
            .map(|y| {
                let start = (0..width).find(|&x| inside(x, y));
                let end = (0..width).rev().find(|&x| inside(x, y)).map(|x| x + 1);
                match (start, end) {
                    (Some(start), Some(end)) => start..end,
                    _ => 0..0,
                }
            })
            .collect();
        let count = runs.iter().map(|run| run.len()).sum();
        Ok(Self { runs, count })
    }

    /// The inside columns of each row, top to bottom.
    pub(crate) fn runs(&self) -> &[Range<usize>] {
        &self.runs
    }

    /// How many pixels lie inside.
    pub(crate) fn count(&self) -> usize {
        self.count
    }

    /// Whether pixel `(x, y)` lies inside.
    #[cfg(test)]
    pub(crate) fn contains(&self, x: usize, y: usize) -> bool {
        self.runs.get(y).is_some_and(|run| run.contains(&x))
    }
}

/// `1 / sqrt(Σ_disk (I − mean_disk)²)` for every valid window position of
/// `centered` (the frame minus its mean), or 0 where the disk is flat;
/// from `f64` running sums along each frame row, so each position costs
/// two lookups per disk row instead of one per pixel.
pub(crate) fn disk_inverse_norms(centered: ImageView<'_>, tw: usize, th: usize, disk: &DiskRuns) -> Vec<f32> {
    let (fw, fh) = (centered.width(), centered.height());
    let stride = fw + 1;
    let mut sum = vec![0.0f64; stride * fh];
    let mut sum_sq = vec![0.0f64; stride * fh];
    for y in 0..fh {
        let (mut row_sum, mut row_sq) = (0.0, 0.0);
        for (x, &v) in centered.row(y).iter().enumerate() {
            let v = f64::from(v);
            row_sum += v;
            row_sq += v * v;
            sum[y * stride + x + 1] = row_sum;
            sum_sq[y * stride + x + 1] = row_sq;
        }
    }
    let (out_w, out_h) = (fw - tw + 1, fh - th + 1);
    let n = disk.count() as f64;
    let mut inv_norm = Vec::with_capacity(out_w * out_h);
    let (mut s, mut sq) = (vec![0.0f64; out_w], vec![0.0f64; out_w]);
    for y in 0..out_h {
        s.fill(0.0);
        sq.fill(0.0);
        for (dy, run) in disk.runs().iter().enumerate().filter(|(_, run)| !run.is_empty()) {
            let row = (y + dy) * stride;
            let (sum_row, sq_row) = (&sum[row..row + stride], &sum_sq[row..row + stride]);
            let (start, end) = (run.start, run.end);
            for x in 0..out_w {
                s[x] += sum_row[x + end] - sum_row[x + start];
                sq[x] += sq_row[x + end] - sq_row[x + start];
            }
        }
        inv_norm.extend(s.iter().zip(&sq).map(|(&s, &sq)| {
            let var_sum = sq - s * s / n;
            if var_sum > n * VARIANCE_FLOOR {
                (1.0 / var_sum.sqrt()) as f32
            } else {
                0.0
            }
        }));
    }
    inv_norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disks_rows_are_the_pixels_within_its_radius() {
        let disk = DiskRuns::new(64, 64, 20.0).expect("radius");
        for y in 0..64 {
            for x in 0..64 {
                let inside = (x as f64 - 31.5).hypot(y as f64 - 31.5) <= 20.0;
                assert_eq!(disk.contains(x, y), inside, "({x}, {y})");
            }
        }
        assert_eq!(disk.count(), (0..64 * 64).filter(|i| disk.contains(i % 64, i / 64)).count());
        // About π·20², and the top rows miss it.
        assert!((disk.count() as f64 - std::f64::consts::PI * 400.0).abs() < 40.0, "{}", disk.count());
        assert!(disk.runs()[0].is_empty() && !disk.runs()[31].is_empty());
        // A radius past the half diagonal covers the window.
        assert_eq!(DiskRuns::new(10, 6, 6.0).expect("radius").count(), 60);
    }

    #[test]
    fn a_radius_under_one_or_not_finite_is_refused() {
        for radius in [0.0, 0.5, -3.0, f32::NAN, f32::INFINITY] {
            let refused = DiskRuns::new(64, 64, radius);
            assert!(matches!(refused, Err(KernelError::DiskRadius { .. })), "{radius}: {refused:?}");
        }
    }
}
