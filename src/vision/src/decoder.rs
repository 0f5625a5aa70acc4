//! The VAE decoder: latent vectors to 64×64 templates.

use kernels::image::{ImageView, TemplateBatch};
use ort::session::Session;
use ort::value::TensorRef;

use crate::manifest::{Manifest, Role};
use crate::models::{session_pool, SessionOptions};
use crate::pool::SessionPool;
use crate::{Latent, VisionError, LATENT_DIM, TEMPLATE_SIDE};

/// Most latents decoded in one network call; longer requests are split.
pub const DEFAULT_MAX_BATCH: usize = 64;

/// Decoded templates, `[N, 64, 64]` gray in 0..1, contiguous.
#[derive(Debug, Clone, PartialEq)]
pub struct Templates {
    pixels: Vec<f32>,
}

impl Templates {
    /// Number of templates.
    pub fn len(&self) -> usize {
        self.pixels.len() / (TEMPLATE_SIDE * TEMPLATE_SIDE)
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// All pixels, template after template.
    pub fn pixels(&self) -> &[f32] {
        &self.pixels
    }

    /// Template `i` as an image view, if it exists.
    pub fn get(&self, i: usize) -> Option<ImageView<'_>> {
        let per = TEMPLATE_SIDE * TEMPLATE_SIDE;
        let data = self.pixels.get(i * per..(i + 1) * per)?;
        ImageView::new(TEMPLATE_SIDE, TEMPLATE_SIDE, data).ok()
    }

    /// The templates as a batch for the ZNCC kernels.
    pub fn batch(&self) -> Result<TemplateBatch<'_>, VisionError> {
        TemplateBatch::new(TEMPLATE_SIDE, TEMPLATE_SIDE, &self.pixels)
            .map_err(|e| VisionError::Output { model: "decoder", reason: e.to_string() })
    }
}

/// The decoder network behind a session pool.
#[derive(Debug)]
pub struct Decoder {
    pool: SessionPool<Session>,
    max_batch: usize,
}

impl Decoder {
    /// The sessions (for [`crate::Models::on_each_session`]).
    pub(crate) fn pool(&self) -> &SessionPool<Session> {
        &self.pool
    }

    /// Loads the manifest's decoder.
    pub fn from_manifest(manifest: &Manifest, options: SessionOptions) -> Result<Self, VisionError> {
        Ok(Self { pool: session_pool(manifest, Role::Decoder, &options)?, max_batch: DEFAULT_MAX_BATCH })
    }

    /// Sets the largest batch per network call (at least 1).
    pub fn with_max_batch(mut self, max_batch: usize) -> Self {
        self.max_batch = max_batch.max(1);
        self
    }

    /// Decodes every latent, in order. Fails on a non-finite coordinate.
    pub fn decode(&self, latents: &[Latent]) -> Result<Templates, VisionError> {
        if let Some(i) = latents.iter().position(|z| z.iter().any(|v| !v.is_finite())) {
            return Err(VisionError::Input(format!(
                "latent {i} has a non-finite coordinate: {:?}",
                latents[i]
            )));
        }
        let per = TEMPLATE_SIDE * TEMPLATE_SIDE;
        let mut pixels = Vec::with_capacity(latents.len() * per);
        for chunk in latents.chunks(self.max_batch) {
            let flat: Vec<f32> = chunk.iter().flatten().copied().collect();
            self.pool.with(|session| -> Result<(), VisionError> {
                let input = TensorRef::from_array_view(([chunk.len(), LATENT_DIM], flat.as_slice()))
                    .map_err(|e| VisionError::ort("decoder", e))?;
                let outputs =
                    session.run(ort::inputs!["z" => input]).map_err(|e| VisionError::ort("decoder", e))?;
                let (shape, data) = outputs["image"]
                    .try_extract_tensor::<f32>()
                    .map_err(|e| VisionError::ort("decoder", e))?;
                let expected = [chunk.len() as i64, 1, TEMPLATE_SIDE as i64, TEMPLATE_SIDE as i64];
                if **shape != expected {
                    return Err(VisionError::Output {
                        model: "decoder",
                        reason: format!("shape {:?}, expected {expected:?}", &**shape),
                    });
                }
                pixels.extend_from_slice(data);
                Ok(())
            })?;
        }
        Ok(Templates { pixels })
    }
}
