//! Why a disparity search gave no depth.

/// Why no depth was given: the loop falls back on the table-plane Z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DepthRefusal {
    /// The ring leaves one of the frames at some disparity searched.
    OutOfView,
    /// Too little texture to match.
    LowTexture {
        /// The ring's gray-level standard deviation.
        texture: f32,
    },
    /// Nothing matches well.
    NoMatch {
        /// The best score.
        score: f32,
    },
    /// Two distant disparities match nearly as well.
    Ambiguous {
        /// The best score's margin over the other.
        uniqueness: f32,
    },
    /// Matching back from the right does not return to the start.
    Inconsistent {
        /// How far off it lands, pixels.
        left_right_px: f64,
    },
    /// The best match lies at the farthest depth searched, which the
    /// gauge bounds under the lowest height a part's top can have: the
    /// surface there is lower still (the floor, seen where no part lies).
    BelowLowest {
        /// That match's score.
        score: f32,
    },
    /// The depth puts the point where no part can lie (under the table or
    /// higher than a pile stands): a false match.
    Implausible {
        /// The height above the calibration plane it gives, mm.
        height_mm: f64,
    },
}

impl DepthRefusal {
    /// A short name of the reason, for counting refusals by kind.
    pub fn kind(&self) -> &'static str {
        match self {
            DepthRefusal::OutOfView => "out of view",
            DepthRefusal::LowTexture { .. } => "low texture",
            DepthRefusal::NoMatch { .. } => "no match",
            DepthRefusal::Ambiguous { .. } => "ambiguous",
            DepthRefusal::Inconsistent { .. } => "left-right",
            DepthRefusal::BelowLowest { .. } => "below the lowest height",
            DepthRefusal::Implausible { .. } => "implausible height",
        }
    }
}

impl std::fmt::Display for DepthRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DepthRefusal::OutOfView => write!(f, "the grasp ring leaves the frame"),
            DepthRefusal::LowTexture { texture } => {
                write!(f, "too little texture ({texture:.1} gray levels)")
            }
            DepthRefusal::NoMatch { score } => write!(f, "no match (best {score:.2})"),
            DepthRefusal::Ambiguous { uniqueness } => write!(f, "ambiguous match (margin {uniqueness:.3})"),
            DepthRefusal::Inconsistent { left_right_px } => {
                write!(f, "left-right check off by {left_right_px:.1} px")
            }
            DepthRefusal::BelowLowest { score } => {
                write!(
                    f,
                    "the best match ({score:.2}) lies at or below the lowest height searched (the floor?)"
                )
            }
            DepthRefusal::Implausible { height_mm } => {
                write!(f, "a height of {height_mm:.1} mm, where no part can lie")
            }
        }
    }
}
