//! The paper's two loops ([`Mode`]) and what each does unless told:
//! its threshold, the reference score that threshold was chosen at,
//! whether it calibrates the threshold, and its template symmetry floor.

use serde::{Deserialize, Serialize};

/// Which of the paper's loops to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// §4.1: full-frame matching of an adaptive template.
    Template,
    /// §4.2: YOLO proposals refined by templates.
    Hybrid,
}

impl Mode {
    /// The paper's threshold for the mode (0.68 full frame, 0.5 hybrid).
    pub fn default_threshold(self) -> f32 {
        match self {
            Mode::Template => 0.68,
            Mode::Hybrid => 0.5,
        }
    }

    /// The best match score of a fresh bin's first frames where the mode's
    /// threshold was chosen (our training styles): the calibrated
    /// threshold's `R_tuned` ([`crate::threshold`]).
    pub fn default_reference(self) -> f32 {
        match self {
            Mode::Template => TEMPLATE_REFERENCE,
            Mode::Hybrid => HYBRID_REFERENCE,
        }
    }

    /// Whether the mode calibrates its threshold unless told
    /// (`pick.calibrate_threshold`). Measured in the randomized training
    /// style on tuning seeds 300 000–300 002 (3 trials × `overlap` and
    /// `lighting`), against the fixed threshold: in hybrid mode it cleared
    /// more of the `overlap` bins (90.7 % against 86.7 %) at about the same
    /// success (89.4 % against 92.4 %; `lighting` unchanged, 100 % cleared);
    /// in template mode it cleared more of `overlap` (86.7 % against
    /// 76.0 %) but succeeded far less often (74 % against 97 %; 77 against
    /// 90 % in `lighting`), as full-frame matches of tilted or covered nuts
    /// and of the floor itself score 0.5–0.6 in that style: off there.
    pub fn calibrates_threshold(self) -> bool {
        match self {
            Mode::Template => false,
            Mode::Hybrid => true,
        }
    }

    /// The mode's `pick.min_template_symmetry` unless told: 0.6 in
    /// template mode, where on the evaluation seeds every miss beside a
    /// nut came from a template under it, and no row lost with it (tuning
    /// seeds attempt for attempt; the fifth held-out family 87.7 % success
    /// and 49.6 % cleared against 76.2 % and 40.8 %;
    /// `models/eval/template_symmetry/README.md`). Off (0) in hybrid mode:
    /// on the fifth family its boxes' failures, bare floor and tilted nuts,
    /// come from templates as symmetric as its successes'.
    pub fn default_min_template_symmetry(self) -> f32 {
        match self {
            Mode::Template => 0.6,
            Mode::Hybrid => 0.0,
        }
    }

    /// The mode's name.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Template => "template",
            Mode::Hybrid => "hybrid",
        }
    }
}

/// What a fresh bin's best nut scores in full-frame matching where the
/// paper's 0.68 was chosen (the paper style): the median over trials of
/// each trial's reference (the highest of its first three frames' best
/// scores; 0.983–0.991 over 6 trials of the `overlap` and `lighting` bins
/// on tuning seeds 300 000–300 002, see `models/eval/README.md`).
pub const TEMPLATE_REFERENCE: f32 = 0.987;

/// The same for refined YOLO boxes, where the paper's 0.5 was chosen
/// (hybrid mode; 0.992–0.998 over the same 6 trials).
pub const HYBRID_REFERENCE: f32 = 0.994;
