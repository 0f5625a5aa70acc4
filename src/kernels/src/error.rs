use thiserror::Error;

/// Errors from the image and matching kernels: every one is a caller's
/// mistake in sizes or values, reported instead of panicking.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KernelError {
    /// The pixel buffer does not hold `width * height` values.
    #[error("image of {width}x{height} needs {expected} pixels, got {actual}")]
    BufferSize {
        /// Image width in pixels.
        width: usize,
        /// Image height in pixels.
        height: usize,
        /// `width * height`.
        expected: usize,
        /// Length of the buffer given.
        actual: usize,
    },
    /// An image with no pixels.
    #[error("image has zero width or height ({width}x{height})")]
    Empty {
        /// Image width in pixels.
        width: usize,
        /// Image height in pixels.
        height: usize,
    },
    /// A pixel is NaN or infinite.
    #[error("image has a non-finite pixel at index {index}")]
    NonFinite {
        /// Index of the first offending pixel.
        index: usize,
    },
    /// The template does not fit inside the frame.
    #[error(
        "template {template_width}x{template_height} does not fit in frame {frame_width}x{frame_height}"
    )]
    TemplateTooLarge {
        /// Template width.
        template_width: usize,
        /// Template height.
        template_height: usize,
        /// Frame width.
        frame_width: usize,
        /// Frame height.
        frame_height: usize,
    },
    /// A template's size differs from the size the context was built for.
    #[error(
        "template is {actual_width}x{actual_height}, context expects {expected_width}x{expected_height}"
    )]
    TemplateSize {
        /// Width the context was built for.
        expected_width: usize,
        /// Height the context was built for.
        expected_height: usize,
        /// Width of the template given.
        actual_width: usize,
        /// Height of the template given.
        actual_height: usize,
    },
    /// A rectangle reaches outside its image.
    #[error("region {x},{y} {width}x{height} lies outside the {image_width}x{image_height} image")]
    RegionOutside {
        /// Left edge.
        x: usize,
        /// Top edge.
        y: usize,
        /// Region width.
        width: usize,
        /// Region height.
        height: usize,
        /// Image width.
        image_width: usize,
        /// Image height.
        image_height: usize,
    },
    /// A symmetry search whose patch and reach do not fit the image, or
    /// whose sizes are odd ([`crate::symmetry::symmetry_centre`]).
    #[error("a symmetry search needs even sides and an even patch with patch + 2*reach inside: image {width}x{height}, patch {patch}, reach {reach}")]
    SymmetrySearch {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Patch side.
        patch: usize,
        /// Search reach.
        reach: usize,
    },
}
