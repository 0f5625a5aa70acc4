//! The random draws every part of a look is made from.

use rand::Rng;

/// A value drawn log-uniformly from `lo..hi`.
pub(super) fn log_uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo.ln()..hi.ln()).exp()
}

/// `c` with every channel times `s`.
pub(super) fn scale(c: [f64; 3], s: f64) -> [f64; 3] {
    c.map(|v| v * s)
}

/// A colour near grey `value` with channels off by up to `tint` (relative).
pub(super) fn tinted(rng: &mut impl Rng, value: f64, tint: f64) -> [f64; 3] {
    [(); 3].map(|_| value * (1.0 + rng.random_range(-tint..=tint)))
}

/// A grey drawn from `lo..hi`, tinted as [`tinted`].
pub(super) fn grey(rng: &mut impl Rng, lo: f64, hi: f64, tint: f64) -> [f64; 3] {
    let value = rng.random_range(lo..hi);
    tinted(rng, value, tint)
}
