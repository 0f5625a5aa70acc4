//! Hybrid refinement of YOLO proposals (paper §4.2) and its baselines.
//!
//! Each proposal above a low YOLO threshold gets a window of the gray frame
//! centred on its box, at the templates' scale: 64×64 pixels plus `margin`
//! on every side. A template is found for that window and its ZNCC (the best
//! over the margin's positions) replaces the YOLO confidence; boxes scoring
//! at least the acceptance threshold are kept. The CEM searches of all
//! proposals step in lockstep, so each step decodes every proposal's samples
//! in one decoder call.
//!
//! The types are here; `search.rs` runs the refinement.

mod search;

use kernels::boxes::BBox;
use kernels::cem::CemParams;
use kernels::image::GrayImage;
use kernels::zncc::MatchContext;
use vision::Latent;

use crate::frame::check_scale;
use crate::timing::Timings;
use crate::update::WarmStart;
use crate::{EngineError, ACCEPT_THRESHOLD};

/// How each proposal is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefineStrategy {
    /// CEM from N(0, I) with the paper's settings, against the proposal's window.
    Cem,
    /// CEM started at the encoder's latent of the window, with a smaller Σ₀ and fewer samples.
    CemWarm,
    /// The paper's §4.2.2 baseline: encode the window, decode μ, score that.
    Reconstruction,
    /// YOLO alone: the confidence is the score.
    None,
}

/// How a proposal's window is cut from the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CropMode {
    /// A square at the templates' scale ([`RefineParams::scale`]) centred on
    /// the box: parts keep the size they have in the VAE's training crops,
    /// whatever the box's size. The default.
    TemplateScale,
    /// The paper's rule: the box (as a square of its longer side, centred)
    /// resized to 64×64, so the part fills the window.
    Box,
}

/// How the accepted boxes are ranked: what [`RefinedDetection::score`]
/// holds. Acceptance is decided by the match score either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ranking {
    /// By the match score (the paper's; the engine's default).
    Match,
    /// By the match score times YOLO's confidence: the detector's evidence
    /// breaks near-ties of the template's. A template peak's box, which
    /// YOLO gave no confidence, counts at the proposal threshold (the least
    /// a YOLO proposal has).
    MatchTimesConfidence,
}

/// Settings of a refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// How proposals are scored.
    pub strategy: RefineStrategy,
    /// YOLO confidence from which a box becomes a proposal (0.1).
    pub proposal_threshold: f32,
    /// YOLO NMS IoU.
    pub nms_iou: f32,
    /// At most this many proposals, best YOLO confidence first.
    pub max_proposals: usize,
    /// Score from which a refined box is accepted (the paper's 0.5).
    pub accept_threshold: f32,
    /// Extra template pixels around the 64×64 window on each side; the score is
    /// the best over the `(2·margin + 1)²` positions.
    pub margin: usize,
    /// Frame pixels per template pixel (see [`crate::MatchParams::scale`]).
    pub scale: f32,
    /// How windows are cut.
    pub crop: CropMode,
    /// CEM settings of the cold search (the paper's).
    pub cem: CemParams,
    /// How the warm start departs from `cem`.
    pub warm: WarmStart,
    /// Seed; proposal `i` uses `seed + i`.
    pub seed: u64,
    /// Stop the CEM searches between steps once this instant passes and
    /// answer with the best so far (the current means), flagged `partial`.
    pub deadline: Option<std::time::Instant>,
    /// Also propose where a full-frame template search peaks and no YOLO
    /// box lies (`None`: YOLO's proposals only, the paper's method).
    pub peak_proposals: Option<PeakProposals>,
    /// How the accepted boxes are ranked.
    pub ranking: Ranking,
}

/// Proposals beyond YOLO's: the template of the best accepted box (or, when
/// none is accepted, one found by CEM over the whole frame) is matched over
/// the frame, and every peak at or above the acceptance threshold whose
/// centre lies in no YOLO proposal becomes a nut-sized box, refined like
/// the others. A peak's box is accepted only if its seal score also
/// reaches `min_seal`: a nut under another part matches as well as a free
/// one over the whole window, and YOLO learned to pass those over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakProposals {
    /// Seal score a peak's box needs to be accepted.
    pub min_seal: f32,
    /// At most this many peaks are added.
    pub max_peaks: usize,
}

impl Default for PeakProposals {
    fn default() -> Self {
        Self { min_seal: 0.8, max_peaks: 32 }
    }
}

/// Where a refined box came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProposalSource {
    /// A YOLO box (or a caller's own proposal).
    Detector,
    /// A peak of the full-frame template search ([`PeakProposals`]).
    TemplatePeak,
}

