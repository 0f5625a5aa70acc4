//! The few reductions the matching paths share.
//!
//! The sums and dot products run through `pulp`, which picks the widest
//! instruction set the CPU has when the process starts (AVX2 with FMA on
//! x86-64 since 2013, plain scalar code elsewhere) without `unsafe` here:
//! one build serves every cell and server, and on this project's x86-64
//! machines it runs twice as fast as the SSE2 baseline a default build
//! targets. The row maxima stay on portable `wide` lanes, whose fixed
//! width of 8 the callers rely on.

use std::sync::LazyLock;

use pulp::{Arch, Simd, WithSimd};
use wide::f32x8;

/// Independent accumulators per reduction: one running sum would make every
/// add wait for the previous one (about 4 cycles each); four hide that
/// latency.
const ACCUMULATORS: usize = 4;

/// The instruction set detected once per process.
static ARCH: LazyLock<Arch> = LazyLock::new(Arch::new);

/// Runs `op` with the instruction set detected once per process; code
/// inside calls the `*_lanes` helpers with the `simd` it is handed, so a
/// loop over many short slices pays for the dispatch once.
pub(crate) fn dispatch<Op: WithSimd>(op: Op) -> Op::Output {
    ARCH.dispatch(op)
}

/// Lane-wise total of `accumulators`, summed in `f64`.
#[inline(always)]
fn lanes_total<S: Simd>(accumulators: &[S::f32s]) -> f64 {
    bytemuck::cast_slice::<S::f32s, f32>(accumulators).iter().map(|&v| f64::from(v)).sum()
}

/// Folds `a` into [`ACCUMULATORS`] independent lane accumulators with
/// `step(accumulator, lanes)`, and returns them and the scalar tail of `a`
/// left over.
#[inline(always)]
fn fold_lanes<S: Simd>(
    simd: S,
    a: &[f32],
    step: impl Fn(S::f32s, S::f32s) -> S::f32s,
) -> ([S::f32s; ACCUMULATORS], &[f32]) {
    let (lanes, tail) = S::as_simd_f32s(a);
    let (groups, rest) = pulp::as_arrays::<ACCUMULATORS, _>(lanes);
    let mut acc = [simd.splat_f32s(0.0); ACCUMULATORS];
    for group in groups {
        for i in 0..ACCUMULATORS {
            acc[i] = step(acc[i], group[i]);
        }
    }
    for (i, &x) in rest.iter().enumerate() {
        acc[i] = step(acc[i], x);
    }
    (acc, tail)
}

/// [`ACCUMULATORS`] pairs of lane accumulators.
type Pairs<S> = [[<S as Simd>::f32s; 2]; ACCUMULATORS];

/// Folds `a` (and `b`, lane for lane) into [`ACCUMULATORS`] pairs of
/// independent accumulators with `step([first, second], a, b)`, and returns
/// the pairs and the scalar tails of `a` and `b` left over.
#[inline(always)]
fn fold_pairs<'a, S: Simd>(
    simd: S,
    a: &'a [f32],
    b: &'a [f32],
    step: impl Fn([S::f32s; 2], S::f32s, S::f32s) -> [S::f32s; 2],
) -> (Pairs<S>, &'a [f32], &'a [f32]) {
    let len = a.len().min(b.len());
    let ((a_lanes, a_tail), (b_lanes, b_tail)) = (S::as_simd_f32s(&a[..len]), S::as_simd_f32s(&b[..len]));
    let (a_groups, a_rest) = pulp::as_arrays::<ACCUMULATORS, _>(a_lanes);
    let (b_groups, b_rest) = pulp::as_arrays::<ACCUMULATORS, _>(b_lanes);
    let zero = simd.splat_f32s(0.0);
    let mut acc = [[zero; 2]; ACCUMULATORS];
    for (ga, gb) in a_groups.iter().zip(b_groups) {
        for i in 0..ACCUMULATORS {
            acc[i] = step(acc[i], ga[i], gb[i]);
        }
    }
    for (i, (&x, &y)) in a_rest.iter().zip(b_rest).enumerate() {
        acc[i] = step(acc[i], x, y);
    }
    (acc, a_tail, b_tail)
}

/// The `which` (0 or 1) member of every accumulator pair, totalled in `f64`.
#[inline(always)]
fn pairs_total<S: Simd>(acc: &Pairs<S>, which: usize) -> f64 {
    let members: [S::f32s; ACCUMULATORS] = std::array::from_fn(|i| acc[i][which]);
    lanes_total::<S>(&members)
}

