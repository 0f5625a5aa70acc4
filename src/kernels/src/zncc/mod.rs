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
mod disk;
mod fft;
pub mod reference;
mod score;
mod simd;
mod stats;

use num_complex::Complex;
use rayon::prelude::*;

use crate::image::ImageView;
use crate::KernelError;
use direct::DirectCorrelator;
pub use disk::disk_score;
use fft::FftCorrelator;
pub(crate) use score::{finish_score, valid_size};
pub use score::{BestMatch, Method, ScoreMap};
use stats::WindowNorms;

/// Per-pixel variance below which a window or template counts as flat.
pub(crate) const VARIANCE_FLOOR: f64 = 1e-10;

/// Work each parallel task should carry, in estimated nanoseconds.
const TASK_NANOS: f64 = 50_000.0;

/// Nanoseconds per multiply-add of the direct path in the cost model that
/// picks the path and sizes parallel tasks: measured on the 2-core
/// development machine (80x80 window, 289 positions) with the SSE2 code.
/// The AVX2 path runs at about 0.15; the model keeps 0.5 because it splits
/// a crop batch (150 one-position templates) across both threads, which
/// measured faster than the whole batch on one (medians 150–180 µs against
/// 200–225 µs).
const DIRECT_NANOS_PER_MAC: f64 = 0.5;

/// Nanoseconds per `n·log₂n` of one template's share of a paired FFT round
/// trip, measured likewise (640x480 and 80x80 frames).
const FFT_NANOS_PER_POINT_LOG: f64 = 0.25;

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
    /// [`WindowNorms::interleaved`], for the FFT path's packed rows.
    interleaved_norms: Vec<f32>,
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
    inv_norm: f32,
}

fn center(template: ImageView<'_>) -> Centered {
    let values = template.pixels();
    let n = values.len() as f64;
    let mean = (simd::sum(values) / n) as f32;
    let energy = simd::sum_squared_deviation(values, mean);
    let inv_norm = if energy > n * VARIANCE_FLOOR { (1.0 / energy.sqrt()) as f32 } else { 0.0 };
    Centered { pixels: values.iter().map(|&v| v - mean).collect(), inv_norm }
}

