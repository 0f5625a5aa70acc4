//! Template update on the current frame (paper §3.5) and the linear-search baseline.

use std::time::Instant;

use kernels::cem::{Cem, CemParams, Gaussian, IterationRecord, StopReason};
use kernels::image::GrayImage;
use vision::{FrameView, Latent, LATENT_DIM, TEMPLATE_SIDE};

use crate::matching::{template_symmetry, MatchDetection, PreparedFrame, TemplateSpec};
use crate::timing::{self, Timings};
use crate::{Engine, EngineError, MATCH_THRESHOLD};

/// How a new template is found.
#[derive(Debug, Clone, PartialEq)]
pub enum UpdateStrategy {
    /// CEM from N(0, I) with the paper's settings; each sample scored by its
    /// best ZNCC over the whole frame.
    Cem,
    /// The paper's baseline: the best of the first `n` library templates
    /// (a seeded random draw of `n` training crops).
    Linear(usize),
    /// Our improvement: CEM started at the encoder's latent of the frame
    /// window where the previous template matches best, with a smaller Σ₀.
    CemWarm {
        /// The template in use before the update.
        previous: TemplateSpec,
    },
}

/// Where a warm-started search begins and how many samples it draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    /// Σ₀ = `variance` · I around the encoder's mean.
    pub variance: f64,
    /// Samples per step (the cold search's K is 150).
    pub samples: usize,
}

impl Default for WarmStart {
    fn default() -> Self {
        Self { variance: 0.25, samples: 45 }
    }
}

/// Settings of an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateParams {
    /// CEM settings of the cold search (the paper's by default).
    pub cem: CemParams,
    /// How the warm start departs from `cem`.
    pub warm: WarmStart,
    /// Threshold of the peaks reported with the new template.
    pub threshold: f32,
    /// Frame pixels per template pixel (see [`crate::MatchParams::scale`]).
    pub scale: f32,
    /// How far a template's window may reach past the frame's edges, for
    /// the search's scores and the peaks alike (see
    /// [`crate::MatchParams::past_edge_px`]).
    pub past_edge_px: usize,
    /// Seed of the search's random numbers.
    pub seed: u64,
    /// Stop CEM between steps once this instant passes and answer with the
    /// best so far (the current mean), flagged `partial`.
    pub deadline: Option<std::time::Instant>,
}

impl Default for UpdateParams {
    fn default() -> Self {
        Self {
            cem: CemParams::default(),
            warm: WarmStart::default(),
            threshold: MATCH_THRESHOLD,
            scale: 1.0,
            past_edge_px: 0,
            seed: 0,
            deadline: None,
        }
    }
}

/// The answer of [`Engine::update_template`].
#[derive(Debug, Clone)]
pub struct UpdateOutcome {
    /// The new template's latent (for linear search: the encoder's mean of the chosen crop).
    pub latent: Latent,
    /// The library crop chosen by linear search.
    pub library_index: Option<usize>,
    /// The new template's pixels (decoded from `latent`, or the library crop).
    pub template: GrayImage,
    /// Its best ZNCC over the frame.
    pub best_score: f32,
    /// How point symmetric it is ([`crate::matching::template_symmetry`]).
    pub template_symmetry: f32,
    /// Its peaks at or above the threshold, best first.
    pub detections: Vec<MatchDetection>,
    /// One record per CEM step (empty for linear search).
    pub trace: Vec<IterationRecord>,
    /// CEM steps taken (0 for linear search).
    pub iterations: usize,
    /// Why the search stopped (`None` for linear search, or when the deadline cut it).
    pub stop: Option<StopReason>,
    /// Templates scored.
    pub evaluations: usize,
    /// Whether the deadline cut the search short.
    pub partial: bool,
    /// Where the time went.
    pub timings: Timings,
}

/// A CEM point (f64, the latent's dimension) as a latent; missing
/// coordinates are 0 and extra ones are ignored.
pub fn to_latent(point: &[f64]) -> Latent {
    let mut z = [0.0f32; LATENT_DIM];
    for (dst, src) in z.iter_mut().zip(point) {
        *dst = *src as f32;
    }
    z
}

pub(crate) fn to_latents(flat: &[f64]) -> Vec<Latent> {
    flat.chunks_exact(LATENT_DIM).map(to_latent).collect()
}

impl Engine {
    /// Finds a new template for `frame`.
    pub fn update_template(
        &self,
        frame: &FrameView<'_>,
        strategy: &UpdateStrategy,
        params: &UpdateParams,
    ) -> Result<UpdateOutcome, EngineError> {
        let start = Instant::now();
        let mut timings = Timings::default();
        if !(-1.0..=1.0).contains(&params.threshold) {
            return Err(EngineError::Input(format!("threshold {} is outside -1..=1", params.threshold)));
        }
        let prepared = PreparedFrame::new(frame, params.scale, params.past_edge_px, &mut timings)?;
        let mut outcome = match strategy {
            UpdateStrategy::Cem => {
                self.update_by_cem(&prepared, params.cem, None, params.seed, params.deadline, &mut timings)?
            }
            UpdateStrategy::CemWarm { previous } => {
                let begin = self.warm_start(&prepared, previous, params.warm, &mut timings)?;
                let cem = CemParams { samples: params.warm.samples, ..params.cem };
                self.update_by_cem(&prepared, cem, Some(begin), params.seed, params.deadline, &mut timings)?
            }
            UpdateStrategy::Linear(n) => self.update_by_library(&prepared, *n, &mut timings)?,
        };
        let (detections, best) = timings.time(timing::matching, || {
            prepared.detections(
                &outcome.template,
                params.threshold,
                crate::MatchParams::default().max_detections,
            )
        })?;
        outcome.detections = detections;
        outcome.best_score = best;
        outcome.template_symmetry =
            timings.time(timing::matching, || template_symmetry(outcome.template.view()))?;
        timings.total = start.elapsed();
        outcome.timings = timings;
        Ok(outcome)
    }