/// `(Σ a, Σ a·b)` over the shorter of the two, inside [`dispatch`].
#[inline(always)]
pub(crate) fn sum_and_dot_lanes<S: Simd>(simd: S, a: &[f32], b: &[f32]) -> (f64, f64) {
    let (acc, a_tail, b_tail) =
        fold_pairs(simd, a, b, |[s, d], x, y| [simd.add_f32s(s, x), simd.mul_add_f32s(x, y, d)]);
    let sum = pairs_total::<S>(&acc, 0) + a_tail.iter().map(|&v| f64::from(v)).sum::<f64>();
    let dot =
        pairs_total::<S>(&acc, 1) + a_tail.iter().zip(b_tail).map(|(&x, &y)| f64::from(x * y)).sum::<f64>();
    (sum, dot)
}

/// `Σ a·b` over the shorter of the two, inside [`dispatch`]; totalled in
/// `f32`, which is cheap for the short rows the direct path multiplies.
#[inline(always)]
pub(crate) fn dot_lanes<S: Simd>(simd: S, a: &[f32], b: &[f32]) -> f32 {
    let (acc, a_tail, b_tail) = fold_pairs(simd, a, b, |[s, d], x, y| [s, simd.mul_add_f32s(x, y, d)]);
    let total = acc.iter().fold(simd.splat_f32s(0.0), |t, pair| simd.add_f32s(t, pair[1]));
    simd.reduce_sum_f32s(total) + a_tail.iter().zip(b_tail).map(|(x, y)| x * y).sum::<f32>()
}

/// The reductions callers outside [`dispatch`] ask for.
enum Reduction<'a> {
    /// `(Σ a, 0)`.
    Sum { a: &'a [f32] },
    /// `(Σ a, Σ a·b)` over the shorter of `a` and `b`.
    SumAndDot { a: &'a [f32], b: &'a [f32] },
    /// `(Σ (a − shift)², 0)`.
    SquaredDeviation { a: &'a [f32], shift: f32 },
}

impl WithSimd for Reduction<'_> {
    type Output = (f64, f64);

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output {
        match self {
            Reduction::Sum { a } => {
                let (acc, tail) = fold_lanes(simd, a, |s, x| simd.add_f32s(s, x));
                (lanes_total::<S>(&acc) + tail.iter().map(|&v| f64::from(v)).sum::<f64>(), 0.0)
            }
            Reduction::SumAndDot { a, b } => sum_and_dot_lanes(simd, a, b),
            Reduction::SquaredDeviation { a, shift } => {
                let m = simd.splat_f32s(shift);
                let (acc, tail) = fold_lanes(simd, a, |s, x| {
                    let v = simd.sub_f32s(x, m);
                    simd.mul_add_f32s(v, v, s)
                });
                let tail: f64 = tail.iter().map(|&v| f64::from((v - shift) * (v - shift))).sum();
                (lanes_total::<S>(&acc) + tail, 0.0)
            }
        }
    }
}

/// `Σ v`.
pub(crate) fn sum(values: &[f32]) -> f64 {
    dispatch(Reduction::Sum { a: values }).0
}

/// `Σ (v − mean)²`.
pub(crate) fn sum_squared_deviation(values: &[f32], mean: f32) -> f64 {
    dispatch(Reduction::SquaredDeviation { a: values, shift: mean }).0
}

/// `(Σ a, Σ a·b)` over the shorter of the two in one pass, so `a` is loaded
/// once for both.
pub(crate) fn sum_and_dot(a: &[f32], b: &[f32]) -> (f64, f64) {
    dispatch(Reduction::SumAndDot { a, b })
}

