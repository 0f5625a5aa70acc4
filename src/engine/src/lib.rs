//! The detection engine: the paper's three procedures and its baselines, as a library.
//!
//! - [`Engine::match_template`] (§4.1): every ZNCC peak of a template over a
//!   frame at or above the threshold (0.68), best first.
//! - [`Engine::update_template`] (§3.5): a new template for the current
//!   frame by CEM in the VAE's latent space ([`UpdateStrategy::Cem`]), by
//!   linear search over the stored library ([`UpdateStrategy::Linear`]), or
//!   by CEM warm-started from the encoder ([`UpdateStrategy::CemWarm`]).
//! - [`Engine::refine`] (§4.2): YOLO proposals re-scored by the template
//!   that best matches each one ([`RefineStrategy`]).
//!
//! Everything is synchronous and deterministic for a given seed. Decoding
//! runs through ONNX Runtime (the `vision` crate); matching through the
//! ZNCC kernels on the current rayon pool.

pub mod error;
pub mod frame;
pub mod matching;
pub mod refine;
pub mod timing;
pub mod update;

pub use error::EngineError;
pub use matching::{MatchDetection, MatchOutcome, MatchParams, TemplateSpec};
pub use refine::{
    CropMode, PeakProposals, ProposalSource, Ranking, RefineOutcome, RefineParams, RefineStrategy,
    RefinedDetection,
};
pub use timing::Timings;
pub use update::{UpdateOutcome, UpdateParams, UpdateStrategy, WarmStart};
pub use vision::{FrameView, Latent, Models};

/// The paper's full-frame matching threshold.
pub const MATCH_THRESHOLD: f32 = 0.68;

/// Radius of the suction cup's seal disk in template pixels, around a
/// match's centre (its grasp point): the Magician's cup seals on about 6 mm
/// around the grasp point, 20 px at the training crops' 3.4 px/mm (a 64-px
/// template spans about 19 mm). [`MatchDetection::seal_score`] scores it.
pub const SEAL_RADIUS_PX: f32 = 20.0;

/// The paper's acceptance threshold for refined YOLO boxes.
pub const ACCEPT_THRESHOLD: f32 = 0.5;

/// The loaded models and the operations on them.
#[derive(Debug)]
pub struct Engine {
    models: Models,
}

impl Engine {
    /// An engine over loaded models.
    pub fn new(models: Models) -> Self {
        Self { models }
    }

    /// The models it runs.
    pub fn models(&self) -> &Models {
        &self.models
    }
}
