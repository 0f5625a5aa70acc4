//! Loading the shipped models: manifest, checksums, session pools.

use std::path::{Path, PathBuf};

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;

use crate::manifest::{Manifest, Role};
use crate::pool::SessionPool;
use crate::{runtime, Decoder, Detector, Encoder, TemplateLibrary, VisionError};

/// How many sessions each model gets and how many threads each session uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionOptions {
    /// Sessions per model: how many callers can run that model at once.
    pub sessions: usize,
    /// ONNX Runtime intra-op threads per session.
    pub intra_threads: usize,
}

impl Default for SessionOptions {
    /// One session per model using every core: the lowest latency for one
    /// caller. A server with many concurrent callers does better with more
    /// sessions of fewer threads each.
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        Self { sessions: 1, intra_threads: cores }
    }
}

impl SessionOptions {
    fn validate(&self) -> Result<(), VisionError> {
        if self.sessions == 0 || self.intra_threads == 0 || self.sessions > 64 || self.intra_threads > 256 {
            return Err(VisionError::Input(format!(
                "session options {self:?}: sessions must be 1..=64 and intra_threads 1..=256"
            )));
        }
        Ok(())
    }
}

/// The folder of shipped models in this checkout (`<repo>/models`).
pub fn default_models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// Builds `options.sessions` sessions of one model from its verified bytes.
pub(crate) fn session_pool(
    manifest: &Manifest,
    role: Role,
    options: &SessionOptions,
) -> Result<SessionPool<Session>, VisionError> {
    options.validate()?;
    let env = runtime::environment()?;
    let bytes = manifest.read_verified(role)?;
    let model = role.name();
    let sessions = (0..options.sessions)
        .map(|_| {
            let failed = |e: ort::Error<_>| VisionError::ort(model, e);
            Session::builder(env)
                .map_err(|e| VisionError::ort(model, e))?
                .with_optimization_level(GraphOptimizationLevel::All)
                .map_err(failed)?
                .with_intra_threads(options.intra_threads)
                .map_err(failed)?
                .with_intra_op_spinning(false)
                .map_err(failed)?
                .commit_from_memory(&bytes)
                .map_err(|e| VisionError::ort(model, e))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SessionPool::new(sessions))
}

/// Every shipped model, loaded and ready.
#[derive(Debug)]
pub struct Models {
    /// YOLOv8n.
    pub detector: Detector,
    /// VAE decoder.
    pub decoder: Decoder,
    /// VAE encoder.
    pub encoder: Encoder,
    /// Crops of the linear-search baseline.
    pub library: TemplateLibrary,
}

impl Models {
    /// Loads every model listed in `dir/manifest.json`, checking each file's SHA-256.
    pub fn load(dir: &Path, options: SessionOptions) -> Result<Self, VisionError> {
        let manifest = Manifest::load(dir)?;
        Ok(Self {
            detector: Detector::from_manifest(&manifest, options)?,
            decoder: Decoder::from_manifest(&manifest, options)?,
            encoder: Encoder::from_manifest(&manifest, options)?,
            library: TemplateLibrary::from_manifest(&manifest)?,
        })
    }
}
