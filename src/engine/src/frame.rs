//! Frames as the matcher sees them: gray, at the templates' scale.

use kernels::image::{GrayImage, ImageView};
use vision::frame::PixelFormat;
use vision::{FrameView, TEMPLATE_SIDE};

use crate::EngineError;

/// Smallest frame side the engine accepts: one template must fit.
pub const MIN_FRAME_SIDE: usize = TEMPLATE_SIDE;

/// The frame in gray, 0..1 (BT.601 luma for RGB).
pub fn to_gray(frame: &FrameView<'_>) -> Result<GrayImage, EngineError> {
    if frame.width() < MIN_FRAME_SIDE || frame.height() < MIN_FRAME_SIDE {
        return Err(EngineError::Input(format!(
            "frame of {}x{} is smaller than one {TEMPLATE_SIDE}x{TEMPLATE_SIDE} template",
            frame.width(),
            frame.height()
        )));
    }
    let gray = match frame.format() {
        PixelFormat::Gray => GrayImage::from_luma8(frame.width(), frame.height(), frame.data()),
        PixelFormat::Rgb => GrayImage::from_rgb8(frame.width(), frame.height(), frame.data()),
    };
    Ok(gray?)
}

/// Checks a scale (frame pixels per template pixel).
pub fn check_scale(scale: f32) -> Result<(), EngineError> {
    if !(scale.is_finite() && (0.25..=8.0).contains(&scale)) {
        return Err(EngineError::Input(format!(
            "scale {scale} is outside 0.25..=8 frame pixels per template pixel"
        )));
    }
    Ok(())
}

/// Bilinear sample of `image` at `(x, y)` (pixel centres at integers), with
/// the border repeated outside.
#[inline]
fn sample(image: ImageView<'_>, x: f32, y: f32) -> f32 {
    let (w, h) = (image.width(), image.height());
    let x = x.clamp(0.0, (w - 1) as f32);
    let y = y.clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let px = image.pixels();
    let top = px[y0 * w + x0] + (px[y0 * w + x1] - px[y0 * w + x0]) * fx;
    let bottom = px[y1 * w + x0] + (px[y1 * w + x1] - px[y1 * w + x0]) * fx;
    top + (bottom - top) * fy
}

/// A `width × height` window whose pixel `(u, v)` shows the frame at
/// `(left + (u + 0.5)·scale − 0.5, top + (v + 0.5)·scale − 0.5)`: the region
/// from `(left, top)` of `width·scale × height·scale` frame pixels, resampled
/// bilinearly (border repeated where it leaves the frame).
pub fn window(
    image: ImageView<'_>,
    left: f32,
    top: f32,
    width: usize,
    height: usize,
    scale: f32,
) -> GrayImage {
    let mut data = Vec::with_capacity(width * height);
    for v in 0..height {
        let y = top + (v as f32 + 0.5) * scale - 0.5;
        for u in 0..width {
            data.push(sample(image, left + (u as f32 + 0.5) * scale - 0.5, y));
        }
    }
    // Sizes are positive and every sample is finite (inputs are finite).
    GrayImage::new(width.max(1), height.max(1), data).unwrap_or_else(|_| empty())
}

fn empty() -> GrayImage {
    GrayImage::new(1, 1, vec![0.0]).unwrap_or_else(|_| unreachable!("a 1x1 image is valid"))
}

/// The frame resampled to template scale (`1/scale` of its size); a scale of 1 copies it.
pub fn to_template_scale(image: &GrayImage, scale: f32) -> GrayImage {
    if scale == 1.0 {
        return image.clone();
    }
    let w = ((image.width() as f32 / scale).round() as usize).max(1);
    let h = ((image.height() as f32 / scale).round() as usize).max(1);
    window(image.view(), 0.0, 0.0, w, h, scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_at_scale_one_is_a_crop_and_repeats_the_border() {
        let img = GrayImage::new(3, 2, vec![0.0, 0.1, 0.2, 0.3, 0.4, 0.5]).expect("image");
        let w = window(img.view(), 1.0, 0.0, 2, 2, 1.0);
        assert_eq!(w.pixels(), &[0.1, 0.2, 0.4, 0.5]);
        let outside = window(img.view(), 2.0, 1.0, 2, 2, 1.0);
        assert_eq!(outside.pixels(), &[0.5; 4]);
    }

    #[test]
    fn halving_averages_pairs() {
        let img = GrayImage::new(4, 2, vec![0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]).expect("image");
        let half = to_template_scale(&img, 2.0);
        assert_eq!((half.width(), half.height()), (2, 1));
        assert!(half.pixels().iter().all(|&v| (v - 0.5).abs() < 1e-6));
    }

    #[test]
    fn small_frames_and_wild_scales_are_refused() {
        let data = vec![0u8; 32 * 32];
        let frame = FrameView::gray(32, 32, &data).expect("frame");
        assert!(to_gray(&frame).is_err());
        for s in [0.0, -1.0, f32::NAN, 100.0] {
            assert!(check_scale(s).is_err());
        }
        assert!(check_scale(1.0).is_ok());
    }
}
