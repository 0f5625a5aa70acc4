//! What scoring returns: the score map, a template's best position, the
//! method; and the score rules every path shares.

use crate::image::ImageView;
use crate::KernelError;

/// Applies OpenCV's rule to a raw correlation ratio: keep it inside ±1, snap
/// slightly larger values to ±1, and treat far larger ones (a numerically
/// flat window) as no match.
pub(crate) fn finish_score(ratio: f64) -> f64 {
    let magnitude = ratio.abs();
    if magnitude <= 1.0 {
        ratio
    } else if magnitude < 1.125 {
        ratio.signum()
    } else {
        0.0
    }
}

/// The size of the valid score map, or an error when the template does not fit.
pub(crate) fn valid_size(fw: usize, fh: usize, tw: usize, th: usize) -> Result<(usize, usize), KernelError> {
    if tw == 0 || th == 0 {
        return Err(KernelError::Empty { width: tw, height: th });
    }
    if tw > fw || th > fh {
        return Err(KernelError::TemplateTooLarge {
            template_width: tw,
            template_height: th,
            frame_width: fw,
            frame_height: fh,
        });
    }
    Ok((fw - tw + 1, fh - th + 1))
}

/// A score map: one ZNCC score per valid template position (top-left corner).
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreMap {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl ScoreMap {
    /// Wraps row-major scores.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self, KernelError> {
        ImageView::new(width, height, &data)?;
        Ok(Self { width, height, data })
    }

    /// Number of positions across.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of positions down.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major scores.
    pub fn scores(&self) -> &[f32] {
        &self.data
    }

    /// The score with the template's top-left corner at `(x, y)`.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        (x < self.width && y < self.height).then(|| self.data[y * self.width + x])
    }

    /// The highest score; the first in raster order on ties, as OpenCV's `minMaxLoc`.
    pub fn best(&self) -> BestMatch {
        let mut best = BestMatch { x: 0, y: 0, score: f32::NEG_INFINITY };
        for (i, &score) in self.data.iter().enumerate() {
            if score > best.score {
                best = BestMatch { x: i % self.width, y: i / self.width, score };
            }
        }
        best
    }
}

/// The best position of one template over a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestMatch {
    /// Left edge of the template at its best position.
    pub x: usize,
    /// Top edge of the template at its best position.
    pub y: usize,
    /// ZNCC score there, in `[-1, 1]`.
    pub score: f32,
}

/// How a [`MatchContext`] computes correlations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Pick the cheaper of [`Method::Fft`] and [`Method::Direct`] by a cost model.
    #[default]
    Auto,
    /// Through the frame's spectrum: best when there are many positions.
    Fft,
    /// Dot products at each position: best when there are few.
    Direct,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::Auto => "auto",
            Method::Fft => "fft",
            Method::Direct => "direct",
        })
    }
}
