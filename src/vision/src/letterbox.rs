//! The detector's input: the frame scaled to fit a square, centred on gray 114.
//!
//! This is the rule ultralytics trains and predicts with (`LetterBox`, centre
//! mode): scale `r = min(S / w, S / h)`, new size `round(w·r) × round(h·r)`
//! (ties to even, as Python rounds), bilinear resampling with half-pixel
//! centres (OpenCV's `INTER_LINEAR`), rounded to 8 bits, then padding of
//! value 114 split so that the top and left get the smaller half.

use crate::frame::FrameView;

/// Gray level of the padding.
pub const PAD_VALUE: u8 = 114;

/// How a frame was placed inside the square input, to map boxes back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Input pixels per frame pixel.
    pub scale: f32,
    /// Columns of padding on the left.
    pub pad_x: usize,
    /// Rows of padding on top.
    pub pad_y: usize,
    /// Width of the scaled frame inside the input.
    pub scaled_width: usize,
    /// Height of the scaled frame inside the input.
    pub scaled_height: usize,
}

impl Placement {
    /// Where a frame of `width × height` goes in a square input of side `side`.
    pub fn new(width: usize, height: usize, side: usize) -> Self {
        let scale = (side as f64 / width as f64).min(side as f64 / height as f64);
        let scaled_width = ((width as f64 * scale).round_ties_even() as usize).clamp(1, side);
        let scaled_height = ((height as f64 * scale).round_ties_even() as usize).clamp(1, side);
        Self {
            scale: scale as f32,
            pad_x: (side - scaled_width) / 2,
            pad_y: (side - scaled_height) / 2,
            scaled_width,
            scaled_height,
        }
    }

    /// Maps a point of the input back to frame pixels.
    pub fn to_frame(&self, x: f32, y: f32) -> (f32, f32) {
        ((x - self.pad_x as f32) / self.scale, (y - self.pad_y as f32) / self.scale)
    }
}

/// Source index pair and the weight of the second, for one output coordinate
/// (OpenCV's rule: half-pixel centres, clamped at the borders).
fn taps(dst: usize, src_len: usize, dst_len: usize) -> (usize, usize, f32) {
    let ratio = src_len as f64 / dst_len as f64;
    let s = (dst as f64 + 0.5) * ratio - 0.5;
    let base = s.floor();
    let frac = (s - base) as f32;
    if base < 0.0 {
        return (0, 0, 0.0);
    }
    let i = base as usize;
    if i + 1 >= src_len {
        return (src_len - 1, src_len - 1, 0.0);
    }
    (i, i + 1, frac)
}

/// Letterboxes `frame` into an 8-bit RGB square of side `side` (row-major, interleaved).
pub fn letterbox_rgb8(frame: &FrameView<'_>, side: usize) -> (Vec<u8>, Placement) {
    let place = Placement::new(frame.width(), frame.height(), side);
    let mut out = vec![PAD_VALUE; side * side * 3];
    let x_taps: Vec<_> =
        (0..place.scaled_width).map(|x| taps(x, frame.width(), place.scaled_width)).collect();
    for y in 0..place.scaled_height {
        let (y0, y1, fy) = taps(y, frame.height(), place.scaled_height);
        let row = &mut out[((y + place.pad_y) * side + place.pad_x) * 3..][..place.scaled_width * 3];
        for (x, &(x0, x1, fx)) in x_taps.iter().enumerate() {
            let (a, b) = (frame.rgb_at(x0, y0), frame.rgb_at(x1, y0));
            let (c, d) = (frame.rgb_at(x0, y1), frame.rgb_at(x1, y1));
            for ch in 0..3 {
                let top = f32::from(a[ch]) + (f32::from(b[ch]) - f32::from(a[ch])) * fx;
                let bottom = f32::from(c[ch]) + (f32::from(d[ch]) - f32::from(c[ch])) * fx;
                let v = top + (bottom - top) * fy;
                row[3 * x + ch] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    (out, place)
}

/// The network tensor `[1, 3, side, side]` (planar RGB in 0..1) of a letterboxed square.
pub fn to_chw_tensor(square_rgb8: &[u8], side: usize) -> Vec<f32> {
    let plane = side * side;
    let mut tensor = vec![0.0f32; 3 * plane];
    for (i, px) in square_rgb8.chunks_exact(3).take(plane).enumerate() {
        for ch in 0..3 {
            tensor[ch * plane + i] = f32::from(px[ch]) / 255.0;
        }
    }
    tensor
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_of_a_landscape_frame_pads_top_and_bottom_equally() {
        let p = Placement::new(640, 480, 320);
        assert_eq!((p.scaled_width, p.scaled_height, p.pad_x, p.pad_y), (320, 240, 0, 40));
        assert!((p.scale - 0.5).abs() < 1e-7);
        assert_eq!(p.to_frame(160.0, 40.0), (320.0, 0.0));
    }

    #[test]
    fn odd_padding_puts_the_smaller_half_first() {
        // 100x99 into 64: scale 0.64, 64x63.36 -> 64x63, one row of padding, at the bottom.
        let p = Placement::new(100, 99, 64);
        assert_eq!((p.scaled_width, p.scaled_height, p.pad_x, p.pad_y), (64, 63, 0, 0));
    }

    #[test]
    fn halving_averages_two_by_two_blocks() {
        // 4x2 gray frame -> side 2 input: each output pixel is the mean of a 2x2 block.
        let data = [0u8, 10, 100, 200, 20, 30, 50, 50];
        let frame = FrameView::gray(4, 2, &data).expect("frame");
        let (square, place) = letterbox_rgb8(&frame, 2);
        assert_eq!((place.scaled_width, place.scaled_height, place.pad_y), (2, 1, 0));
        assert_eq!(&square[..6], &[15, 15, 15, 100, 100, 100]);
        assert_eq!(&square[6..], &[PAD_VALUE; 6]);
    }

    #[test]
    fn upscaling_keeps_the_corners_and_interpolates_between() {
        let data = [0u8, 255];
        let frame = FrameView::gray(2, 1, &data).expect("frame");
        let (square, place) = letterbox_rgb8(&frame, 4);
        assert_eq!((place.scaled_width, place.scaled_height, place.pad_y), (4, 2, 1));
        let row: Vec<u8> = square[4 * 3..8 * 3].chunks(3).map(|p| p[0]).collect();
        // Source x for outputs 0..4: -0.25 (clamped), 0.25, 0.75, 1.25 (clamped).
        assert_eq!(row, vec![0, 64, 191, 255]);
    }

    #[test]
    fn tensor_is_planar_and_scaled_to_unit_range() {
        let square = [255u8, 0, 51, 0, 255, 102];
        let t = to_chw_tensor(&square, 1);
        assert_eq!(t, vec![1.0, 0.0, 0.2]);
    }
}
