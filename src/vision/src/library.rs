//! The template library of the linear-search baseline: stored training crops.
//!
//! The file is a `.npy` array `[N, 64, 64]` of 8-bit gray crops, already in a
//! seeded random order, so the first `n` crops are a random draw of `n` and
//! the draws for 150, 300, 600 and 1500 are nested.

use kernels::image::TemplateBatch;

use crate::manifest::{Manifest, Role};
use crate::{npy, VisionError, TEMPLATE_SIDE};

/// Stored crops, as gray in 0..1.
#[derive(Debug, Clone, PartialEq)]
pub struct TemplateLibrary {
    pixels: Vec<f32>,
}

impl TemplateLibrary {
    /// Loads the manifest's template library, checking its SHA-256.
    pub fn from_manifest(manifest: &Manifest) -> Result<Self, VisionError> {
        let bytes = manifest.read_verified(Role::TemplateLibrary)?;
        let path = &manifest.entry(Role::TemplateLibrary)?.path;
        let bad = |reason: String| VisionError::ModelFile { path: path.clone(), reason };
        let array = npy::parse::<u8>(&bytes).map_err(bad)?;
        if array.shape.len() != 3 || array.shape[1..] != [TEMPLATE_SIDE, TEMPLATE_SIDE] || array.shape[0] == 0
        {
            return Err(bad(format!(
                "shape {:?}, expected [N, {TEMPLATE_SIDE}, {TEMPLATE_SIDE}]",
                array.shape
            )));
        }
        Ok(Self::from_luma8(&array.data))
    }

    /// A library from contiguous 8-bit 64×64 crops (a trailing partial crop is dropped).
    pub fn from_luma8(crops: &[u8]) -> Self {
        let per = TEMPLATE_SIDE * TEMPLATE_SIDE;
        let whole = crops.len() / per * per;
        Self { pixels: crops[..whole].iter().map(|&v| f32::from(v) / 255.0).collect() }
    }

    /// Number of stored crops.
    pub fn len(&self) -> usize {
        self.pixels.len() / (TEMPLATE_SIDE * TEMPLATE_SIDE)
    }

    /// Whether the library is empty.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// The first `n` crops (a seeded random draw of `n`); fails when the library holds fewer.
    pub fn first(&self, n: usize) -> Result<TemplateBatch<'_>, VisionError> {
        if n == 0 || n > self.len() {
            return Err(VisionError::Input(format!(
                "asked for {n} library templates; the library holds {}",
                self.len()
            )));
        }
        let per = TEMPLATE_SIDE * TEMPLATE_SIDE;
        TemplateBatch::new(TEMPLATE_SIDE, TEMPLATE_SIDE, &self.pixels[..n * per])
            .map_err(|e| VisionError::Input(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_n_are_a_prefix_and_too_many_is_an_error() {
        let per = TEMPLATE_SIDE * TEMPLATE_SIDE;
        let crops: Vec<u8> = (0..3 * per).map(|i| (i / per * 100) as u8).collect();
        let lib = TemplateLibrary::from_luma8(&crops);
        assert_eq!(lib.len(), 3);
        let two = lib.first(2).expect("two");
        assert_eq!(two.len(), 2);
        assert!((two.views()[1].pixels()[0] - 100.0 / 255.0).abs() < 1e-6);
        assert!(lib.first(4).is_err());
        assert!(lib.first(0).is_err());
    }
}
