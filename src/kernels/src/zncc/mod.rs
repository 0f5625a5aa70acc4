//! Zero-mean normalised cross-correlation (OpenCV's `TM_CCOEFF_NORMED`).
//!
//! `score(x, y) = Σ T'·I'ₓᵧ / √(Σ T'² · Σ I'ₓᵧ²)`, with `T'` the template and
//! `I'ₓᵧ` the window at `(x, y)`, each minus its own mean. The valid map is
//! `(W − w + 1) × (H − h + 1)`. A flat window or template scores 0, and a
//! ratio that rounding pushes past ±1 is handled as OpenCV does.
//!
//! Build a [`MatchContext`] once per frame and template size (it holds the
//! frame's spectrum or pixels and the per-window normalisation), then score
//! any number of templates against it, in parallel on the current rayon
//! pool. [`reference::score_map`] is the slow oracle.

mod direct;
mod fft;
pub mod reference;
mod stats;

use rayon::prelude::*;

use crate::image::ImageView;
use crate::KernelError;
use direct::DirectCorrelator;
use fft::FftCorrelator;
use stats::WindowNorms;

/// Per-pixel variance below which a window or template counts as flat.
pub(crate) const VARIANCE_FLOOR: f64 = 1e-10;

/// Work each parallel task should carry, in estimated nanoseconds.
const TASK_NANOS: f64 = 50_000.0;

/// Estimated nanoseconds per multiply-add of the direct path.
const DIRECT_NANOS_PER_MAC: f64 = 0.12;

/// Estimated nanoseconds per `n·log₂n` of one template's FFT round trip.
const FFT_NANOS_PER_POINT_LOG: f64 = 0.35;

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

enum Correlator {
    Fft(FftCorrelator),
    Direct(DirectCorrelator),
}

/// A frame prepared for scoring many templates of one size.
///
/// Built once per frame (its spectrum or centred pixels, and the normalisation
/// of every window from `f64` integral images) and reused for every template
/// and every iteration of a search.
pub struct MatchContext {
    template_width: usize,
    template_height: usize,
    out_width: usize,
    out_height: usize,
    norms: WindowNorms,
    correlator: Correlator,
    template_nanos: f64,
}

impl std::fmt::Debug for MatchContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MatchContext")
            .field("template", &(self.template_width, self.template_height))
            .field("map", &(self.out_width, self.out_height))
            .field("method", &self.method())
            .finish_non_exhaustive()
    }
}

/// A template minus its mean, with `1/‖T'‖` (0 for a flat template).
struct Centered {
    pixels: Vec<f32>,
    inv_norm: f64,
}

fn center(template: ImageView<'_>) -> Centered {
    let n = template.pixels().len() as f64;
    let mean = template.pixels().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let pixels: Vec<f32> = template.pixels().iter().map(|&v| (f64::from(v) - mean) as f32).collect();
    let energy: f64 = template.pixels().iter().map(|&v| (f64::from(v) - mean).powi(2)).sum();
    let inv_norm = if energy > n * VARIANCE_FLOOR { 1.0 / energy.sqrt() } else { 0.0 };
    Centered { pixels, inv_norm }
}

impl MatchContext {
    /// Prepares `frame` for templates of `template_width x template_height`,
    /// choosing the method by cost.
    pub fn new(
        frame: ImageView<'_>,
        template_width: usize,
        template_height: usize,
    ) -> Result<Self, KernelError> {
        Self::with_method(frame, template_width, template_height, Method::Auto)
    }

    /// Like [`MatchContext::new`] with an explicit method.
    pub fn with_method(
        frame: ImageView<'_>,
        template_width: usize,
        template_height: usize,
        method: Method,
    ) -> Result<Self, KernelError> {
        let (fw, fh) = (frame.width(), frame.height());
        let (out_width, out_height) = valid_size(fw, fh, template_width, template_height)?;
        let n = frame.pixels().len() as f64;
        let mean = frame.pixels().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let centered: Vec<f32> = frame.pixels().iter().map(|&v| (f64::from(v) - mean) as f32).collect();
        let centered = ImageView::new(fw, fh, &centered)?;
        let direct_nanos =
            (out_width * out_height * template_width * template_height) as f64 * DIRECT_NANOS_PER_MAC;
        let (pw, ph) = (fft::fast_length(fw), fft::fast_length(fh));
        let points = (pw * ph) as f64;
        let fft_nanos = points * points.log2() * FFT_NANOS_PER_POINT_LOG;
        let use_fft = match method {
            Method::Fft => true,
            Method::Direct => false,
            Method::Auto => fft_nanos < direct_nanos,
        };
        let correlator = if use_fft {
            Correlator::Fft(FftCorrelator::new(centered, template_width, template_height))
        } else {
            Correlator::Direct(DirectCorrelator::new(centered, template_width, template_height))
        };
        Ok(Self {
            template_width,
            template_height,
            out_width,
            out_height,
            norms: WindowNorms::new(centered, template_width, template_height),
            correlator,
            template_nanos: if use_fft { fft_nanos } else { direct_nanos },
        })
    }

