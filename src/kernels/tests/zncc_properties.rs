//! The fast ZNCC paths against the `f64` reference, on random sizes and
//! contents, and the fixed cases every implementation must get right.

use kernels::image::{GrayImage, TemplateBatch};
use kernels::zncc::{reference, MatchContext, Method, ScoreMap};
use proptest::prelude::*;

const TOLERANCE: f32 = 1e-4;

fn image(width: usize, height: usize, pixels: Vec<f32>) -> GrayImage {
    GrayImage::new(width, height, pixels).expect("generated sizes match")
}

/// A random image: uniform noise blended with a smooth gradient, so windows
/// range from busy to nearly flat.
fn arb_image(width: usize, height: usize) -> impl Strategy<Value = GrayImage> {
    (proptest::collection::vec(0.0f32..1.0, width * height), 0.0f32..1.0, 0.0f32..0.1).prop_map(
        move |(noise, blend, slope)| {
            let pixels = noise
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    let (x, y) = ((i % width) as f32, (i / width) as f32);
                    blend * n + (1.0 - blend) * (0.3 + slope * (x + 0.5 * y)).fract()
                })
                .collect();
            image(width, height, pixels)
        },
    )
}

/// A frame, and a template no larger than it (at least 4x4: smaller ones
/// have so few pixels that a single-precision FFT cannot hold 1e-4 on
/// nearly flat windows, and no caller matches them).
fn arb_case() -> impl Strategy<Value = (GrayImage, GrayImage)> {
    (6usize..48, 6usize..40)
        .prop_flat_map(|(fw, fh)| (Just(fw), Just(fh), 4usize..=fw, 4usize..=fh))
        .prop_flat_map(|(fw, fh, tw, th)| (arb_image(fw, fh), arb_image(tw, th)))
}

