//! A borrowed camera frame: gray or RGB, 8 bits per channel.

use crate::VisionError;

/// Largest frame side accepted (larger frames are a caller's error, not a reason to allocate gigabytes).
pub const MAX_FRAME_SIDE: usize = 8192;

/// Pixel layout of a [`FrameView`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// One byte per pixel.
    Gray,
    /// Three bytes per pixel, red first.
    Rgb,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Gray => 1,
            PixelFormat::Rgb => 3,
        }
    }
}

/// A row-major 8-bit frame whose size has been checked against its buffer.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    width: usize,
    height: usize,
    format: PixelFormat,
    data: &'a [u8],
}

impl<'a> FrameView<'a> {
    /// Wraps `data`; fails unless it holds exactly `width * height * channels` bytes
    /// of a non-empty frame no larger than [`MAX_FRAME_SIDE`] on a side.
    pub fn new(
        width: usize,
        height: usize,
        format: PixelFormat,
        data: &'a [u8],
    ) -> Result<Self, VisionError> {
        if width == 0 || height == 0 || width > MAX_FRAME_SIDE || height > MAX_FRAME_SIDE {
            return Err(VisionError::Input(format!(
                "frame of {width}x{height}: each side must be 1..={MAX_FRAME_SIDE}"
            )));
        }
        let expected = width * height * format.channels();
        if data.len() != expected {
            return Err(VisionError::Input(format!(
                "{format:?} frame of {width}x{height} needs {expected} bytes, got {}",
                data.len()
            )));
        }
        Ok(Self { width, height, format, data })
    }

    /// An RGB frame.
    pub fn rgb(width: usize, height: usize, data: &'a [u8]) -> Result<Self, VisionError> {
        Self::new(width, height, PixelFormat::Rgb, data)
    }

    /// A gray frame.
    pub fn gray(width: usize, height: usize, data: &'a [u8]) -> Result<Self, VisionError> {
        Self::new(width, height, PixelFormat::Gray, data)
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Pixel layout.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The raw bytes, row-major.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// The RGB value at `(x, y)`; gray pixels repeat on all three channels.
    /// Callers keep `x < width` and `y < height`.
    #[inline]
    pub(crate) fn rgb_at(&self, x: usize, y: usize) -> [u8; 3] {
        let i = y * self.width + x;
        match self.format {
            PixelFormat::Gray => [self.data[i]; 3],
            PixelFormat::Rgb => [self.data[3 * i], self.data[3 * i + 1], self.data[3 * i + 2]],
        }
    }
}
