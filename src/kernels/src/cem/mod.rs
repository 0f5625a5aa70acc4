//! The Cross-Entropy Method over a batch objective (paper §3.4).
//!
//! Each step samples `K` points from `N(μ, Σ)`, scores them all in one call
//! of the objective (so a decoder can run them as one batch), keeps the top
//! fraction as elites, and refits `μ` and `Σ` to them. [`Cem::step`] is a
//! pure step over a [`CemState`] with the random number generator passed in;
//! [`Cem::run`] owns the loop, the stopping rule and the trace. The paper
//! stops when `det Σ < 0.2 · det Σ₀`. Scores are maximised.

mod gaussian;

use rand::Rng;

use crate::boxes::descending_f64;
pub use gaussian::{Gaussian, GaussianError};

/// Settings of a search; [`Default`] gives the paper's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CemParams {
    /// Dimension of the search space (the VAE's latent: 4).
    pub dim: usize,
    /// Samples per step, `K` (150).
    pub samples: usize,
    /// Share of samples kept as elites (0.3).
    pub elite_fraction: f64,
    /// Stop once `det Σ < det_ratio · det Σ₀` (0.2).
    pub det_ratio: f64,
    /// Stop after this many steps whatever the determinant.
    pub max_iterations: usize,
    /// Added to the diagonal of every refitted covariance, so it stays
    /// positive definite when the elites collapse.
    pub covariance_floor: f64,
}

impl Default for CemParams {
    fn default() -> Self {
        Self {
            dim: 4,
            samples: 150,
            elite_fraction: 0.3,
            det_ratio: 0.2,
            max_iterations: 50,
            covariance_floor: 1e-6,
        }
    }
}

impl CemParams {
    /// Number of elites per step: `round(samples · elite_fraction)`, at least 2.
    pub fn elites(&self) -> usize {
        ((self.samples as f64 * self.elite_fraction).round() as usize).clamp(2, self.samples.max(2))
    }

    fn validate(&self) -> Result<(), &'static str> {
        if self.dim == 0 {
            return Err("dim must be at least 1");
        }
        if self.samples < 2 {
            return Err("samples must be at least 2");
        }
        if !(self.elite_fraction > 0.0 && self.elite_fraction <= 1.0) {
            return Err("elite_fraction must be in (0, 1]");
        }
        if !(self.det_ratio.is_finite() && self.det_ratio >= 0.0) {
            return Err("det_ratio must be finite and not negative");
        }
        if self.max_iterations == 0 {
            return Err("max_iterations must be at least 1");
        }
        if !(self.covariance_floor.is_finite() && self.covariance_floor >= 0.0) {
            return Err("covariance_floor must be finite and not negative");
        }
        Ok(())
    }
}

/// Why a search failed.
#[derive(Debug, thiserror::Error)]
pub enum CemError<E> {
    /// The parameters are out of range.
    #[error("invalid CEM parameters: {0}")]
    InvalidParams(&'static str),
    /// The starting distribution does not fit the parameters.
    #[error("invalid start: {0}")]
    InvalidStart(#[from] GaussianError),
    /// The start's dimension differs from the parameters'.
    #[error("start has dimension {actual}, parameters say {expected}")]
    StartDimension {
        /// `params.dim`.
        expected: usize,
        /// The start's dimension.
        actual: usize,
    },
    /// The objective returned the wrong number of scores.
    #[error("objective returned {actual} scores for {expected} samples")]
    ScoreCount {
        /// Samples given.
        expected: usize,
        /// Scores returned.
        actual: usize,
    },
    /// The objective itself failed.
    #[error("objective failed: {0}")]
    Objective(E),
}

/// The samples of one step, row-major `len x dim`.
#[derive(Debug, Clone, Copy)]
pub struct Samples<'a> {
    dim: usize,
    data: &'a [f64],
}

impl<'a> Samples<'a> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Dimension of each sample.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Sample `i`.
    pub fn get(&self, i: usize) -> Option<&'a [f64]> {
        self.data.get(i * self.dim..(i + 1) * self.dim)
    }

    /// The samples in order.
    pub fn iter(&self) -> std::slice::ChunksExact<'a, f64> {
        self.data.chunks_exact(self.dim)
    }

    /// All samples as one row-major slice (`len * dim`).
    pub fn as_flat(&self) -> &'a [f64] {
        self.data
    }
}

