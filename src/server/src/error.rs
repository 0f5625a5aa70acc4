//! The operations' errors, for either front: what went wrong
//! ([`ErrorKind`]), a stable code for programs and a message for people.
//! [`crate::http`] maps a kind to an HTTP status, [`crate::grpc`] to a gRPC
//! code; nothing here knows either protocol.

use engine::EngineError;

/// What went wrong, as both fronts need to tell it apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The request cannot be read: a corrupt image, malformed multipart or JSON.
    Malformed,
    /// The request was read but a parameter is invalid.
    InvalidParams,
    /// The body or the decoded image is above a limit.
    TooLarge,
    /// The body's media type is not one we read.
    UnsupportedMedia,
    /// No valid API key.
    Unauthorized,
    /// No such route.
    NotFound,
    /// Every worker is busy and the queue is full: retry shortly.
    Overloaded,
    /// The models are still loading: retry shortly.
    NotReady,
    /// The work could not start before the request's deadline.
    DeadlineExceeded,
    /// Something on our side failed.
    Internal,
}

/// An operation's error. `code` is stable for programs; `message` is for people.
#[derive(Debug, Clone, PartialEq)]
pub struct OpError {
    /// What went wrong.
    pub kind: ErrorKind,
    /// Stable machine-readable code (`invalid_image`, `overloaded`, ...).
    pub code: &'static str,
    /// Human-readable explanation.
    pub message: String,
}

impl OpError {
    /// An error of `kind` with a code and message.
    pub fn new(kind: ErrorKind, code: &'static str, message: impl Into<String>) -> Self {
        Self { kind, code, message: message.into() }
    }

    /// The request cannot be read (corrupt image, malformed multipart or JSON).
    pub fn bad_request(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Malformed, code, message)
    }

    /// The request was read but a parameter is invalid.
    pub fn invalid_params(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidParams, "invalid_params", message)
    }

    /// The body or the decoded image is too large.
    pub fn too_large(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::TooLarge, code, message)
    }

    /// The body's media type is not one we read.
    pub fn unsupported_media(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::UnsupportedMedia, "unsupported_media_type", message)
    }

    /// Every worker is busy and the queue is full.
    pub fn overloaded() -> Self {
        Self::new(ErrorKind::Overloaded, "overloaded", "the server is at capacity; retry shortly")
    }

    /// The models are not loaded and warmed yet.
    pub fn not_ready() -> Self {
        Self::new(ErrorKind::NotReady, "not_ready", "the models are still loading")
    }

    /// The work could not start before the request's deadline.
    pub fn deadline(waited_ms: f64, deadline_ms: u64) -> Self {
        Self::new(
            ErrorKind::DeadlineExceeded,
            "deadline_exceeded",
            format!("waited {waited_ms:.0} ms for a worker; the deadline was {deadline_ms} ms"),
        )
    }

    /// Something on our side failed.
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Internal, "internal", message)
    }

    /// Seconds a client should wait before retrying, for the kinds that pass.
    pub fn retry_after(&self) -> Option<u32> {
        match self.kind {
            ErrorKind::Overloaded => Some(1),
            ErrorKind::NotReady => Some(2),
            _ => None,
        }
    }
}

impl std::fmt::Display for OpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.code, self.message)
    }
}

impl std::error::Error for OpError {}

impl From<EngineError> for OpError {
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Input(m) => OpError::invalid_params(m),
            EngineError::Vision(vision::VisionError::Input(m)) => OpError::invalid_params(m),
            EngineError::Kernel(k) => OpError::invalid_params(k.to_string()),
            other => OpError::internal(other.to_string()),
        }
    }
}
