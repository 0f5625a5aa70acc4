//! CEM overhead per step without the objective: sampling K = 150 points in
//! 4-D, ranking, and refitting mean and covariance. The objective returns
//! precomputed scores, so the figure is the optimiser's own cost.
//!
//! Run: `cargo bench -p kernels --bench cem`.

use divan::Bencher;
use kernels::cem::{Cem, CemParams, Samples};
use rand::SeedableRng;
use std::convert::Infallible;

fn main() {
    divan::main();
}

/// One step of the paper's configuration.
#[divan::bench(sample_count = 200)]
fn step_k150_d4(bencher: Bencher) {
    let cem = Cem::new(CemParams::default()).expect("paper defaults");
    let scores: Vec<f64> = (0..150).map(|i| ((i * 37) % 150) as f64).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    bencher.bench_local(|| {
        let mut state = cem.init::<Infallible>(None).expect("standard start");
        let mut objective = |_s: Samples<'_>| Ok::<_, Infallible>(scores.clone());
        cem.step(&mut state, &mut rng, &mut objective).expect("cannot fail")
    });
}
