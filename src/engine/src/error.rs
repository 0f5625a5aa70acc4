//! The engine's error type.

use kernels::KernelError;
use thiserror::Error;
use vision::VisionError;

/// Why an engine call failed. Input errors are the caller's; the rest name
/// the model or kernel at fault.
#[derive(Debug, Error)]
pub enum EngineError {
    /// The request cannot be served as given (sizes, thresholds, unknown template).
    #[error("invalid request: {0}")]
    Input(String),
    /// A model failed to run.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// A matching kernel rejected its input.
    #[error("matching: {0}")]
    Kernel(#[from] KernelError),
    /// The search itself failed.
    #[error("search: {0}")]
    Search(String),
}

impl<E: std::fmt::Display> From<kernels::cem::CemError<E>> for EngineError {
    fn from(e: kernels::cem::CemError<E>) -> Self {
        EngineError::Search(e.to_string())
    }
}