/// `max(values · weights)` over the shorter of the two, as 8 lanes: lane
/// `j` holds the maximum over indices `≡ j (mod 8)`.
pub(crate) fn max_product_lanes(values: &[f32], weights: &[f32]) -> [f32; 8] {
    let len = values.len().min(weights.len());
    let ((v8, v_tail), (w8, w_tail)) = (values[..len].as_chunks::<8>(), weights[..len].as_chunks::<8>());
    let acc = v8
        .iter()
        .zip(w8)
        .fold(f32x8::splat(f32::NEG_INFINITY), |acc, (&v, &w)| acc.max(f32x8::from(v) * f32x8::from(w)));
    let mut lanes = acc.to_array();
    for (i, (&v, &w)) in v_tail.iter().zip(w_tail).enumerate() {
        lanes[(len - v_tail.len() + i) % 8] = lanes[(len - v_tail.len() + i) % 8].max(v * w);
    }
    lanes
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Σ a·b` through the dispatched [`dot_lanes`], as the direct path calls it.
    fn dot(a: &[f32], b: &[f32]) -> f64 {
        struct Dot<'a>(&'a [f32], &'a [f32]);
        impl WithSimd for Dot<'_> {
            type Output = f64;
            fn with_simd<S: Simd>(self, simd: S) -> f64 {
                f64::from(dot_lanes(simd, self.0, self.1))
            }
        }
        dispatch(Dot(a, b))
    }

    /// The scalar fallback gives the same reductions as the detected set.
    #[test]
    fn scalar_fallback_agrees_with_the_detected_instruction_set() {
        let a: Vec<f32> = (0..4099).map(|i| 0.5 + 0.4 * (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..4099).map(|i| (i as f32 * 0.11).cos()).collect();
        let (sum, fused) = sum_and_dot(&a, &b);
        let (scalar_sum, scalar_dot) = sum_and_dot_lanes(pulp::Scalar::new(), &a, &b);
        assert!((sum - scalar_sum).abs() < 1e-3, "{sum} vs {scalar_sum}");
        assert!((fused - scalar_dot).abs() < 1e-3, "{fused} vs {scalar_dot}");
        assert!((dot(&a, &b) - f64::from(dot_lanes(pulp::Scalar::new(), &a, &b))).abs() < 1e-2);
    }

    #[test]
    fn reductions_match_plain_loops() {
        let a: Vec<f32> = (0..77).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..77).map(|i| (i as f32 * 0.11).cos()).collect();
        let plain_sum: f64 = a.iter().map(|&v| f64::from(v)).sum();
        assert!((sum(&a) - plain_sum).abs() < 1e-5);
        let mean = (plain_sum / 77.0) as f32;
        let plain_dev: f64 = a.iter().map(|&v| f64::from((v - mean) * (v - mean))).sum();
        assert!((sum_squared_deviation(&a, mean) - plain_dev).abs() < 1e-5);
        let plain_dot: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - f64::from(plain_dot)).abs() < 1e-4);
        let short: f64 = a[..3].iter().zip(&b).map(|(&x, &y)| f64::from(x * y)).sum();
        assert!((dot(&a[..3], &b) - short).abs() < 1e-6);
        let lanes = max_product_lanes(&a, &b);
        for (j, &lane) in lanes.iter().enumerate() {
            let plain = (j..77).step_by(8).map(|i| a[i] * b[i]).fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(lane, plain, "lane {j}");
        }
    }

    /// Every split of a slice into accumulator groups, remainder chunks
    /// and a tail, up to a 64x64 template.
    #[test]
    fn reductions_match_plain_loops_at_every_length() {
        for len in (0..100).chain([4095, 4096, 4097]) {
            let a: Vec<f32> = (0..len).map(|i| 0.5 + 0.4 * (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..len).map(|i| (i as f32 * 0.11).cos()).collect();
            let plain_sum: f64 = a.iter().map(|&v| f64::from(v)).sum();
            assert!((sum(&a) - plain_sum).abs() < 1e-6 * len.max(1) as f64, "sum at {len}");
            let mean = 0.5;
            let plain_dev: f64 = a.iter().map(|&v| f64::from(v - mean).powi(2)).sum();
            let dev = sum_squared_deviation(&a, mean);
            assert!((dev - plain_dev).abs() < 1e-6 * len.max(1) as f64, "deviation at {len}");
            let plain_dot: f64 = a.iter().zip(&b).map(|(&x, &y)| f64::from(x) * f64::from(y)).sum();
            let d = dot(&a, &b);
            assert!((d - plain_dot).abs() < 1e-5 * len.max(1) as f64, "dot at {len}");
            let (fused_sum, fused_dot) = sum_and_dot(&a, &b);
            assert!((fused_sum - plain_sum).abs() < 1e-6 * len.max(1) as f64, "fused sum at {len}");
            assert!((fused_dot - plain_dot).abs() < 1e-5 * len.max(1) as f64, "fused dot at {len}");
        }
    }
}
