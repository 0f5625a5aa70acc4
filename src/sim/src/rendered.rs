//! A rendered frame and its per-pixel part ids, what both renderers
//! ([`crate::render`] and the styled [`crate::shade`]) give.

/// Marks a pixel where no part is seen.
pub const NO_PART: u32 = u32::MAX;

/// A rendered frame with its per-pixel ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Interleaved 8-bit RGB.
    pub rgb: Vec<u8>,
    /// Index of the part seen at each pixel, or [`NO_PART`].
    pub part_ids: Vec<u32>,
}
