//! The few reductions the matching paths share, written with portable SIMD
//! (`wide`) so they vectorise on every target.

use wide::f32x8;

fn lanes(values: &[f32]) -> (impl Iterator<Item = f32x8> + '_, &[f32]) {
    let (chunks, tail) = values.as_chunks::<8>();
    (chunks.iter().map(|&c| f32x8::from(c)), tail)
}

/// `Σ v`.
pub(crate) fn sum(values: &[f32]) -> f64 {
    let (chunks, tail) = lanes(values);
    let acc = chunks.fold(f32x8::ZERO, |acc, v| acc + v);
    acc.to_array().iter().chain(tail).map(|&v| f64::from(v)).sum()
}

/// `Σ (v − mean)²`.
pub(crate) fn sum_squared_deviation(values: &[f32], mean: f32) -> f64 {
    let (chunks, tail) = lanes(values);
    let m = f32x8::splat(mean);
    let acc = chunks.fold(f32x8::ZERO, |acc, v| {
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
    let acc =
        a8.iter().zip(b8).fold(f32x8::ZERO, |acc, (&x, &y)| f32x8::from(x).mul_add(f32x8::from(y), acc));
    acc.reduce_add() + a_tail.iter().zip(b_tail).map(|(x, y)| x * y).sum::<f32>()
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
}