    /// The warm start: the encoder's mean of the window where `previous` fits best.
    fn warm_start(
        &self,
        prepared: &PreparedFrame,
        previous: &TemplateSpec,
        warm: WarmStart,
        timings: &mut Timings,
    ) -> Result<Gaussian, EngineError> {
        if !(warm.variance.is_finite() && warm.variance > 0.0) {
            return Err(EngineError::Input(format!(
                "warm-start variance {} must be positive",
                warm.variance
            )));
        }
        let template = self.template_pixels(previous, timings)?;
        let best = timings.time(timing::matching, || prepared.context.best(template.view()))?;
        let window = prepared.gray.crop(best.x, best.y, TEMPLATE_SIDE, TEMPLATE_SIDE)?;
        let posterior = timings.time(timing::encode, || self.models().encoder.encode(window.pixels()))?;
        let mu = posterior.first().ok_or_else(|| EngineError::Search("encoder returned nothing".into()))?.mu;
        Gaussian::isotropic(mu.iter().map(|&v| f64::from(v)).collect(), warm.variance)
            .map_err(|e| EngineError::Search(e.to_string()))
    }

    fn update_by_cem(
        &self,
        prepared: &PreparedFrame,
        params: CemParams,
        begin: Option<Gaussian>,
        seed: u64,
        deadline: Option<std::time::Instant>,
        timings: &mut Timings,
    ) -> Result<UpdateOutcome, EngineError> {
        if params.dim != LATENT_DIM {
            return Err(EngineError::Input(format!(
                "CEM dimension {} is not the latent's {LATENT_DIM}",
                params.dim
            )));
        }
        let cem = Cem::new(params).map_err(|e| EngineError::Input(e.to_string()))?;
        let decoder = &self.models().decoder;
        let mut objective = |samples: kernels::cem::Samples<'_>| -> Result<Vec<f64>, EngineError> {
            let latents = to_latents(samples.as_flat());
            let templates = timings.time(timing::decode, || decoder.decode(&latents))?;
            let batch = templates.batch()?;
            let best = timings.time(timing::matching, || prepared.context.best_batch(&batch.views()))?;
            Ok(best.iter().map(|b| f64::from(b.score)).collect())
        };
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        let mut state = cem.init::<EngineError>(begin)?;
        let mut trace = Vec::new();
        let mut partial = false;
        let stop = loop {
            if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
                partial = true;
                break None;
            }
            trace.push(cem.step(&mut state, &mut rng, &mut objective)?);
            if let Some(reason) = cem.stop_reason(&state) {
                break Some(reason);
            }
        };
        let evaluations = trace.len() * params.samples;
        let outcome = (state.distribution.mean().to_vec(), trace, stop, evaluations);
        let (mean, trace, stop, evaluations) = outcome;
        let latent = to_latent(&mean);
        let template = self.template_pixels(&TemplateSpec::Latent(latent), timings)?;
        Ok(UpdateOutcome {
            latent,
            library_index: None,
            template,
            best_score: f32::NAN,
            template_symmetry: f32::NAN,
            detections: Vec::new(),
            iterations: trace.len(),
            trace,
            stop,
            evaluations,
            partial,
            timings: Timings::default(),
        })
    }

    fn update_by_library(
        &self,
        prepared: &PreparedFrame,
        n: usize,
        timings: &mut Timings,
    ) -> Result<UpdateOutcome, EngineError> {
        let batch = self.models().library.first(n)?;
        let views = batch.views();
        let best = timings.time(timing::matching, || prepared.context.best_batch(&views))?;
        let (index, _) = best
            .iter()
            .enumerate()
            .filter(|(_, b)| !b.score.is_nan())
            .max_by(|a, b| a.1.score.total_cmp(&b.1.score))
            .ok_or_else(|| EngineError::Search("no library template scored".into()))?;
        let template = GrayImage::new(TEMPLATE_SIDE, TEMPLATE_SIDE, views[index].pixels().to_vec())?;
        let posterior = timings.time(timing::encode, || self.models().encoder.encode(template.pixels()))?;
        let latent = posterior.first().map(|p| p.mu).unwrap_or([0.0; LATENT_DIM]);
        Ok(UpdateOutcome {
            latent,
            library_index: Some(index),
            template,
            best_score: f32::NAN,
            template_symmetry: f32::NAN,
            detections: Vec::new(),
            trace: Vec::new(),
            iterations: 0,
            stop: None,
            evaluations: n,
            partial: false,
            timings: Timings::default(),
        })
    }
}