/// Side of a template peak's box as a share of the template's: the nut's
/// across-corners width in the 64-pixel crops (about 45 px).
const PEAK_BOX_SHARE: f32 = 0.7;

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            strategy: RefineStrategy::CemWarm,
            proposal_threshold: 0.1,
            nms_iou: 0.7,
            max_proposals: 100,
            accept_threshold: ACCEPT_THRESHOLD,
            margin: 0,
            scale: 1.0,
            crop: CropMode::TemplateScale,
            cem: CemParams::default(),
            warm: WarmStart::default(),
            seed: 0,
            deadline: None,
            peak_proposals: None,
            ranking: Ranking::Match,
        }
    }
}

impl RefineParams {
    fn validate(&self) -> Result<(), EngineError> {
        for (name, v) in [("proposal_threshold", self.proposal_threshold), ("nms_iou", self.nms_iou)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(EngineError::Input(format!("{name} {v} is outside 0..=1")));
            }
        }
        if !(-1.0..=1.0).contains(&self.accept_threshold) {
            return Err(EngineError::Input(format!(
                "accept_threshold {} is outside -1..=1",
                self.accept_threshold
            )));
        }
        if self.margin > 32 {
            return Err(EngineError::Input(format!("margin {} is above 32 pixels", self.margin)));
        }
        if self.max_proposals == 0 || self.max_proposals > 1000 {
            return Err(EngineError::Input("max_proposals must be 1..=1000".into()));
        }
        if !(self.warm.variance.is_finite() && self.warm.variance > 0.0) {
            return Err(EngineError::Input(format!(
                "warm-start variance {} must be positive",
                self.warm.variance
            )));
        }
        check_scale(self.scale)
    }
}

/// One proposal after refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedDetection {
    /// YOLO's box in frame pixels.
    pub bbox: BBox,
    /// YOLO's confidence.
    pub yolo_confidence: f32,
    /// The best template's ZNCC against the window (`None` for [`RefineStrategy::None`]).
    pub match_score: Option<f32>,
    /// Where the template sits best within [`ALIGN_PX`] template pixels of
    /// the box's centre, in frame pixels: the grasp point (the VAE's
    /// templates are centred on it). `None` for [`RefineStrategy::None`].
    pub grasp_point: Option<[f32; 2]>,
    /// The template's ZNCC over the suction cup's seal disk
    /// ([`crate::SEAL_RADIUS_PX`] around `grasp_point`): low when another
    /// part lies over the grasp point. `None` for [`RefineStrategy::None`].
    pub seal_score: Option<f32>,
    /// How point symmetric the proposal's template is
    /// ([`crate::matching::template_symmetry`]): low when the search fitted
    /// it to a tilted nut, a blur of several or a part off its centre.
    /// `None` for [`RefineStrategy::None`].
    pub template_symmetry: Option<f32>,
    /// The ranking score ([`Ranking`]): the match score (times YOLO's
    /// confidence when so ranked), or YOLO's confidence without one.
    pub score: f32,
    /// Whether `score` reaches the acceptance threshold.
    pub accepted: bool,
    /// The template's latent (`None` for [`RefineStrategy::None`]).
    pub latent: Option<Latent>,
    /// CEM steps taken for this proposal.
    pub iterations: usize,
    /// YOLO's box, or a template peak's.
    pub source: ProposalSource,
}

/// The answer of [`Engine::refine`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOutcome {
    /// Every proposal, best YOLO confidence first.
    pub detections: Vec<RefinedDetection>,
    /// Decoder calls made (all proposals share each CEM step's call).
    pub decoder_calls: usize,
    /// Whether the deadline cut the searches short (the scores are the best so far).
    pub partial: bool,
    /// Where the time went.
    pub timings: Timings,
}

impl RefineOutcome {
    /// The accepted detections, best score first.
    pub fn accepted(&self) -> Vec<&RefinedDetection> {
        let mut kept: Vec<_> = self.detections.iter().filter(|d| d.accepted).collect();
        kept.sort_by(|a, b| b.score.total_cmp(&a.score));
        kept
    }
}

/// A window's best match: its ZNCC, and the seal-disk ZNCC and grasp
/// point (frame pixels) of the template aligned near the box's centre.
#[derive(Debug, Clone, Copy)]
struct WindowScore {
    score: f32,
    seal: f32,
    grasp: [f32; 2],
    symmetry: f32,
}

/// Template pixels on each side of a box's centre over which the final
/// template is aligned for the seal check and the grasp point.
pub const ALIGN_PX: usize = 8;

/// One proposal's window and its matching context, and the wider window
/// the final template is aligned in.
struct Window {
    context: MatchContext,
    pixels: GrayImage,
    aligned: MatchContext,
    aligned_pixels: GrayImage,
    /// Frame pixels per window pixel.
    step: f32,
    /// The box's centre in frame pixels.
    centre: (f32, f32),
}