/// [`finish_score`] in `f32`, written as selects so loops vectorise:
/// clamping to ±1 keeps in-range ratios and snaps those just outside.
fn finish_score_f32(ratio: f32) -> f32 {
    if ratio.abs() < 1.125 {
        ratio.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

/// Scores of one row: numerator × window inverse norm × template inverse norm.
fn normalise_row(
    numerators: impl Iterator<Item = f32>,
    inv_window: &[f32],
    inv_template: f32,
    out: &mut [f32],
) {
    for ((score, num), &inv) in out.iter_mut().zip(numerators).zip(inv_window) {
        *score = finish_score_f32(num * inv * inv_template);
    }
}

/// Upper bounds on the scores of one packed row, `[first, second]`:
/// `factor · max(numerator · inverse window norm)`. A finished score never
/// exceeds `max(raw ratio, −1)`, so a row whose bound does not beat a best
/// score of at least −1 cannot hold a new best.
fn packed_row_bounds(row: &[Complex<f32>], interleaved_norms: &[f32], factors: [f32; 2]) -> [f32; 2] {
    let lanes = simd::max_product_lanes(bytemuck::cast_slice(row), interleaved_norms);
    let even = lanes.iter().step_by(2).copied().fold(f32::NEG_INFINITY, f32::max);
    let odd = lanes.iter().skip(1).step_by(2).copied().fold(f32::NEG_INFINITY, f32::max);
    [even * factors[0], odd * factors[1]]
}

/// [`packed_row_bounds`] for one template's plain row.
fn plain_row_bound(row: &[f32], inv_window: &[f32], factor: f32) -> f32 {
    simd::max_product_lanes(row, inv_window).into_iter().fold(f32::NEG_INFINITY, f32::max) * factor
}

/// Whether a row bounded by `bound` may hold a score above `best`.
fn may_beat(bound: f32, best: f32) -> bool {
    best < -1.0 || bound > best || bound.is_nan()
}

/// Raises `best` to the first position of row `y` that beats it; called
/// only for rows whose maximum does.
fn update_best(
    best: &mut BestMatch,
    y: usize,
    numerators: impl Iterator<Item = f32>,
    inv_window: &[f32],
    factor: f32,
) {
    for (x, (num, &inv)) in numerators.zip(inv_window).enumerate() {
        let score = finish_score_f32(num * inv * factor);
        if score > best.score {
            *best = BestMatch { x, y, score };
        }
    }
}

/// One row of correlation numerators as a correlator produced it.
enum Numerators<'a> {
    /// A packed pair: `re` belongs to the first template, `im` to the second.
    Packed(&'a [Complex<f32>]),
    /// One template's numerators.
    Plain(usize, &'a [f32]),
}

/// Receives rows of numerators with the row index.
type RowSink<'s> = dyn FnMut(usize, Numerators<'_>) + 's;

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
        let norms = WindowNorms::new(centered, template_width, template_height);
        let interleaved_norms = if use_fft { norms.interleaved() } else { Vec::new() };
        Ok(Self {
            template_width,
            template_height,
            out_width,
            out_height,
            norms,
            interleaved_norms,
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

    /// Correlates up to two templates and hands each row of numerators to
    /// `sink`; [`MatchContext::template_factors`] turns them into scores.
    fn correlate(&self, a: &Centered, b: Option<&Centered>, sink: &mut RowSink<'_>) {
        match &self.correlator {
            Correlator::Fft(f) => {
                f.correlate_pair(&a.pixels, b.map(|b| b.pixels.as_slice()), &mut |y, row| {
                    sink(y, Numerators::Packed(row))
                });
            }
            Correlator::Direct(d) => {
                for (index, centered) in std::iter::once(a).chain(b).enumerate() {
                    d.correlate(&centered.pixels, &mut |y, nums| sink(y, Numerators::Plain(index, nums)));
                }
            }
        }
    }

    /// Checks and centres a chunk of one or two templates.
    fn prepare(&self, chunk: &[ImageView<'_>]) -> Result<Vec<Centered>, KernelError> {
        chunk.iter().map(|&t| self.check(t).map(|()| center(t))).collect()
    }

    /// Full score maps of a chunk of one or two templates.
    fn score_map_chunk(&self, chunk: &[ImageView<'_>]) -> Result<Vec<ScoreMap>, KernelError> {
        let centered = self.prepare(chunk)?;
        let Some(first) = centered.first() else { return Ok(Vec::new()) };
        let mut numerators = vec![Vec::with_capacity(self.out_width * self.out_height); centered.len()];
        let factors = self.template_factors(&centered);
        self.correlate(first, centered.get(1), &mut |_, row| match row {
            Numerators::Packed(row) => {
                numerators[0].extend(row.iter().map(|c| c.re));
                if let Some(second) = numerators.get_mut(1) {
                    second.extend(row.iter().map(|c| c.im));
                }
            }
            Numerators::Plain(i, row) => numerators[i].extend_from_slice(row),
        });
        numerators
            .into_iter()
            .zip(factors)
            .map(|(nums, factor)| {
                let mut data = vec![0.0f32; nums.len()];
                for ((out, row), y) in
                    data.chunks_exact_mut(self.out_width).zip(nums.chunks_exact(self.out_width)).zip(0..)
                {
                    normalise_row(row.iter().copied(), self.norms.row(y), factor, out);
                }
                ScoreMap::new(self.out_width, self.out_height, data)
            })
            .collect()
    }

    /// The score of a template exactly the size of the frame, without
    /// centring it into a buffer: `Σ T'·I = Σ T·I − mean(T)·Σ I`.
    fn single_position(
        &self,
        direct: &DirectCorrelator,
        template: ImageView<'_>,
    ) -> Result<BestMatch, KernelError> {
        self.check(template)?;
        let values = template.pixels();
        let n = values.len() as f64;
        let (sum, dot) = simd::sum_and_dot(values, direct.centered_frame());
        let mean = sum / n;
        let energy = simd::sum_squared_deviation(values, mean as f32);
        let num = dot - mean * direct.frame_sum();
        let score = if energy > n * VARIANCE_FLOOR {
            finish_score(num * f64::from(self.norms.row(0)[0]) / energy.sqrt()) as f32
        } else {
            0.0
        };
        Ok(BestMatch { x: 0, y: 0, score })
    }

    /// Best matches of a chunk of one or two templates.
    fn best_chunk(&self, chunk: &[ImageView<'_>]) -> Result<Vec<BestMatch>, KernelError> {
        if let (Correlator::Direct(d), (1, 1)) = (&self.correlator, self.map_size()) {
            return chunk.iter().map(|&t| self.single_position(d, t)).collect();
        }
        let centered = self.prepare(chunk)?;
        let Some(first) = centered.first() else { return Ok(Vec::new()) };
        let mut best = vec![BestMatch { x: 0, y: 0, score: f32::NEG_INFINITY }; centered.len()];
        let factors = self.template_factors(&centered);
        self.correlate(first, centered.get(1), &mut |y, row| {
            let inv = self.norms.row(y);
            match row {
                Numerators::Packed(row) => {
                    let interleaved =
                        &self.interleaved_norms[2 * y * self.out_width..2 * (y + 1) * self.out_width];
                    let bounds = packed_row_bounds(row, interleaved, factors);
                    if may_beat(bounds[0], best[0].score) {
                        update_best(&mut best[0], y, row.iter().map(|c| c.re), inv, factors[0]);
                    }
                    if let Some(second) = best.get_mut(1).filter(|b| may_beat(bounds[1], b.score)) {
                        update_best(second, y, row.iter().map(|c| c.im), inv, factors[1]);
                    }
                }
                Numerators::Plain(i, row) => {
                    if may_beat(plain_row_bound(row, inv, factors[i]), best[i].score) {
                        update_best(&mut best[i], y, row.iter().copied(), inv, factors[i]);
                    }
                }
            }
        });
        Ok(best)
    }

    /// The factor that turns each template's numerators into scores: its
    /// inverse norm, with the FFT's scale folded in.
    fn template_factors(&self, centered: &[Centered]) -> [f32; 2] {
        let scale = match &self.correlator {
            Correlator::Fft(f) => f.scale(),
            Correlator::Direct(_) => 1.0,
        };
        let factor = |i: usize| centered.get(i).map_or(0.0, |c| c.inv_norm * scale);
        [factor(0), factor(1)]
    }

    /// The full valid score map of one template.
    pub fn score_map(&self, template: ImageView<'_>) -> Result<ScoreMap, KernelError> {
        let mut maps = self.score_map_chunk(&[template])?;
        maps.pop().ok_or(KernelError::Empty { width: 0, height: 0 })
    }

    /// The best position and score of one template, without keeping the map.
    pub fn best(&self, template: ImageView<'_>) -> Result<BestMatch, KernelError> {
        let mut best = self.best_chunk(&[template])?;
        best.pop().ok_or(KernelError::Empty { width: 0, height: 0 })
    }

    /// Templates per parallel task, in pairs: enough work to outweigh
    /// scheduling.
    fn chunks_per_task(&self) -> usize {
        (TASK_NANOS / (2.0 * self.template_nanos).max(1.0)).ceil().max(1.0) as usize
    }

    /// Runs `per_chunk` over the templates in pairs, in parallel on the
    /// current rayon pool, and returns the results in order.
    fn batch<T: Send>(
        &self,
        templates: &[ImageView<'_>],
        per_chunk: impl Fn(&[ImageView<'_>]) -> Result<Vec<T>, KernelError> + Sync,
    ) -> Result<Vec<T>, KernelError> {
        let chunks: Vec<Vec<T>> = templates
            .par_chunks(2)
            .with_min_len(self.chunks_per_task())
            .map(&per_chunk)
            .collect::<Result<_, _>>()?;
        Ok(chunks.into_iter().flatten().collect())
    }

    /// Best position and score of each template, in order, computed in
    /// parallel on the current rayon pool.
    pub fn best_batch(&self, templates: &[ImageView<'_>]) -> Result<Vec<BestMatch>, KernelError> {
        self.batch(templates, |chunk| self.best_chunk(chunk))
    }

    /// The full score map of each template, in order, computed in parallel.
    pub fn score_map_batch(&self, templates: &[ImageView<'_>]) -> Result<Vec<ScoreMap>, KernelError> {
        self.batch(templates, |chunk| self.score_map_chunk(chunk))
    }
}

/// The full valid score map of one template over a frame, by the fastest method.
pub fn score_map(frame: ImageView<'_>, template: ImageView<'_>) -> Result<ScoreMap, KernelError> {
    MatchContext::new(frame, template.width(), template.height())?.score_map(template)
}