    /// The method in use ([`Method::Fft`] or [`Method::Direct`], never `Auto`).
    pub fn method(&self) -> Method {
        match self.correlator {
            Correlator::Fft(_) => Method::Fft,
            Correlator::Direct(_) => Method::Direct,
        }
    }

    /// Size of each score map, `(width, height)`.
    pub fn map_size(&self) -> (usize, usize) {
        (self.out_width, self.out_height)
    }

    /// Template size this context scores, `(width, height)`.
    pub fn template_size(&self) -> (usize, usize) {
        (self.template_width, self.template_height)
    }

    /// FFT size in use, when the method is [`Method::Fft`].
    pub fn fft_size(&self) -> Option<(usize, usize)> {
        match &self.correlator {
            Correlator::Fft(f) => Some(f.padded_size()),
            Correlator::Direct(_) => None,
        }
    }

    fn check(&self, template: ImageView<'_>) -> Result<(), KernelError> {
        if (template.width(), template.height()) == (self.template_width, self.template_height) {
            Ok(())
        } else {
            Err(KernelError::TemplateSize {
                expected_width: self.template_width,
                expected_height: self.template_height,
                actual_width: template.width(),
                actual_height: template.height(),
            })
        }
    }

    /// Runs one template and hands each row of final scores to `sink`.
    fn score_rows(
        &self,
        template: ImageView<'_>,
        sink: &mut dyn FnMut(usize, &[f32]),
    ) -> Result<(), KernelError> {
        self.check(template)?;
        let centered = center(template);
        let mut scores = vec![0.0f32; self.out_width];
        let mut normalise = |y: usize, numerators: &[f32]| {
            for ((score, &num), &inv) in scores.iter_mut().zip(numerators).zip(self.norms.row(y)) {
                let ratio = f64::from(num) * f64::from(inv) * centered.inv_norm;
                *score = finish_score(ratio) as f32;
            }
            sink(y, &scores);
        };
        match &self.correlator {
            Correlator::Fft(f) => f.correlate(&centered.pixels, &mut normalise),
            Correlator::Direct(d) => d.correlate(&centered.pixels, &mut normalise),
        }
        Ok(())
    }

    /// The full valid score map of one template.
    pub fn score_map(&self, template: ImageView<'_>) -> Result<ScoreMap, KernelError> {
        let mut data = Vec::with_capacity(self.out_width * self.out_height);
        self.score_rows(template, &mut |_, row| data.extend_from_slice(row))?;
        ScoreMap::new(self.out_width, self.out_height, data)
    }

    /// The best position and score of one template, without keeping the map.
    pub fn best(&self, template: ImageView<'_>) -> Result<BestMatch, KernelError> {
        let mut best = BestMatch { x: 0, y: 0, score: f32::NEG_INFINITY };
        self.score_rows(template, &mut |y, row| {
            for (x, &score) in row.iter().enumerate() {
                if score > best.score {
                    best = BestMatch { x, y, score };
                }
            }
        })?;
        Ok(best)
    }

    fn min_task_len(&self) -> usize {
        (TASK_NANOS / self.template_nanos.max(1.0)).ceil().max(1.0) as usize
    }

    /// Best position and score of each template, in order, computed in
    /// parallel on the current rayon pool.
    pub fn best_batch(&self, templates: &[ImageView<'_>]) -> Result<Vec<BestMatch>, KernelError> {
        templates.par_iter().with_min_len(self.min_task_len()).map(|t| self.best(*t)).collect()
    }

    /// The full score map of each template, in order, computed in parallel.
    pub fn score_map_batch(&self, templates: &[ImageView<'_>]) -> Result<Vec<ScoreMap>, KernelError> {
        templates.par_iter().with_min_len(self.min_task_len()).map(|t| self.score_map(*t)).collect()
    }
}

/// The full valid score map of one template over a frame, by the fastest method.
pub fn score_map(frame: ImageView<'_>, template: ImageView<'_>) -> Result<ScoreMap, KernelError> {
    MatchContext::new(frame, template.width(), template.height())?.score_map(template)
}
