//! A full-covariance multivariate normal, sampled through its Cholesky factor.

use rand::Rng;
use rand_distr::StandardNormal;

/// Why a mean and covariance do not make a distribution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum GaussianError {
    /// Dimension 0, or a covariance that is not `dim x dim`.
    #[error("mean of dimension {dim} needs a {dim}x{dim} covariance ({expected} values), got {actual}")]
    Shape {
        /// Dimension of the mean.
        dim: usize,
        /// `dim * dim`.
        expected: usize,
        /// Values given.
        actual: usize,
    },
    /// A NaN or infinite value.
    #[error("mean and covariance must be finite")]
    NonFinite,
    /// The covariance is not symmetric positive definite.
    #[error("covariance is not symmetric positive definite")]
    NotPositiveDefinite,
}

/// `N(mean, covariance)` with its lower Cholesky factor, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    mean: Vec<f64>,
    covariance: Vec<f64>,
    cholesky: Vec<f64>,
}

/// Lower-triangular `L` with `L Lᵀ = a`, or `None` when `a` is not positive definite.
fn cholesky(a: &[f64], dim: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; dim * dim];
    for i in 0..dim {
        for j in 0..=i {
            let partial: f64 = (0..j).map(|k| l[i * dim + k] * l[j * dim + k]).sum();
            let value = a[i * dim + j] - partial;
            if i == j {
                if value.is_nan() || value <= 0.0 {
                    return None;
                }
                l[i * dim + i] = value.sqrt();
            } else {
                l[i * dim + j] = value / l[j * dim + j];
            }
        }
    }
    Some(l)
}

impl Gaussian {
    /// A distribution from its mean and row-major covariance.
    pub fn new(mean: Vec<f64>, covariance: Vec<f64>) -> Result<Self, GaussianError> {
        let dim = mean.len();
        if dim == 0 || covariance.len() != dim * dim {
            return Err(GaussianError::Shape { dim, expected: dim * dim, actual: covariance.len() });
        }
        if !mean.iter().chain(&covariance).all(|v| v.is_finite()) {
            return Err(GaussianError::NonFinite);
        }
        for i in 0..dim {
            for j in 0..i {
                let (a, b) = (covariance[i * dim + j], covariance[j * dim + i]);
                if (a - b).abs() > 1e-9 * (1.0 + a.abs().max(b.abs())) {
                    return Err(GaussianError::NotPositiveDefinite);
                }
            }
        }
        let cholesky = cholesky(&covariance, dim).ok_or(GaussianError::NotPositiveDefinite)?;
        Ok(Self { mean, covariance, cholesky })
    }

    /// `N(0, I)` in `dim` dimensions, the paper's start.
    pub fn standard(dim: usize) -> Result<Self, GaussianError> {
        Self::isotropic(vec![0.0; dim], 1.0)
    }

    /// `N(mean, variance · I)`.
    pub fn isotropic(mean: Vec<f64>, variance: f64) -> Result<Self, GaussianError> {
        let dim = mean.len();
        let mut covariance = vec![0.0; dim * dim];
        for i in 0..dim {
            covariance[i * dim + i] = variance;
        }
        Self::new(mean, covariance)
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The row-major covariance.
    pub fn covariance(&self) -> &[f64] {
        &self.covariance
    }

    /// `ln det Σ`, from the Cholesky diagonal.
    pub fn log_det(&self) -> f64 {
        let d = self.dim();
        (0..d).map(|i| self.cholesky[i * d + i].ln()).sum::<f64>() * 2.0
    }

    /// `det Σ`.
    pub fn det(&self) -> f64 {
        self.log_det().exp()
    }

    /// Writes one sample `μ + L z`, `z ~ N(0, I)`, into `out` (length `dim`).
    pub fn sample_into<R: Rng + ?Sized>(&self, rng: &mut R, z: &mut [f64], out: &mut [f64]) {
        let d = self.dim();
        for v in z.iter_mut() {
            *v = rng.sample(StandardNormal);
        }
        for (i, (o, m)) in out.iter_mut().zip(&self.mean).enumerate().take(d) {
            let row = &self.cholesky[i * d..i * d + i + 1];
            *o = m + row.iter().zip(z.iter()).map(|(l, z)| l * z).sum::<f64>();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn cholesky_and_determinant_of_known_matrix() {
        let g = Gaussian::new(vec![0.0, 0.0], vec![4.0, 2.0, 2.0, 3.0]).expect("positive definite");
        assert!((g.det() - 8.0).abs() < 1e-12);
        assert_eq!(Gaussian::standard(4).expect("valid").det(), 1.0);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(Gaussian::new(vec![0.0], vec![1.0, 0.0]), Err(GaussianError::Shape { .. })));
        assert!(matches!(Gaussian::new(vec![f64::NAN], vec![1.0]), Err(GaussianError::NonFinite)));
        assert!(matches!(
            Gaussian::new(vec![0.0, 0.0], vec![1.0, 2.0, 2.0, 1.0]),
            Err(GaussianError::NotPositiveDefinite)
        ));
        assert!(matches!(
            Gaussian::new(vec![0.0, 0.0], vec![1.0, 0.5, 0.0, 1.0]),
            Err(GaussianError::NotPositiveDefinite)
        ));
        assert!(Gaussian::standard(0).is_err());
    }

    #[test]
    fn samples_have_the_requested_moments() {
        let g = Gaussian::new(vec![1.0, -2.0], vec![2.0, 0.6, 0.6, 0.5]).expect("positive definite");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 40_000;
        let (mut z, mut x) = ([0.0; 2], [0.0; 2]);
        let (mut s, mut ss) = ([0.0; 2], [0.0; 4]);
        for _ in 0..n {
            g.sample_into(&mut rng, &mut z, &mut x);
            for i in 0..2 {
                s[i] += x[i];
                for j in 0..2 {
                    ss[i * 2 + j] += x[i] * x[j];
                }
            }
        }
        let mean = [s[0] / n as f64, s[1] / n as f64];
        assert!((mean[0] - 1.0).abs() < 0.03 && (mean[1] + 2.0).abs() < 0.03);
        let cov01 = ss[1] / n as f64 - mean[0] * mean[1];
        assert!((cov01 - 0.6).abs() < 0.03, "cov01 = {cov01}");
    }
}
