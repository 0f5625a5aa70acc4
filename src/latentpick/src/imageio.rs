//! Reading image files into the kernels' gray image type.

use std::path::Path;

use anyhow::Context;
use kernels::image::GrayImage;

/// Largest image side accepted from a file, against decompression bombs.
const MAX_SIDE: u32 = 8192;

/// Loads a PNG, JPEG or PNM file as gray: 8-bit gray as is, colour with
/// BT.601 weights (as OpenCV's `cvtColor`).
pub fn load_gray(path: &Path) -> anyhow::Result<GrayImage> {
    let mut reader = image::ImageReader::open(path)
        .with_context(|| format!("cannot open {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    reader.limits(limits);
    let decoded = reader.decode().with_context(|| {
        format!(
            "cannot decode {} (supported: PNG, JPEG, PNM; at most {MAX_SIDE} px per side)",
            path.display()
        )
    })?;
    let (w, h) = (decoded.width() as usize, decoded.height() as usize);
    let gray = match decoded {
        image::DynamicImage::ImageLuma8(luma) => GrayImage::from_luma8(w, h, luma.as_raw()),
        other => GrayImage::from_rgb8(w, h, other.to_rgb8().as_raw()),
    };
    gray.with_context(|| format!("{} has no pixels", path.display()))
}

/// Saves a gray image as an 8-bit PNG.
pub fn save_gray(image: &GrayImage, path: &Path) -> anyhow::Result<()> {
    let (w, h) = (image.width() as u32, image.height() as u32);
    let buffer = image::GrayImage::from_raw(w, h, image.to_luma8()).context("image buffer size")?;
    buffer.save(path).with_context(|| format!("cannot write {}", path.display()))
}
