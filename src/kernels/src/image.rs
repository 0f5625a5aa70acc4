//! The gray image every kernel works on.
//!
//! Pixels are `f32`, row-major, scaled so 8-bit data maps to `[0, 1]`
//! (the range of the VAE decoder's sigmoid output). ZNCC is invariant to
//! gain and offset, so the scale only matters for readability.

use crate::KernelError;

/// ITU-R BT.601 luma weights, the ones OpenCV's `cvtColor(RGB2GRAY)` uses.
const LUMA_WEIGHTS: [f32; 3] = [0.299, 0.587, 0.114];

/// An owned gray image, row-major `f32` pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

/// A borrowed gray image: a `width * height` row-major slice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageView<'a> {
    width: usize,
    height: usize,
    data: &'a [f32],
}

fn check_shape(width: usize, height: usize, len: usize) -> Result<(), KernelError> {
    if width == 0 || height == 0 {
        return Err(KernelError::Empty { width, height });
    }
    let expected = width.saturating_mul(height);
    if expected != len {
        return Err(KernelError::BufferSize { width, height, expected, actual: len });
    }
    Ok(())
}

fn check_finite(data: &[f32]) -> Result<(), KernelError> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(KernelError::NonFinite { index }),
        None => Ok(()),
    }
}

impl GrayImage {
    /// Wraps row-major pixels; fails on a size mismatch or a non-finite pixel.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self, KernelError> {
        check_shape(width, height, data.len())?;
        check_finite(&data)?;
        Ok(Self { width, height, data })
    }

    /// An image with every pixel set to `value` (clamped to finite).
    pub fn filled(width: usize, height: usize, value: f32) -> Result<Self, KernelError> {
        let value = if value.is_finite() { value } else { 0.0 };
        Self::new(width, height, vec![value; width.saturating_mul(height)])
    }

    /// Builds from 8-bit gray pixels, mapping 0..=255 to 0..=1.
    pub fn from_luma8(width: usize, height: usize, luma: &[u8]) -> Result<Self, KernelError> {
        check_shape(width, height, luma.len())?;
        let data = luma.iter().map(|&v| f32::from(v) / 255.0).collect();
        Ok(Self { width, height, data })
    }

    /// Builds from interleaved 8-bit RGB with BT.601 luma weights.
    pub fn from_rgb8(width: usize, height: usize, rgb: &[u8]) -> Result<Self, KernelError> {
        check_shape(width, height, rgb.len() / 3)?;
        if !rgb.len().is_multiple_of(3) {
            return Err(KernelError::BufferSize {
                width,
                height,
                expected: width * height * 3,
                actual: rgb.len(),
            });
        }
        let data = rgb
            .chunks_exact(3)
            .map(|px| {
                let luma: f32 = px.iter().zip(LUMA_WEIGHTS).map(|(&c, w)| f32::from(c) * w).sum();
                luma / 255.0
            })
            .collect();
        Ok(Self { width, height, data })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The row-major pixels.
    pub fn pixels(&self) -> &[f32] {
        &self.data
    }

    /// The pixel at column `x`, row `y`; `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        self.view().get(x, y)
    }

    /// A borrowed view of the whole image.
    pub fn view(&self) -> ImageView<'_> {
        ImageView { width: self.width, height: self.height, data: &self.data }
    }

    /// Copies the `width * height` region whose top-left corner is `(x, y)`.
    pub fn crop(&self, x: usize, y: usize, width: usize, height: usize) -> Result<Self, KernelError> {
        self.view().crop(x, y, width, height)
    }

    /// Pixels mapped back to 8-bit (clamped, rounded), for saving as PNG.
    pub fn to_luma8(&self) -> Vec<u8> {
        self.data.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect()
    }
}

impl<'a> ImageView<'a> {
    /// Views a row-major slice; fails on a size mismatch or a non-finite pixel.
    pub fn new(width: usize, height: usize, data: &'a [f32]) -> Result<Self, KernelError> {
        check_shape(width, height, data.len())?;
        check_finite(data)?;
        Ok(Self { width, height, data })
    }

    /// A view of data whose shape the crate has already checked (its
    /// values were validated when the caller's view was made).
    pub(crate) fn trusted(width: usize, height: usize, data: &'a [f32]) -> Self {
        debug_assert_eq!(width * height, data.len());
        Self { width, height, data }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The row-major pixels.
    pub fn pixels(&self) -> &'a [f32] {
        self.data
    }

