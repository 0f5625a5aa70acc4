//! ONNX Runtime sessions for latentpick's models and their pre- and post-processing.
//!
//! - [`runtime`] finds and loads the ONNX Runtime shared library (never downloads it).
//! - [`manifest`] reads `models/manifest.json` and checks each file's SHA-256.
//! - [`Decoder`] turns latent vectors into 64×64 templates in batches; [`Encoder`]
//!   maps crops to the posterior mean and log-variance.
//! - [`Detector`] runs YOLOv8n: [`letterbox`] in, [`yolo::decode_output`] and NMS out,
//!   boxes back in frame pixels.
//! - [`TemplateLibrary`] holds the stored crops of the linear-search baseline.
//! - [`pool::SessionPool`] lets concurrent callers run one model without
//!   serialising on a single `&mut Session`.
//!
//! Everything here is synchronous; pre- and post-processing are pure functions.

pub mod decoder;
pub mod detector;
pub mod encoder;
pub mod error;
pub mod frame;
pub mod letterbox;
pub mod library;
pub mod manifest;
pub mod models;
pub mod npy;
pub mod pool;
pub mod runtime;
pub mod yolo;

pub use decoder::{Decoder, Templates};
pub use detector::{Detector, DetectorConfig};
pub use encoder::{Encoder, Posterior};
pub use error::VisionError;
pub use frame::FrameView;
pub use library::TemplateLibrary;
pub use models::{Device, Models, SessionOptions};
pub use yolo::DecodeParams;

/// Dimension of the VAE's latent space (the paper's choice).
pub const LATENT_DIM: usize = 4;

/// Side of the VAE's square templates, in pixels.
pub const TEMPLATE_SIDE: usize = 64;

/// A point of the latent space: a template, as it travels between services.
pub type Latent = [f32; LATENT_DIM];
