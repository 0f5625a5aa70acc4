//! The VAE encoder: 64×64 crops to the posterior N(μ, diag σ²) over the latent space.

use ort::session::Session;
use ort::value::TensorRef;

use crate::manifest::{Manifest, Role};
use crate::models::{session_pool, SessionOptions};
use crate::pool::SessionPool;
use crate::{Latent, VisionError, LATENT_DIM, TEMPLATE_SIDE};

/// The encoder's answer for one crop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posterior {
    /// Mean of the posterior: the crop's latent.
    pub mu: Latent,
    /// Log-variance of each coordinate.
    pub logvar: Latent,
}

/// The encoder network behind a session pool.
#[derive(Debug)]
pub struct Encoder {
    pool: SessionPool<Session>,
}

/// Most crops encoded in one network call.
const MAX_BATCH: usize = 256;

impl Encoder {
    /// The sessions (for [`crate::Models::on_each_session`]).
    pub(crate) fn pool(&self) -> &SessionPool<Session> {
        &self.pool
    }

    /// Loads the manifest's encoder.
    pub fn from_manifest(manifest: &Manifest, options: SessionOptions) -> Result<Self, VisionError> {
        Ok(Self { pool: session_pool(manifest, Role::Encoder, &options)? })
    }

    /// Encodes crops given as `N × 64 × 64` gray pixels in 0..1, contiguous.
    pub fn encode(&self, crops: &[f32]) -> Result<Vec<Posterior>, VisionError> {
        let per = TEMPLATE_SIDE * TEMPLATE_SIDE;
        if !crops.len().is_multiple_of(per) {
            return Err(VisionError::Input(format!(
                "{} pixels is not a whole number of {TEMPLATE_SIDE}x{TEMPLATE_SIDE} crops",
                crops.len()
            )));
        }
        if let Some(i) = crops.iter().position(|v| !v.is_finite()) {
            return Err(VisionError::Input(format!("crop {} has a non-finite pixel", i / per)));
        }
        let mut out = Vec::with_capacity(crops.len() / per);
        for chunk in crops.chunks(MAX_BATCH * per) {
            let n = chunk.len() / per;
            self.pool.with(|session| -> Result<(), VisionError> {
                let input = TensorRef::from_array_view(([n, 1, TEMPLATE_SIDE, TEMPLATE_SIDE], chunk))
                    .map_err(|e| VisionError::ort("encoder", e))?;
                let outputs = session
                    .run(ort::inputs!["image" => input])
                    .map_err(|e| VisionError::ort("encoder", e))?;
                let extract = |name: &str| -> Result<Vec<f32>, VisionError> {
                    let (shape, data) = outputs[name]
                        .try_extract_tensor::<f32>()
                        .map_err(|e| VisionError::ort("encoder", e))?;
                    if **shape != [n as i64, LATENT_DIM as i64] {
                        return Err(VisionError::Output {
                            model: "encoder",
                            reason: format!("{name} has shape {:?}, expected [{n}, {LATENT_DIM}]", &**shape),
                        });
                    }
                    Ok(data.to_vec())
                };
                let (mu, logvar) = (extract("mu")?, extract("logvar")?);
                for (m, l) in mu.chunks_exact(LATENT_DIM).zip(logvar.chunks_exact(LATENT_DIM)) {
                    let mut p = Posterior { mu: [0.0; LATENT_DIM], logvar: [0.0; LATENT_DIM] };
                    p.mu.copy_from_slice(m);
                    p.logvar.copy_from_slice(l);
                    out.push(p);
                }
                Ok(())
            })?;
        }
        Ok(out)
    }
}
