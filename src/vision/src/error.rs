//! The error type of the vision layer.

use std::path::PathBuf;

use thiserror::Error;

/// What can go wrong when loading or running a model. Every variant names
/// the file or input at fault, so a log line is enough to act on.
#[derive(Debug, Error)]
pub enum VisionError {
    /// The ONNX Runtime library is not where we look for it.
    #[error(
        "ONNX Runtime library not found (looked in: {}); install it with `bash deploy/install-onnxruntime.sh` or set ORT_DYLIB_PATH",
        searched.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    RuntimeMissing {
        /// Every path that was tried, in order.
        searched: Vec<PathBuf>,
    },
    /// The library was found but could not be loaded or initialised.
    #[error("cannot load ONNX Runtime from {path}: {reason}")]
    RuntimeLoad {
        /// The library file.
        path: PathBuf,
        /// What ONNX Runtime or the loader said.
        reason: String,
    },
    /// The model manifest is missing, unreadable or malformed.
    #[error("model manifest {path}: {reason}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A model or data file is missing or unreadable.
    #[error("model file {path}: {reason}")]
    ModelFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A model file's contents differ from the manifest's SHA-256.
    #[error("model file {path} is corrupt or was replaced: sha256 {actual}, manifest says {expected}")]
    Checksum {
        /// The file.
        path: PathBuf,
        /// The digest the manifest records.
        expected: String,
        /// The digest of the file on disk.
        actual: String,
    },
    /// ONNX Runtime failed while building a session or running a model.
    #[error("{model}: ONNX Runtime error: {reason}")]
    Ort {
        /// Which model (detector, decoder, encoder).
        model: &'static str,
        /// ONNX Runtime's message.
        reason: String,
    },
    /// The caller's input cannot be used (wrong size, NaN, …).
    #[error("invalid input: {0}")]
    Input(String),
    /// The model produced output of an unexpected shape or with NaN.
    #[error("{model}: unexpected output: {reason}")]
    Output {
        /// Which model.
        model: &'static str,
        /// What was wrong.
        reason: String,
    },
}

impl VisionError {
    /// Wraps an ONNX Runtime error with the model it came from.
    pub(crate) fn ort(model: &'static str, error: impl std::fmt::Display) -> Self {
        VisionError::Ort { model, reason: error.to_string() }
    }
}
