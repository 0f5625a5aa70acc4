//! ZNCC over the central disk of two equally sized images: how well a
//! template and the window it matched agree where a suction cup would seal.
//!
//! A part lying over the middle of a matched part barely moves the
//! full-window score (most of the window still agrees) but changes the
//! pixels under the cup; scoring only the disk shows it.

use super::{finish_score, VARIANCE_FLOOR};
use crate::image::ImageView;
use crate::KernelError;

/// ZNCC of `a` and `b` over the pixels whose centres lie within `radius`
/// pixels of the images' centre `((w − 1)/2, (h − 1)/2)`, each side minus
/// its own mean over the disk; 0 when either side is flat there. A radius
/// at least half the diagonal covers the whole image (the plain ZNCC). `a`
/// and `b` must be the same size; a negative or non-finite radius is
/// treated as 0 (the centre pixel only, hence 0).
pub fn disk_score(a: ImageView<'_>, b: ImageView<'_>, radius: f32) -> Result<f32, KernelError> {
    if (a.width(), a.height()) != (b.width(), b.height()) {
        return Err(KernelError::TemplateSize {
            expected_width: a.width(),
            expected_height: a.height(),
            actual_width: b.width(),
            actual_height: b.height(),
        });
    }
    let r = if radius.is_finite() { f64::from(radius.max(0.0)) } else { 0.0 };
    let (cx, cy) = ((a.width() as f64 - 1.0) / 2.0, (a.height() as f64 - 1.0) / 2.0);
    let inside = |x: usize, y: usize| (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r;
    let (mut n, mut sum_a, mut sum_b) = (0usize, 0.0f64, 0.0f64);
    for y in 0..a.height() {
        for (x, (&va, &vb)) in a.row(y).iter().zip(b.row(y)).enumerate() {
            if inside(x, y) {
                n += 1;
                sum_a += f64::from(va);
                sum_b += f64::from(vb);
            }
        }
    }
    if n == 0 {
        return Ok(0.0);
    }
    let (mean_a, mean_b) = (sum_a / n as f64, sum_b / n as f64);
    let (mut num, mut var_a, mut var_b) = (0.0, 0.0, 0.0);
    for y in 0..a.height() {
        for (x, (&va, &vb)) in a.row(y).iter().zip(b.row(y)).enumerate() {
            if inside(x, y) {
                let (da, db) = (f64::from(va) - mean_a, f64::from(vb) - mean_b);
                num += da * db;
                var_a += da * da;
                var_b += db * db;
            }
        }
    }
    let floor = n as f64 * VARIANCE_FLOOR;
    if var_a <= floor || var_b <= floor {
        return Ok(0.0);
    }
    Ok(finish_score(num / (var_a * var_b).sqrt()) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::GrayImage;
    use crate::zncc::reference;

    fn textured(w: usize, h: usize, phase: f32) -> GrayImage {
        let pixels =
            (0..w * h).map(|i| 0.5 + 0.4 * ((i % w) as f32 * 0.7 + (i / w) as f32 * 0.3 + phase).sin());
        GrayImage::new(w, h, pixels.collect()).expect("sizes match")
    }

    #[test]
    fn a_disk_covering_everything_is_the_plain_score() {
        let (a, b) = (textured(24, 20, 0.0), textured(24, 20, 0.9));
        let plain = reference::score_map(b.view(), a.view()).expect("same size").best().score;
        let disk = disk_score(a.view(), b.view(), 100.0).expect("same size");
        assert!((plain - disk).abs() < 1e-6, "{plain} vs {disk}");
    }

    #[test]
    fn only_the_disk_counts() {
        let a = textured(64, 64, 0.0);
        let mut pixels = a.pixels().to_vec();
        // Scribble over the corners, outside a radius-20 disk.
        for (i, v) in pixels.iter_mut().enumerate() {
            let (x, y) = ((i % 64) as f32 - 31.5, (i / 64) as f32 - 31.5);
            if x.hypot(y) > 28.0 {
                *v = 1.0 - *v * 0.3;
            }
        }
        let corners = GrayImage::new(64, 64, pixels.clone()).expect("size");
        assert!((disk_score(a.view(), corners.view(), 20.0).expect("same size") - 1.0).abs() < 1e-6);
        assert!(disk_score(a.view(), corners.view(), 45.0).expect("same size") < 0.9);
        // A part lying over a third of the disk.
        for (i, v) in pixels.iter_mut().enumerate() {
            if (i % 64) < 28 && (20..44).contains(&(i / 64)) {
                *v = 0.9;
            }
        }
        let covered = GrayImage::new(64, 64, pixels).expect("size");
        assert!(disk_score(a.view(), covered.view(), 20.0).expect("same size") < 0.8);
    }

    #[test]
    fn negated_flat_and_mismatched_images() {
        let a = textured(16, 16, 0.3);
        let negated = GrayImage::new(16, 16, a.pixels().iter().map(|v| 1.0 - v).collect()).expect("size");
        assert!((disk_score(a.view(), negated.view(), 6.0).expect("same size") + 1.0).abs() < 1e-6);
        let flat = GrayImage::new(16, 16, vec![0.4; 256]).expect("size");
        assert_eq!(disk_score(a.view(), flat.view(), 6.0).expect("same size"), 0.0);
        for r in [-3.0, f32::NAN, f32::INFINITY, 0.0] {
            assert_eq!(disk_score(a.view(), a.view(), r).expect("same size"), 0.0, "radius {r}");
        }
        let other = textured(16, 15, 0.0);
        assert!(disk_score(a.view(), other.view(), 6.0).is_err());
    }
}
