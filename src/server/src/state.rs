//! What every handler shares: the engine (once loaded), the worker pool,
//! limits, API keys and metrics.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use api::ModelVersions;
use engine::Engine;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use crate::input::Limits;
use crate::metrics::Metrics;
use crate::workers::WorkerPool;

/// Bearer tokens, each naming the cell that holds it. Tokens are kept only
/// as SHA-256 digests and compared in constant time.
#[derive(Debug, Default, Clone)]
pub struct ApiKeys {
    keys: Vec<([u8; 32], String)>,
}

impl ApiKeys {
    /// Parses `cell:token` entries, one per line or comma-separated; a line
    /// whose first non-blank character is `#` is a comment (commas in it
    /// included).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut keys = Vec::new();
        let lines = text.lines().map(str::trim).filter(|l| !l.starts_with('#'));
        for entry in lines.flat_map(|l| l.split(',')).map(str::trim) {
            if entry.is_empty() {
                continue;
            }
            let (cell, token) = entry.split_once(':').ok_or("an API key entry must read cell:token")?;
            let (cell, token) = (cell.trim(), token.trim());
            if cell.is_empty() || token.len() < 16 {
                return Err(format!("the key of cell {cell:?} is shorter than 16 characters"));
            }
            if !cell.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
                return Err(format!("cell name {cell:?} may use only letters, digits, - and _"));
            }
            keys.push((Sha256::digest(token.as_bytes()).into(), cell.to_string()));
        }
        Ok(Self { keys })
    }

    /// Whether keys are required at all.
    pub fn enabled(&self) -> bool {
        !self.keys.is_empty()
    }

    /// The cell whose token this is. Every key is compared, in constant time.
    pub fn cell_of(&self, token: &str) -> Option<&str> {
        let digest: [u8; 32] = Sha256::digest(token.as_bytes()).into();
        let mut found = None;
        for (key, cell) in &self.keys {
            if bool::from(key.ct_eq(&digest)) {
                found = Some(cell.as_str());
            }
        }
        found
    }
}

/// Shared state of the server.
#[derive(Debug)]
pub struct AppState {
    engine: OnceLock<(Arc<Engine>, ModelVersions)>,
    /// Where engine calls run.
    pub pool: WorkerPool,
    /// Request limits.
    pub limits: Limits,
    /// Bearer tokens (none: open).
    pub keys: ApiKeys,
    /// Counters and histograms.
    pub metrics: Metrics,
    /// Frames being decoded or held for the engine
    /// ([`AppState::frame_permits`]): a request that finds none left is
    /// refused at once, so decoded images, up to `limits.max_pixels`
    /// each, do not pile up without bound.
    pub frames: Arc<tokio::sync::Semaphore>,
}

/// Frames the server holds at once per place in the worker pool (its
/// workers and its queue): twice what the pool can take, so the pool's own
/// full-queue answer is what ordinary overload meets.
pub const FRAMES_PER_POOL_PLACE: usize = 2;

impl AppState {
    /// State with no engine yet: `/readyz` answers 503 until [`AppState::install`].
    pub fn new(pool: WorkerPool, limits: Limits, keys: ApiKeys) -> Arc<Self> {
        let frames = Arc::new(tokio::sync::Semaphore::new(Self::frame_permits(&pool)));
        Arc::new(Self { engine: OnceLock::new(), pool, limits, keys, metrics: Metrics::default(), frames })
    }

    /// How many frames may be decoded or held at once:
    /// [`FRAMES_PER_POOL_PLACE`] per worker and queue place.
    pub fn frame_permits(pool: &WorkerPool) -> usize {
        FRAMES_PER_POOL_PLACE * (pool.workers() + pool.capacity()).max(1)
    }

    /// Makes a loaded and warmed engine available; the server is ready from here on.
    pub fn install(&self, engine: Arc<Engine>, versions: ModelVersions) {
        let _ = self.engine.set((engine, versions));
    }

    /// The engine and model versions, once ready.
    pub fn engine(&self) -> Option<&(Arc<Engine>, ModelVersions)> {
        self.engine.get()
    }
}

/// The first 12 hex digits of each model's SHA-256, from the manifest.
pub fn model_versions(models_dir: &Path) -> Result<ModelVersions, vision::VisionError> {
    use vision::manifest::{Manifest, Role};
    let manifest = Manifest::load(models_dir)?;
    let short = |role| -> Result<String, vision::VisionError> {
        Ok(manifest.entry(role)?.sha256.chars().take(12).collect())
    };
    Ok(ModelVersions {
        detector: short(Role::Detector)?,
        decoder: short(Role::Decoder)?,
        encoder: short(Role::Encoder)?,
        template_library: short(Role::TemplateLibrary)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_their_cells_and_bad_entries_are_refused() {
        let keys = ApiKeys::parse("# cells\ncell-a:0123456789abcdef0123\ncell_b:ffffffffffffffffffff")
            .expect("keys");
        assert!(keys.enabled());
        assert_eq!(keys.cell_of("0123456789abcdef0123"), Some("cell-a"));
        assert_eq!(keys.cell_of("ffffffffffffffffffff"), Some("cell_b"));
        assert_eq!(keys.cell_of("0123456789abcdef012"), None);
        assert!(!ApiKeys::parse("").expect("empty").enabled());
        assert!(ApiKeys::parse("no-colon").is_err());
        assert!(ApiKeys::parse("a:short").is_err());
        assert!(ApiKeys::parse("bad cell:0123456789abcdef0123").is_err());
    }

    #[test]
    fn comment_lines_may_hold_commas_and_colons() {
        let keys = ApiKeys::parse("  # keys, one `cell:token` per line, e.g. a:b\ncell-a:0123456789abcdef0123, cell-b:ffffffffffffffffffff")
            .expect("keys");
        assert_eq!(keys.cell_of("ffffffffffffffffffff"), Some("cell-b"));
        // The example key file that deploy/compose.yaml mounts.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/compose/api-keys.txt");
        let text = std::fs::read_to_string(path).expect("compose key file");
        let keys = ApiKeys::parse(&text).expect("the compose key file parses");
        for cell in ["cell-a", "cell-b", "cell-c"] {
            let token = text.lines().find_map(|l| l.strip_prefix(&format!("{cell}:"))).expect("listed");
            assert_eq!(keys.cell_of(token), Some(cell));
        }
    }
}