    /// Row `y` as a slice.
    pub fn row(&self, y: usize) -> &'a [f32] {
        &self.data[y * self.width..(y + 1) * self.width]
    }

    /// The pixel at column `x`, row `y`; `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        (x < self.width && y < self.height).then(|| self.data[y * self.width + x])
    }

    /// Copies the `width * height` region whose top-left corner is `(x, y)`.
    pub fn crop(&self, x: usize, y: usize, width: usize, height: usize) -> Result<GrayImage, KernelError> {
        let outside = KernelError::RegionOutside {
            x,
            y,
            width,
            height,
            image_width: self.width,
            image_height: self.height,
        };
        if width == 0 || height == 0 {
            return Err(KernelError::Empty { width, height });
        }
        let fits = x.checked_add(width).is_some_and(|r| r <= self.width)
            && y.checked_add(height).is_some_and(|b| b <= self.height);
        if !fits {
            return Err(outside);
        }
        let mut data = Vec::with_capacity(width * height);
        for row in y..y + height {
            data.extend_from_slice(&self.row(row)[x..x + width]);
        }
        Ok(GrayImage { width, height, data })
    }
}

/// A contiguous batch of equally sized templates, as a decoder writes them
/// (`[N, 1, height, width]` flattened).
#[derive(Debug, Clone, Copy)]
pub struct TemplateBatch<'a> {
    width: usize,
    height: usize,
    data: &'a [f32],
}

impl<'a> TemplateBatch<'a> {
    /// Wraps `N * width * height` pixels; fails when the length is not a
    /// whole number of templates or a pixel is not finite.
    pub fn new(width: usize, height: usize, data: &'a [f32]) -> Result<Self, KernelError> {
        let per = width.saturating_mul(height);
        if per == 0 {
            return Err(KernelError::Empty { width, height });
        }
        if !data.len().is_multiple_of(per) {
            return Err(KernelError::BufferSize {
                width,
                height,
                expected: data.len().div_ceil(per) * per,
                actual: data.len(),
            });
        }
        check_finite(data)?;
        Ok(Self { width, height, data })
    }

    /// Number of templates in the batch.
    pub fn len(&self) -> usize {
        self.data.len() / (self.width * self.height)
    }

    /// Whether the batch holds no template.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// One view per template, in order.
    pub fn views(&self) -> Vec<ImageView<'a>> {
        self.data
            .chunks_exact(self.width * self.height)
            .map(|data| ImageView { width: self.width, height: self.height, data })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_wrong_buffer_length_and_nan() {
        assert!(matches!(
            GrayImage::new(2, 2, vec![0.0; 3]),
            Err(KernelError::BufferSize { expected: 4, actual: 3, .. })
        ));
        assert!(matches!(
            GrayImage::new(2, 1, vec![0.0, f32::NAN]),
            Err(KernelError::NonFinite { index: 1 })
        ));
        assert!(matches!(GrayImage::new(0, 3, vec![]), Err(KernelError::Empty { .. })));
    }

    #[test]
    fn rgb_uses_bt601_weights() {
        let img = GrayImage::from_rgb8(2, 1, &[255, 0, 0, 0, 0, 255]).expect("valid");
        assert!((img.pixels()[0] - 0.299).abs() < 1e-6);
        assert!((img.pixels()[1] - 0.114).abs() < 1e-6);
        assert!(GrayImage::from_rgb8(2, 1, &[1, 2, 3, 4, 5]).is_err());
    }

    #[test]
    fn crop_copies_region_and_checks_bounds() {
        let data: Vec<f32> = (0..12).map(|v| v as f32).collect();
        let img = GrayImage::new(4, 3, data).expect("valid");
        let c = img.crop(1, 1, 2, 2).expect("inside");
        assert_eq!(c.pixels(), &[5.0, 6.0, 9.0, 10.0]);
        assert!(img.crop(3, 0, 2, 1).is_err());
        assert!(img.crop(usize::MAX, 0, 2, 1).is_err());
    }

    #[test]
    fn batch_splits_into_views() {
        let data = vec![0.5; 2 * 3 * 4];
        let batch = TemplateBatch::new(3, 2, &data).expect("valid");
        assert_eq!(batch.len(), 4);
        assert_eq!(batch.views()[3].width(), 3);
        assert!(TemplateBatch::new(3, 2, &data[..5]).is_err());
    }
}
