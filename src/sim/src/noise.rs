//! Non-periodic procedural noise for textures: hashed gradient noise
//! (Perlin's improved interpolant) and its fractal sum. Deterministic in
//! the seed, continuous, about zero-mean in `-1..1`, with no repeat.

/// A 64-bit mix of the lattice point and the seed (SplitMix64's finaliser).
fn hash(x: i64, y: i64, seed: u64) -> u64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// The lattice point's gradient, one of 8 unit directions (axes and diagonals).
fn gradient(x: i64, y: i64, seed: u64) -> (f64, f64) {
    const D: f64 = std::f64::consts::FRAC_1_SQRT_2;
    const DIRS: [(f64, f64); 8] =
        [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (D, D), (-D, D), (D, -D), (-D, -D)];
    DIRS[(hash(x, y, seed) >> 61) as usize]
}

fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Gradient noise at `(x, y)` (lattice spacing 1), in about `-1..1`.
pub fn gradient_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (ix, iy) = (x0 as i64, y0 as i64);
    let dot = |dx: i64, dy: i64| {
        let (gx, gy) = gradient(ix + dx, iy + dy, seed);
        gx * (fx - dx as f64) + gy * (fy - dy as f64)
    };
    let (u, v) = (fade(fx), fade(fy));
    let a = dot(0, 0) + u * (dot(1, 0) - dot(0, 0));
    let b = dot(0, 1) + u * (dot(1, 1) - dot(0, 1));
    (a + v * (b - a)) * 1.41
}

/// Fractal sum of `octaves` gradient noises, each twice the frequency and
/// `gain` times the amplitude of the last, normalised to about `-1..1`.
pub fn fbm(x: f64, y: f64, seed: u64, octaves: u32, gain: f64) -> f64 {
    let (mut sum, mut amplitude, mut norm, mut frequency) = (0.0, 1.0, 0.0, 1.0);
    for octave in 0..octaves {
        // Each octave is turned, so lattice axes do not line up.
        let (s, c) = (f64::from(octave) * 1.3).sin_cos();
        let (rx, ry) = (x * c - y * s, x * s + y * c);
        sum +=
            amplitude * gradient_noise(rx * frequency, ry * frequency, seed.wrapping_add(u64::from(octave)));
        norm += amplitude;
        amplitude *= gain;
        frequency *= 2.0;
    }
    sum / norm
}

/// A uniform value in `0..1` for an integer cell: per-cell random choices
/// (a speckle's colour, a hole's presence).
pub fn cell_random(x: i64, y: i64, seed: u64) -> f64 {
    (hash(x, y, seed ^ 0xA5A5_5A5A) >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_continuous_deterministic_and_not_periodic() {
        let samples: Vec<f64> =
            (0..4000).map(|i| fbm(f64::from(i) * 0.37, f64::from(i) * 0.11, 7, 4, 0.5)).collect();
        assert!(samples.iter().all(|v| v.abs() <= 1.2), "bounded");
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        assert!(mean.abs() < 0.1, "about zero-mean: {mean}");
        assert!(samples.iter().any(|v| *v > 0.3) && samples.iter().any(|v| *v < -0.3), "spread");
        assert_eq!(fbm(3.3, 4.4, 7, 4, 0.5), fbm(3.3, 4.4, 7, 4, 0.5));
        assert_ne!(fbm(3.3, 4.4, 7, 4, 0.5), fbm(3.3, 4.4, 8, 4, 0.5));
        let step = (gradient_noise(5.5, 2.25, 1) - gradient_noise(5.5 + 1e-4, 2.25, 1)).abs();
        assert!(step < 1e-3, "continuous");
        assert_eq!(gradient_noise(3.0, 9.0, 2), 0.0, "zero at lattice points");
        for period in [1.0, 16.0, 256.0] {
            let same = (0..50).all(|i| {
                let x = f64::from(i) * 0.71;
                (gradient_noise(x, 0.3, 4) - gradient_noise(x + period, 0.3, 4)).abs() < 1e-9
            });
            assert!(!same, "repeats with period {period}");
        }
        let r = cell_random(4, -2, 9);
        assert!((0.0..1.0).contains(&r) && r != cell_random(5, -2, 9));
    }
}