/// A point and its score.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The point.
    pub point: Vec<f64>,
    /// Its score.
    pub score: f64,
}

/// Where a search stands between steps.
#[derive(Debug, Clone)]
pub struct CemState {
    /// The current sampling distribution.
    pub distribution: Gaussian,
    /// Steps taken.
    pub iteration: usize,
    /// The best sample seen so far (NaN scores never count).
    pub best: Option<Candidate>,
    initial_log_det: f64,
}

impl CemState {
    /// `det Σ / det Σ₀`.
    pub fn det_ratio(&self) -> f64 {
        (self.distribution.log_det() - self.initial_log_det).exp()
    }
}

/// What one step did, for plots and logs.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRecord {
    /// Step number, from 1.
    pub iteration: usize,
    /// Mean after the refit.
    pub mean: Vec<f64>,
    /// `det Σ` after the refit.
    pub det: f64,
    /// Σ after the refit, row-major `dim × dim` (the sampling range of the
    /// next step).
    pub covariance: Vec<f64>,
    /// Best score among this step's samples.
    pub best_score: f64,
    /// Mean score of this step's elites.
    pub mean_elite_score: f64,
}

/// Why a search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// `det Σ` fell below `det_ratio · det Σ₀`.
    Converged,
    /// `max_iterations` steps were taken.
    IterationCap,
}

/// The result of a whole search.
#[derive(Debug, Clone)]
pub struct CemOutcome {
    /// Final mean: the paper's answer (the template decoded from it).
    pub mean: Vec<f64>,
    /// Best sample seen in any step.
    pub best: Option<Candidate>,
    /// Steps taken.
    pub iterations: usize,
    /// Why it stopped.
    pub stop: StopReason,
    /// One record per step.
    pub trace: Vec<IterationRecord>,
    /// Objective evaluations (samples scored).
    pub evaluations: usize,
}

/// The optimiser: validated parameters.
#[derive(Debug, Clone, Copy)]
pub struct Cem {
    params: CemParams,
}

