//! The few reductions the matching paths share, written with portable SIMD
//! (`wide`) so they vectorise on every target.

use wide::f32x8;

/// Independent accumulators per reduction: one running sum would make every
/// add wait for the previous one (about 4 cycles each); four hide that
/// latency.
const ACCUMULATORS: usize = 4;

/// Folds `values` 8 lanes at a time into [`ACCUMULATORS`] independent
/// accumulators with `step(acc, v)`, and returns their lane-wise total and
/// the tail shorter than 8 that is left over.
fn fold_lanes(values: &[f32], step: impl Fn(f32x8, f32x8) -> f32x8) -> (f32x8, &[f32]) {
    let (chunks, tail) = values.as_chunks::<8>();
    let (groups, rest) = chunks.as_chunks::<ACCUMULATORS>();
    let mut acc = [f32x8::ZERO; ACCUMULATORS];
    for group in groups {
        for (a, &chunk) in acc.iter_mut().zip(group) {
            *a = step(*a, f32x8::from(chunk));
        }
    }
    for (a, &chunk) in acc.iter_mut().zip(rest) {
        *a = step(*a, f32x8::from(chunk));
    }
    (acc.iter().fold(f32x8::ZERO, |total, &a| total + a), tail)
}

/// `Σ v`.
pub(crate) fn sum(values: &[f32]) -> f64 {
    let (acc, tail) = fold_lanes(values, |acc, v| acc + v);
    acc.to_array().iter().chain(tail).map(|&v| f64::from(v)).sum()
}

/// `Σ (v − mean)²`.
pub(crate) fn sum_squared_deviation(values: &[f32], mean: f32) -> f64 {
    let m = f32x8::splat(mean);
    let (acc, tail) = fold_lanes(values, |acc, v| {
        let d = v - m;
        d.mul_add(d, acc)
    });
    let tail: f64 = tail.iter().map(|&v| f64::from((v - mean) * (v - mean))).sum();
    acc.to_array().iter().map(|&v| f64::from(v)).sum::<f64>() + tail
}

/// `Σ a·b` over the shorter of the two.
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let len = a.len().min(b.len());
    let ((a8, a_tail), (b8, b_tail)) = (a[..len].as_chunks::<8>(), b[..len].as_chunks::<8>());
    let (a_groups, a_rest) = a8.as_chunks::<ACCUMULATORS>();
    let (b_groups, b_rest) = b8.as_chunks::<ACCUMULATORS>();
    let mut acc = [f32x8::ZERO; ACCUMULATORS];
    for (ga, gb) in a_groups.iter().zip(b_groups) {
        for ((acc, &x), &y) in acc.iter_mut().zip(ga).zip(gb) {
            *acc = f32x8::from(x).mul_add(f32x8::from(y), *acc);
        }
    }
    for ((acc, &x), &y) in acc.iter_mut().zip(a_rest).zip(b_rest) {
        *acc = f32x8::from(x).mul_add(f32x8::from(y), *acc);
    }
    let total = acc.iter().fold(f32x8::ZERO, |total, &a| total + a);
    total.reduce_add() + a_tail.iter().zip(b_tail).map(|(x, y)| x * y).sum::<f32>()
}

/// `(Σ a, Σ a·b)` over the shorter of the two in one pass, so `a` is loaded
/// once for both.
pub(crate) fn sum_and_dot(a: &[f32], b: &[f32]) -> (f64, f64) {
    let len = a.len().min(b.len());
    let ((a8, a_tail), (b8, b_tail)) = (a[..len].as_chunks::<8>(), b[..len].as_chunks::<8>());
    let (a_pairs, a_rest) = a8.as_chunks::<2>();
    let (b_pairs, b_rest) = b8.as_chunks::<2>();
    let (mut sums, mut dots) = ([f32x8::ZERO; 2], [f32x8::ZERO; 2]);
    for (pa, pb) in a_pairs.iter().zip(b_pairs) {
        for i in 0..2 {
            let (x, y) = (f32x8::from(pa[i]), f32x8::from(pb[i]));
            sums[i] += x;
            dots[i] = x.mul_add(y, dots[i]);
        }
    }
    for (&x, &y) in a_rest.iter().zip(b_rest) {
        let (x, y) = (f32x8::from(x), f32x8::from(y));
        sums[0] += x;
        dots[0] = x.mul_add(y, dots[0]);
    }
    let total = |acc: [f32x8; 2]| (acc[0] + acc[1]).to_array().iter().map(|&v| f64::from(v)).sum::<f64>();
    let sum = total(sums) + a_tail.iter().map(|&v| f64::from(v)).sum::<f64>();
    let dot = total(dots) + a_tail.iter().zip(b_tail).map(|(&x, &y)| f64::from(x * y)).sum::<f64>();
    (sum, dot)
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
        assert!((dot(&a, &b) - plain_dot).abs() < 1e-4);
        assert_eq!(dot(&a[..3], &b), a[..3].iter().zip(&b).map(|(x, y)| x * y).sum::<f32>());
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
            let d = f64::from(dot(&a, &b));
            assert!((d - plain_dot).abs() < 1e-5 * len.max(1) as f64, "dot at {len}");
            let (fused_sum, fused_dot) = sum_and_dot(&a, &b);
            assert!((fused_sum - plain_sum).abs() < 1e-6 * len.max(1) as f64, "fused sum at {len}");
            assert!((fused_dot - plain_dot).abs() < 1e-5 * len.max(1) as f64, "fused dot at {len}");
        }
    }
}
