use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::convert::Infallible;

/// Maximises `f` pointwise with a tight stopping rule.
fn maximise(f: impl Fn(&[f64]) -> f64, seed: u64, max_iterations: usize) -> CemOutcome {
    // Far below what the covariance floor allows: these run to the cap.
    let params = CemParams { det_ratio: 1e-40, max_iterations, ..CemParams::default() };
    let cem = Cem::new(params).expect("valid params");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    cem.run(None, &mut rng, |s: Samples<'_>| Ok::<_, Infallible>(s.iter().map(&f).collect()))
        .expect("objective cannot fail")
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn sphere_converges_to_its_centre() {
    let c = [1.0, -0.5, 0.5, 1.5];
    let out = maximise(|x| -distance(x, &c).powi(2), 1, 200);
    assert!(distance(&out.mean, &c) < 2e-3, "mean {:?}", out.mean);
    let best = out.best.expect("finite scores");
    assert!(best.score > -1e-5, "best {}", best.score);
}

#[test]
fn shifted_gaussian_bump_is_found() {
    let c = [0.8, -0.3, 0.2, -1.0];
    let out = maximise(|x| (-distance(x, &c).powi(2) / (2.0 * 0.25)).exp(), 2, 200);
    assert!(distance(&out.mean, &c) < 2e-3, "mean {:?}", out.mean);
}

#[test]
fn rosenbrock_descends_into_its_valley() {
    let rosenbrock = |x: &[f64]| -> f64 {
        x.windows(2).map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2)).sum()
    };
    // Plain CEM slides into the curved valley quickly and then crawls along
    // it: from f = 3 at the origin to under 1.2, on the floor x[i+1] ≈ x[i]².
    let out = maximise(|x| -rosenbrock(x), 3, 300);
    let best = out.best.expect("finite scores");
    assert!(best.score > -1.2, "best {}", best.score);
    let p = &best.point;
    assert!(p.windows(2).all(|w| (w[1] - w[0] * w[0]).abs() < 0.1), "off the valley floor: {p:?}");
    assert!(p[0] > 0.5, "not moving toward (1, 1, 1, 1): {p:?}");
}

#[test]
fn same_seed_same_result_other_seed_differs() {
    let f = |x: &[f64]| -x.iter().map(|v| (v - 0.3).powi(2)).sum::<f64>();
    let a = maximise(f, 42, 20);
    let b = maximise(f, 42, 20);
    let c = maximise(f, 43, 20);
    assert_eq!(a.trace, b.trace);
    assert_eq!(a.mean, b.mean);
    assert_ne!(a.mean, c.mean);
}

#[test]
fn run_seeded_is_reproducible() {
    let cem = Cem::new(CemParams::default()).expect("valid");
    let f = |s: Samples<'_>| {
        Ok::<_, Infallible>(s.iter().map(|x| -x.iter().map(|v| v * v).sum::<f64>()).collect())
    };
    let (a, b) = (cem.run_seeded(None, 99, f).expect("ok"), cem.run_seeded(None, 99, f).expect("ok"));
    assert_eq!(a.trace, b.trace);
    assert_ne!(a.trace, cem.run_seeded(None, 100, f).expect("ok").trace);
}

#[test]
fn paper_rule_stops_on_determinant() {
    let cem = Cem::new(CemParams::default()).expect("paper defaults are valid");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let c = [0.5, 0.5, -0.5, 0.0];
    let out = cem
        .run(None, &mut rng, |s: Samples<'_>| {
            Ok::<_, Infallible>(s.iter().map(|x| -distance(x, &c)).collect())
        })
        .expect("objective cannot fail");
    assert_eq!(out.stop, StopReason::Converged);
    let last = out.trace.last().expect("at least one step");
    assert!(last.det < 0.2, "det {}", last.det);
    assert!(out.trace[..out.trace.len() - 1].iter().all(|r| r.det >= 0.2));
    assert_eq!(out.evaluations, out.iterations * 150);
    assert!(out.trace.iter().all(|r| r.best_score >= r.mean_elite_score));
    // Each record's covariance is the refit Σ whose determinant it reports.
    for r in &out.trace {
        let sigma = Gaussian::new(r.mean.clone(), r.covariance.clone()).expect("a valid refit");
        assert!((sigma.det() - r.det).abs() <= 1e-9 * r.det.max(1e-300), "{} vs {}", sigma.det(), r.det);
    }
}