impl Cem {
    /// Checks the parameters.
    pub fn new(params: CemParams) -> Result<Self, CemError<std::convert::Infallible>> {
        params.validate().map_err(CemError::InvalidParams)?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &CemParams {
        &self.params
    }

    /// A state starting at `start`, or at `N(0, I)` when `None`.
    pub fn init<E>(&self, start: Option<Gaussian>) -> Result<CemState, CemError<E>> {
        let distribution = match start {
            Some(g) => g,
            None => Gaussian::standard(self.params.dim)?,
        };
        if distribution.dim() != self.params.dim {
            return Err(CemError::StartDimension { expected: self.params.dim, actual: distribution.dim() });
        }
        let initial_log_det = distribution.log_det();
        Ok(CemState { distribution, iteration: 0, best: None, initial_log_det })
    }

    /// One step: sample, score in one objective call, select elites, refit.
    pub fn step<R, E, F>(
        &self,
        state: &mut CemState,
        rng: &mut R,
        objective: &mut F,
    ) -> Result<IterationRecord, CemError<E>>
    where
        R: Rng + ?Sized,
        F: FnMut(Samples<'_>) -> Result<Vec<f64>, E>,
    {
        let points = self.ask(state, rng);
        let scores =
            objective(Samples { dim: self.params.dim, data: &points }).map_err(CemError::Objective)?;
        self.tell(state, &points, &scores)
    }

    /// The first half of a step: `samples` points drawn from the current
    /// distribution, row-major `samples x dim`. Score them (for several
    /// searches at once, if that is cheaper) and hand them to [`Cem::tell`].
    pub fn ask<R: Rng + ?Sized>(&self, state: &CemState, rng: &mut R) -> Vec<f64> {
        let (d, k) = (self.params.dim, self.params.samples);
        let mut points = vec![0.0; k * d];
        let mut z = vec![0.0; d];
        for point in points.chunks_exact_mut(d) {
            state.distribution.sample_into(rng, &mut z, point);
        }
        points
    }

    /// The second half of a step: selects the elites of `points` by
    /// `scores` (one per point), refits the distribution and records the step.
    pub fn tell<E>(
        &self,
        state: &mut CemState,
        points: &[f64],
        scores: &[f64],
    ) -> Result<IterationRecord, CemError<E>> {
        let (d, k) = (self.params.dim, self.params.samples);
        if points.len() != k * d {
            return Err(CemError::ScoreCount { expected: k, actual: points.len() / d });
        }
        if scores.len() != k {
            return Err(CemError::ScoreCount { expected: k, actual: scores.len() });
        }
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| descending_f64(scores[a], scores[b]));
        let elites = &order[..self.params.elites()];
        let top = order[0];
        if !scores[top].is_nan() && state.best.as_ref().is_none_or(|b| scores[top] > b.score) {
            state.best =
                Some(Candidate { point: points[top * d..(top + 1) * d].to_vec(), score: scores[top] });
        }
        state.distribution = self.refit(points, elites)?;
        state.iteration += 1;
        let mean_elite_score = elites.iter().map(|&i| scores[i]).sum::<f64>() / elites.len() as f64;
        Ok(IterationRecord {
            iteration: state.iteration,
            mean: state.distribution.mean().to_vec(),
            det: state.distribution.det(),
            covariance: state.distribution.covariance().to_vec(),
            best_score: scores[top],
            mean_elite_score,
        })
    }

    /// Mean and covariance of the elites (paper eqs. 5–6), plus the floor.
    fn refit(&self, points: &[f64], elites: &[usize]) -> Result<Gaussian, GaussianError> {
        let d = self.params.dim;
        let n = elites.len() as f64;
        let mut mean = vec![0.0; d];
        for &e in elites {
            for (m, x) in mean.iter_mut().zip(&points[e * d..(e + 1) * d]) {
                *m += x / n;
            }
        }
        let mut cov = vec![0.0; d * d];
        for &e in elites {
            let p = &points[e * d..(e + 1) * d];
            for i in 0..d {
                for j in 0..d {
                    cov[i * d + j] += (p[i] - mean[i]) * (p[j] - mean[j]) / n;
                }
            }
        }
        for i in 0..d {
            cov[i * d + i] += self.params.covariance_floor;
        }
        Gaussian::new(mean, cov)
    }

    /// Whether the search should stop now, and why.
    pub fn stop_reason(&self, state: &CemState) -> Option<StopReason> {
        if state.iteration > 0 && state.det_ratio() < self.params.det_ratio {
            Some(StopReason::Converged)
        } else if state.iteration >= self.params.max_iterations {
            Some(StopReason::IterationCap)
        } else {
            None
        }
    }

    /// [`Cem::run`] with ChaCha8 seeded from `seed`: the same seed gives the
    /// same search on every platform.
    pub fn run_seeded<E, F>(
        &self,
        start: Option<Gaussian>,
        seed: u64,
        objective: F,
    ) -> Result<CemOutcome, CemError<E>>
    where
        F: FnMut(Samples<'_>) -> Result<Vec<f64>, E>,
    {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        self.run(start, &mut rng, objective)
    }

    /// A whole search from `start` (`None`: `N(0, I)`), stepping until
    /// [`Cem::stop_reason`] says so.
    pub fn run<R, E, F>(
        &self,
        start: Option<Gaussian>,
        rng: &mut R,
        mut objective: F,
    ) -> Result<CemOutcome, CemError<E>>
    where
        R: Rng + ?Sized,
        F: FnMut(Samples<'_>) -> Result<Vec<f64>, E>,
    {
        let mut state = self.init(start)?;
        let mut trace = Vec::new();
        let stop = loop {
            trace.push(self.step(&mut state, rng, &mut objective)?);
            if let Some(reason) = self.stop_reason(&state) {
                break reason;
            }
        };
        Ok(CemOutcome {
            mean: state.distribution.mean().to_vec(),
            best: state.best,
            iterations: state.iteration,
            stop,
            trace,
            evaluations: state.iteration * self.params.samples,
        })
    }
}

#[cfg(test)]
mod tests;