fn max_difference(a: &ScoreMap, b: &ScoreMap) -> f32 {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    a.scores().iter().zip(b.scores()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn fft_and_direct_match_reference((frame, template) in arb_case()) {
        let expected = reference::score_map(frame.view(), template.view()).expect("template fits");
        for method in [Method::Fft, Method::Direct, Method::Auto] {
            let ctx = MatchContext::with_method(frame.view(), template.width(), template.height(), method)
                .expect("template fits");
            let map = ctx.score_map(template.view()).expect("sizes match");
            let diff = max_difference(&map, &expected);
            prop_assert!(diff <= TOLERANCE, "{:?}: max |Δ| = {}", method, diff);
            let best = ctx.best(template.view()).expect("sizes match");
            prop_assert!((best.score - expected.best().score).abs() <= TOLERANCE);
            // A template the size of the frame scores its one position in f64.
            let at_best = map.get(best.x, best.y).expect("best lies on the map");
            prop_assert!((at_best - best.score).abs() <= 1e-6, "{} vs {}", at_best, best.score);
        }
    }

    /// A template the size of its crop takes the one-position path.
    #[test]
    fn one_position_matches_reference(
        (crop, template) in (4usize..80, 4usize..80)
            .prop_flat_map(|(w, h)| (arb_image(w, h), arb_image(w, h)))
    ) {
        let expected = reference::score_map(crop.view(), template.view()).expect("same size");
        let ctx = MatchContext::new(crop.view(), template.width(), template.height()).expect("fits");
        let best = ctx.best_batch(&[template.view()]).expect("sizes match");
        prop_assert_eq!((best[0].x, best[0].y), (0, 0));
        prop_assert!((best[0].score - expected.best().score).abs() <= TOLERANCE);
    }

    #[test]
    fn batch_equals_one_by_one((frame, template) in arb_case(), shift in 0.0f32..0.5) {
        let shifted: Vec<f32> = template.pixels().iter().map(|v| (v * 0.7 + shift).min(1.0)).collect();
        let mut flat = template.pixels().to_vec();
        flat.extend_from_slice(&shifted);
        let batch = TemplateBatch::new(template.width(), template.height(), &flat).expect("whole templates");
        let ctx = MatchContext::new(frame.view(), template.width(), template.height()).expect("fits");
        let views = batch.views();
        let bests = ctx.best_batch(&views).expect("sizes match");
        let maps = ctx.score_map_batch(&views).expect("sizes match");
        // Pairs share one complex transform, so the last bits may differ.
        for ((view, best), map) in views.iter().zip(&bests).zip(&maps) {
            let single = ctx.score_map(*view).expect("sizes match");
            prop_assert!(max_difference(map, &single) <= 1e-5);
            prop_assert!((best.score - single.best().score).abs() <= 1e-5);
            prop_assert!((map.get(best.x, best.y).expect("inside") - best.score).abs() <= 1e-5);
        }
    }
}

fn structured_frame(width: usize, height: usize) -> GrayImage {
    let pixels = (0..width * height)
        .map(|i| {
            let (x, y) = ((i % width) as f32, (i / width) as f32);
            0.5 + 0.25 * (x * 0.37).sin() * (y * 0.21).cos() + 0.2 * ((x * y * 0.013).sin())
        })
        .collect();
    image(width, height, pixels)
}

#[test]
fn constant_images_score_zero() {
    let flat = GrayImage::filled(40, 30, 0.4).expect("valid");
    let busy = structured_frame(40, 30);
    let flat_t = GrayImage::filled(8, 8, 0.9).expect("valid");
    let busy_t = busy.crop(3, 4, 8, 8).expect("inside");
    for method in [Method::Fft, Method::Direct] {
        for (frame, template) in [(&flat, &busy_t), (&busy, &flat_t), (&flat, &flat_t)] {
            let ctx = MatchContext::with_method(frame.view(), 8, 8, method).expect("fits");
            let map = ctx.score_map(template.view()).expect("sizes match");
            assert!(map.scores().iter().all(|&s| s == 0.0), "{method:?}");
        }
    }
}

#[test]
fn cut_template_scores_one_at_its_place_and_negated_minus_one() {
    let frame = structured_frame(640, 480);
    let (x, y) = (301, 187);
    let template = frame.crop(x, y, 64, 64).expect("inside");
    let negated = image(64, 64, template.pixels().iter().map(|v| 1.0 - v).collect());
    for method in [Method::Fft, Method::Direct] {
        let ctx = MatchContext::with_method(frame.view(), 64, 64, method).expect("fits");
        let best = ctx.best(template.view()).expect("sizes match");
        assert_eq!((best.x, best.y), (x, y), "{method:?}");
        assert!((best.score - 1.0).abs() < TOLERANCE, "{method:?}: {}", best.score);
        let map = ctx.score_map(negated.view()).expect("sizes match");
        let at = map.get(x, y).expect("inside map");
        assert!((at + 1.0).abs() < TOLERANCE, "{method:?}: {at}");
    }
}

#[test]
fn template_the_size_of_its_target_uses_direct_and_scores_once() {
    let crop = structured_frame(64, 64);
    let ctx = MatchContext::new(crop.view(), 64, 64).expect("fits");
    assert_eq!(ctx.method(), Method::Direct);
    assert_eq!(ctx.map_size(), (1, 1));
    let score = ctx.best(crop.view()).expect("sizes match").score;
    assert!((score - 1.0).abs() < TOLERANCE);
    let large = MatchContext::new(structured_frame(640, 480).view(), 64, 64).expect("fits");
    assert_eq!(large.method(), Method::Fft);
}

#[test]
fn errors_instead_of_panics() {
    let frame = structured_frame(20, 20);
    assert!(MatchContext::new(frame.view(), 21, 4).is_err());
    assert!(MatchContext::new(frame.view(), 0, 4).is_err());
    let ctx = MatchContext::new(frame.view(), 8, 8).expect("fits");
    let wrong = GrayImage::filled(8, 9, 0.5).expect("valid");
    assert!(ctx.best(wrong.view()).is_err());
    assert!(ctx.best_batch(&[wrong.view()]).is_err());
    assert!(reference::score_map(frame.view(), GrayImage::filled(30, 2, 0.0).expect("valid").view()).is_err());
}

#[test]
fn banded_transform_matches_reference_on_a_tall_frame() {
    // 200 rows with a 64-row template: several overlap-save bands.
    let frame = structured_frame(150, 200);
    let template =
        image(64, 64, frame.crop(40, 90, 64, 64).expect("inside").pixels().iter().map(|v| v * v).collect());
    let ctx = MatchContext::with_method(frame.view(), 64, 64, Method::Fft).expect("fits");
    let expected = reference::score_map(frame.view(), template.view()).expect("fits");
    let diff = max_difference(&ctx.score_map(template.view()).expect("sizes match"), &expected);
    assert!(diff <= TOLERANCE, "max |Δ| = {diff}");
}