#[test]
fn warm_start_uses_its_own_determinant() {
    let c = [0.2, 0.1, -0.1, 0.3];
    let start = Gaussian::isotropic(c.to_vec(), 0.05).expect("valid start");
    let cem = Cem::new(CemParams { det_ratio: 1e-12, ..CemParams::default() }).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let out = cem
        .run(Some(start), &mut rng, |s: Samples<'_>| {
            Ok::<_, Infallible>(s.iter().map(|x| -distance(x, &c)).collect())
        })
        .expect("objective cannot fail");
    assert_eq!(out.stop, StopReason::Converged);
    // det Σ₀ = 0.05⁴; stopping below 1e-12 of that means a det under ~6e-18.
    assert!(out.trace.last().map(|r| r.det).unwrap_or(1.0) < 0.05f64.powi(4) * 1e-12);
    assert!(distance(&out.mean, &c) < 0.01);
}

#[test]
fn nan_scores_rank_last() {
    let c = [1.0, 0.0, 0.0, 0.0];
    let out = maximise(|x| if x[0] < 0.0 { f64::NAN } else { -distance(x, &c) }, 11, 100);
    assert!(distance(&out.mean, &c) < 0.01);
    assert!(out.best.expect("some finite").score.is_finite());
}

#[test]
fn reports_objective_and_count_errors() {
    let cem = Cem::new(CemParams::default()).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let failed = cem.run(None, &mut rng, |_s: Samples<'_>| Err::<Vec<f64>, _>("decoder down"));
    assert!(matches!(failed, Err(CemError::Objective("decoder down"))));
    let short = cem.run(None, &mut rng, |_s: Samples<'_>| Ok::<_, Infallible>(vec![0.0; 3]));
    assert!(matches!(short, Err(CemError::ScoreCount { expected: 150, actual: 3 })));
    let wrong_dim = cem.init::<Infallible>(Some(Gaussian::standard(3).expect("valid")));
    assert!(matches!(wrong_dim, Err(CemError::StartDimension { expected: 4, actual: 3 })));
}

#[test]
fn rejects_invalid_params() {
    for bad in [
        CemParams { dim: 0, ..CemParams::default() },
        CemParams { samples: 1, ..CemParams::default() },
        CemParams { elite_fraction: 0.0, ..CemParams::default() },
        CemParams { elite_fraction: f64::NAN, ..CemParams::default() },
        CemParams { det_ratio: -1.0, ..CemParams::default() },
        CemParams { max_iterations: 0, ..CemParams::default() },
        CemParams { covariance_floor: f64::INFINITY, ..CemParams::default() },
    ] {
        assert!(matches!(Cem::new(bad), Err(CemError::InvalidParams(_))), "{bad:?}");
    }
    assert_eq!(CemParams::default().elites(), 45);
}

#[test]
fn samples_view_exposes_rows() {
    let data = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let s = Samples { dim: 2, data: &data };
    assert_eq!(s.len(), 3);
    assert_eq!(s.get(1), Some(&[3.0, 4.0][..]));
    assert_eq!(s.get(3), None);
    assert_eq!(s.iter().count(), 3);
}

#[test]
fn interleaved_ask_tell_searches_match_separate_runs() {
    // Two searches stepped in lockstep through ask/tell (as the engine does to
    // decode several candidates' samples in one batch) end exactly where each
    // would have ended alone.
    let cem = Cem::new(CemParams::default()).expect("params");
    let targets = [[0.5, -0.2, 0.1, 0.0], [-1.0, 0.3, 0.0, 0.4]];
    let score = |t: &[f64; 4], p: &[f64]| -distance(t, p);
    let alone: Vec<_> = targets
        .iter()
        .map(|t| {
            cem.run_seeded::<Infallible, _>(None, 9, |s| Ok(s.iter().map(|p| score(t, p)).collect()))
                .expect("run")
        })
        .collect();
    let mut states: Vec<_> = (0..2).map(|_| cem.init::<Infallible>(None).expect("init")).collect();
    let mut rngs: Vec<_> = (0..2).map(|_| <ChaCha8Rng as SeedableRng>::seed_from_u64(9)).collect();
    let mut done = [false; 2];
    while !done.iter().all(|&d| d) {
        for i in 0..2 {
            if done[i] {
                continue;
            }
            let points = cem.ask(&states[i], &mut rngs[i]);
            let scores: Vec<f64> = points.chunks_exact(4).map(|p| score(&targets[i], p)).collect();
            cem.tell::<Infallible>(&mut states[i], &points, &scores).expect("tell");
            done[i] = cem.stop_reason(&states[i]).is_some();
        }
    }
    for (state, outcome) in states.iter().zip(&alone) {
        assert_eq!(state.distribution.mean(), outcome.mean.as_slice());
        assert_eq!(state.iteration, outcome.iterations);
    }
    let wrong = cem.tell::<Infallible>(&mut states[0], &[0.0; 8], &[0.0; 2]);
    assert!(wrong.is_err());
}
