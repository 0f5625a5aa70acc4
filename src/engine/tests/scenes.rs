//! The engine on simulator scenes, with the committed models.
//!
//! Needs the ONNX Runtime library (`bash deploy/install-onnxruntime.sh`).

use std::sync::LazyLock;

use engine::{
    CropMode, Engine, FrameView, MatchParams, Ranking, RefineParams, RefineStrategy, TemplateSpec,
    UpdateParams, UpdateStrategy,
};
use kernels::boxes::{BBox, Detection};
use kernels::image::GrayImage;
use sim::parts::PartClass;
use sim::render::{render, Rendered};
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::{ground_truth, PartTruth};
use vision::models::default_models_dir;
use vision::{Models, SessionOptions, TEMPLATE_SIDE};

static ENGINE: LazyLock<Engine> = LazyLock::new(|| {
    let models = Models::load(&default_models_dir(), SessionOptions::default())
        .unwrap_or_else(|e| panic!("cannot load the committed models: {e}"));
    Engine::new(models)
});

struct Shot {
    frame: Rendered,
    truth: Vec<PartTruth>,
}

fn shot(preset: Preset, seed: u64) -> Shot {
    let scene = Scene::generate(SceneConfig::new(preset, seed));
    let frame = render(&scene);
    let truth = ground_truth(&scene, &frame);
    Shot { frame, truth }
}

impl Shot {
    fn view(&self) -> FrameView<'_> {
        FrameView::rgb(self.frame.width, self.frame.height, &self.frame.rgb).expect("frame")
    }

    fn graspable(&self) -> Vec<&PartTruth> {
        self.truth.iter().filter(|t| t.graspable).collect()
    }

    /// The 64×64 gray window centred on a part's grasp point.
    fn crop_at(&self, t: &PartTruth) -> GrayImage {
        let gray = GrayImage::from_rgb8(self.frame.width, self.frame.height, &self.frame.rgb).expect("gray");
        let half = TEMPLATE_SIDE as f64 / 2.0;
        let x = (t.grasp_px[0] - half).round().clamp(0.0, (self.frame.width - TEMPLATE_SIDE) as f64) as usize;
        let y =
            (t.grasp_px[1] - half).round().clamp(0.0, (self.frame.height - TEMPLATE_SIDE) as f64) as usize;
        gray.crop(x, y, TEMPLATE_SIDE, TEMPLATE_SIDE).expect("crop")
    }
}

fn near(bbox: &BBox, point: [f64; 2], tolerance: f32) -> bool {
    let (cx, cy) = bbox.center();
    ((cx - point[0] as f32).powi(2) + (cy - point[1] as f32).powi(2)).sqrt() <= tolerance
}

#[test]
fn a_good_template_finds_the_graspable_nuts_of_an_easy_scene() {
    let shot = shot(Preset::Poses, 3);
    let graspable = shot.graspable();
    assert!(graspable.len() >= 5, "scene should hold several graspable nuts");
    // A good template: CEM on this very frame.
    let update =
        ENGINE.update_template(&shot.view(), &UpdateStrategy::Cem, &UpdateParams::default()).expect("update");
    assert!(update.best_score >= 0.68, "update reached only {}", update.best_score);
    let found = ENGINE
        .match_template(&shot.view(), &TemplateSpec::Latent(update.latent), &MatchParams::default())
        .expect("match");
    let hits =
        graspable.iter().filter(|t| found.detections.iter().any(|d| near(&d.bbox, t.grasp_px, 8.0))).count();
    assert!(
        hits * 10 >= graspable.len() * 8,
        "found {hits} of {} graspable nuts with {} detections",
        graspable.len(),
        found.detections.len()
    );
    let best = found.detections.first().expect("a pick target");
    assert!(
        shot.truth.iter().any(|t| t.class == PartClass::Nut && near(&best.bbox, t.grasp_px, 8.0)),
        "the pick target is not on a nut"
    );
    assert!(found.detections.windows(2).all(|w| w[0].score >= w[1].score), "best first");
    assert!(
        update.template_symmetry > 0.8,
        "a nut's template is point symmetric: {}",
        update.template_symmetry
    );
    assert_eq!(found.template_symmetry, update.template_symmetry, "the same template");
}

#[test]
fn crops_of_graspable_nuts_are_point_symmetric_and_of_steeply_leaning_ones_far_less() {
    // Windows cut on the nuts of six `poses` scenes, whole and away from
    // the frame's edges: a graspable nut (tilt <= 25 degrees) looks the
    // same turned half a turn, a nut leaning at 35 degrees and more
    // shows a flank on one side.
    let (mut graspable, mut leaning) = (Vec::new(), Vec::new());
    for seed in 0..6 {
        let shot = shot(Preset::Poses, seed);
        let gray = GrayImage::from_rgb8(shot.frame.width, shot.frame.height, &shot.frame.rgb).expect("gray");
        for t in shot.truth.iter().filter(|t| t.class == PartClass::Nut && t.visible_fraction > 0.9) {
            let [x, y] = t.grasp_px;
            if !(40.0..600.0).contains(&x) || !(40.0..440.0).contains(&y) {
                continue;
            }
            let window =
                gray.crop((x - 32.0).round() as usize, (y - 32.0).round() as usize, 64, 64).expect("crop");
            let symmetry = engine::matching::template_symmetry(window.view()).expect("64x64");
            if t.graspable {
                graspable.push(symmetry);
            } else if t.tilt_deg >= 35.0 {
                leaning.push(symmetry);
            }
        }
    }
    assert!(
        graspable.len() >= 30 && leaning.len() >= 8,
        "{} graspable, {} leaning",
        graspable.len(),
        leaning.len()
    );
    assert!(graspable.iter().all(|&s| s >= 0.85), "graspable: {graspable:?}");
    leaning.sort_by(f32::total_cmp);
    assert!(leaning[leaning.len() / 2] < 0.7, "leaning: {leaning:?}");
}

#[test]
fn a_stale_template_is_recovered_by_an_update() {
    // The paper's Fig. 11: the template no longer fits (< 0.68); after the update it does (>= 0.68).
    let shot = shot(Preset::Lighting, 5);
    // A template gone stale: the first far corner of the latent space that no longer fits this frame.
    let corners = (0..16u32).map(|bits| {
        let mut z = [0.0f32; 4];
        for (i, v) in z.iter_mut().enumerate() {
            *v = if bits >> i & 1 == 1 { 3.0 } else { -3.0 };
        }
        TemplateSpec::Latent(z)
    });
    let (stale, before) = corners
        .map(|t| {
            let m = ENGINE.match_template(&shot.view(), &t, &MatchParams::default()).expect("match");
            (t, m)
        })
        .find(|(_, m)| m.best_score < 0.68)
        .expect("some far latent should no longer fit the frame");
    assert!(before.detections.is_empty());
    for strategy in [
        UpdateStrategy::Cem,
        UpdateStrategy::CemWarm { previous: stale.clone() },
        UpdateStrategy::Linear(300),
    ] {
        let after =
            ENGINE.update_template(&shot.view(), &strategy, &UpdateParams::default()).expect("update");
        assert!(after.best_score >= 0.68, "{strategy:?} reached only {}", after.best_score);
        assert!(!after.detections.is_empty(), "{strategy:?} found no peak");
        let again = ENGINE
            .match_template(&shot.view(), &TemplateSpec::Latent(after.latent), &MatchParams::default())
            .expect("rematch");
        if !matches!(strategy, UpdateStrategy::Linear(_)) {
            // The latent travels: decoding it again gives the same template and score.
            assert!((again.best_score - after.best_score).abs() < 1e-4);
        }
    }
}

#[test]
fn updates_are_deterministic_for_a_seed() {
    let shot = shot(Preset::Poses, 8);
    let params = UpdateParams { seed: 11, ..UpdateParams::default() };
    let a = ENGINE.update_template(&shot.view(), &UpdateStrategy::Cem, &params).expect("a");
    let b = ENGINE.update_template(&shot.view(), &UpdateStrategy::Cem, &params).expect("b");
    assert_eq!(a.latent, b.latent);
    assert_eq!(a.trace, b.trace);
    let c = ENGINE
        .update_template(&shot.view(), &UpdateStrategy::Cem, &UpdateParams { seed: 12, ..params })
        .expect("c");
    assert_ne!(a.latent, c.latent);
}

#[test]
fn linear_search_cost_grows_with_the_library_draw() {
    let shot = shot(Preset::Poses, 2);
    let small = ENGINE
        .update_template(&shot.view(), &UpdateStrategy::Linear(150), &UpdateParams::default())
        .expect("150");
    let large = ENGINE
        .update_template(&shot.view(), &UpdateStrategy::Linear(600), &UpdateParams::default())
        .expect("600");
    assert_eq!((small.evaluations, large.evaluations), (150, 600));
    // The 600 draw contains the 150 draw, so it can only do as well or better.
    assert!(large.best_score >= small.best_score - 1e-6);
    assert!(small.library_index.is_some_and(|i| i < 150));
    assert!(ENGINE
        .update_template(&shot.view(), &UpdateStrategy::Linear(100_000), &UpdateParams::default())
        .is_err());
}

/// Indices of proposals lying on a part of `class` (IoU >= 0.5 with its visible box).
fn proposals_on(shot: &Shot, outcome: &engine::RefineOutcome, class: PartClass) -> Vec<usize> {
    outcome
        .detections
        .iter()
        .enumerate()
        .filter(|(_, d)| {
            shot.truth.iter().any(|t| {
                t.class == class
                    && t.visible_box.is_some_and(|[x1, y1, x2, y2]| {
                        d.bbox.iou(&BBox::new(x1 as f32, y1 as f32, x2 as f32, y2 as f32)) >= 0.5
                    })
            })
        })
        .map(|(i, _)| i)
        .collect()
}

/// Indices of proposals on graspable nuts.
fn proposals_on_graspable(shot: &Shot, outcome: &engine::RefineOutcome) -> Vec<usize> {
    let graspable = shot.graspable();
    (0..outcome.detections.len())
        .filter(|&i| graspable.iter().any(|t| near(&outcome.detections[i].bbox, t.grasp_px, 10.0)))
        .collect()
}

#[test]
fn refinement_keeps_the_nuts_of_coin_scenes_and_rejects_any_coin_proposal() {
    // Our detector has not been seen to propose a coin at all (40 coin scenes
    // at threshold 0.1), so coin rejection proper is tested with injected
    // proposals below; here any coin YOLO does propose must be rejected.
    let params = RefineParams { strategy: RefineStrategy::CemWarm, ..RefineParams::default() };
    for seed in 0..3 {
        let shot = shot(Preset::Coins, seed);
        let outcome = ENGINE.refine(&shot.view(), &params).expect("refine");
        for i in proposals_on(&shot, &outcome, PartClass::Coin) {
            let coin = &outcome.detections[i];
            assert!(!coin.accepted, "seed {seed}: coin kept with match score {:?}", coin.match_score);
        }
        let nuts = proposals_on_graspable(&shot, &outcome);
        assert!(nuts.len() >= 3, "seed {seed}: YOLO found only {} graspable nuts", nuts.len());
        let kept = nuts.iter().filter(|&&i| outcome.detections[i].accepted).count();
        assert_eq!(kept, nuts.len(), "seed {seed}: a graspable nut was rejected");
    }
}

#[test]
fn refinement_ranks_washers_that_yolo_scores_high_below_every_graspable_nut() {
    // Washers are the look-alike YOLO does fire on (confidence up to ~0.87).
    let params = RefineParams { strategy: RefineStrategy::CemWarm, ..RefineParams::default() };
    let mut confident_washers = 0;
    for seed in 0..3 {
        let shot = shot(Preset::Washers, seed);
        let outcome = ENGINE.refine(&shot.view(), &params).expect("refine");
        let washers = proposals_on(&shot, &outcome, PartClass::Washer);
        let nuts = proposals_on_graspable(&shot, &outcome);
        confident_washers +=
            washers.iter().filter(|&&i| outcome.detections[i].yolo_confidence >= 0.5).count();
        let best_washer =
            washers.iter().map(|&i| outcome.detections[i].score).fold(f32::NEG_INFINITY, f32::max);
        let worst_nut = nuts.iter().map(|&i| outcome.detections[i].score).fold(f32::INFINITY, f32::min);
        assert!(
            best_washer < worst_nut,
            "seed {seed}: a washer scores {best_washer}, a nut only {worst_nut}"
        );
        // A stricter acceptance threshold than the paper's 0.5 drops every washer ...
        let strict = RefineParams { accept_threshold: 0.8, ..params };
        let boxes: Vec<Detection> = outcome
            .detections
            .iter()
            .map(|d| Detection { bbox: d.bbox, score: d.yolo_confidence, class: 0 })
            .collect();
        let strict_outcome = ENGINE.refine_proposals(&shot.view(), &boxes, &strict).expect("strict");
        assert!(
            washers.iter().all(|&i| !strict_outcome.detections[i].accepted),
            "seed {seed}: washer kept at 0.8"
        );
        // ... and keeps every nut that YOLO alone accepts (confidence ≥ 0.5,
        // the paper's threshold). A nut proposed only faintly (YOLO's 0.1
        // floor) may match lower: the 416 × 320 detector proposes one at
        // 0.13 that matches 0.76, still above every washer (asserted above).
        let dropped: Vec<(f32, f32)> = nuts
            .iter()
            .map(|&i| (&outcome.detections[i], &strict_outcome.detections[i]))
            .filter(|(d, s)| d.yolo_confidence >= 0.5 && !s.accepted)
            .map(|(d, s)| (d.yolo_confidence, s.score))
            .collect();
        assert!(
            dropped.is_empty(),
            "seed {seed}: nuts YOLO accepts dropped at 0.8 (confidence, match): {dropped:?}"
        );
    }
    assert!(confident_washers >= 1, "YOLO proposed no washer at >= 0.5 in 3 washer scenes");
}

#[test]
fn an_injected_coin_proposal_is_rejected_and_true_nut_boxes_are_accepted() {
    let shot = shot(Preset::Coins, 1);
    let mut proposals = Vec::new();
    for t in &shot.truth {
        let Some([x1, y1, x2, y2]) = t.visible_box else { continue };
        let bbox = BBox::new(x1 as f32, y1 as f32, x2 as f32, y2 as f32);
        if t.class == PartClass::Coin && t.visible_fraction > 0.9 {
            proposals.push((Detection { bbox, score: 0.9, class: 0 }, false));
        } else if t.graspable {
            proposals.push((Detection { bbox, score: 0.3, class: 0 }, true));
        }
    }
    assert!(proposals.iter().any(|p| !p.1), "the scene should show a whole coin");
    let boxes: Vec<Detection> = proposals.iter().map(|p| p.0).collect();
    for strategy in [RefineStrategy::Cem, RefineStrategy::CemWarm] {
        let params = RefineParams { strategy, ..RefineParams::default() };
        let outcome = ENGINE.refine_proposals(&shot.view(), &boxes, &params).expect("refine");
        assert!(outcome.decoder_calls >= 2, "decoding is batched per CEM step, plus the final means");
        let mut nuts = (0, 0);
        for (d, (_, is_nut)) in outcome.detections.iter().zip(&proposals) {
            if *is_nut {
                nuts.0 += usize::from(d.accepted);
                nuts.1 += 1;
            } else {
                assert!(!d.accepted, "{strategy:?}: coin accepted with {:?}", d.match_score);
            }
        }
        assert!(nuts.0 * 10 >= nuts.1 * 8, "{strategy:?}: accepted {} of {} nuts", nuts.0, nuts.1);
    }
    let none = RefineParams { strategy: RefineStrategy::None, ..RefineParams::default() };
    let yolo_only = ENGINE.refine_proposals(&shot.view(), &boxes, &none).expect("none");
    assert!(yolo_only.detections.iter().zip(&proposals).all(|(d, p)| d.accepted == (p.0.score >= 0.5)));
    assert_eq!(yolo_only.decoder_calls, 0);
}

#[test]
fn ranking_by_match_times_confidence_reorders_the_same_accepted_boxes() {
    let shot = shot(Preset::Poses, 4);
    let run = |ranking| {
        ENGINE
            .refine(&shot.view(), &RefineParams { ranking, seed: 3, ..RefineParams::default() })
            .expect("refine")
    };
    let (by_match, by_product) = (run(Ranking::Match), run(Ranking::MatchTimesConfidence));
    assert_eq!(by_match.detections.len(), by_product.detections.len());
    for (m, p) in by_match.detections.iter().zip(&by_product.detections) {
        assert_eq!((m.bbox, m.match_score, m.accepted), (p.bbox, p.match_score, p.accepted));
        let product = m.match_score.expect("match score") * m.yolo_confidence;
        assert!((p.score - product).abs() < 1e-6, "{} vs {product}", p.score);
    }
    assert!(by_product.accepted().len() >= 3, "a scene with several accepted nuts");
}

#[test]
fn every_refine_result_carries_its_evidence() {
    let shot = shot(Preset::Poses, 4);
    for strategy in
        [RefineStrategy::Cem, RefineStrategy::CemWarm, RefineStrategy::Reconstruction, RefineStrategy::None]
    {
        let outcome = ENGINE
            .refine(&shot.view(), &RefineParams { strategy, ..RefineParams::default() })
            .expect("refine");
        assert!(!outcome.detections.is_empty(), "{strategy:?}: YOLO proposed nothing");
        assert!(outcome.timings.detect > std::time::Duration::ZERO);
        for d in &outcome.detections {
            assert!(d.yolo_confidence >= 0.1);
            match strategy {
                RefineStrategy::None => assert!(d.match_score.is_none() && d.latent.is_none()),
                _ => {
                    let score = d.match_score.expect("match score");
                    assert!((-1.0..=1.0).contains(&score));
                    assert_eq!(d.score, score);
                    assert!(d.latent.is_some());
                }
            }
            assert_eq!(d.accepted, d.score >= 0.5);
            if matches!(strategy, RefineStrategy::Cem | RefineStrategy::CemWarm) {
                assert!(d.iterations >= 1);
            }
        }
        if strategy != RefineStrategy::None {
            assert!(outcome.timings.decode > std::time::Duration::ZERO);
            assert!(outcome.timings.matching > std::time::Duration::ZERO);
        }
    }
}

#[test]
fn each_refined_box_reports_its_own_templates_symmetry_high_on_graspable_nuts() {
    let params = RefineParams { strategy: RefineStrategy::CemWarm, ..RefineParams::default() };
    let mut on_graspable = Vec::new();
    for seed in 0..3 {
        let shot = shot(Preset::Poses, seed);
        let outcome = ENGINE.refine(&shot.view(), &params).expect("refine");
        for d in &outcome.detections {
            let latent = d.latent.expect("a template was searched");
            let template = ENGINE
                .template_pixels(&TemplateSpec::Latent(latent), &mut Default::default())
                .expect("decode");
            let own = engine::matching::template_symmetry(template.view()).expect("64x64");
            let reported = d.template_symmetry.expect("a template was scored");
            assert!((reported - own).abs() < 1e-4, "seed {seed}: reported {reported}, its template's {own}");
        }
        on_graspable.extend(
            proposals_on_graspable(&shot, &outcome)
                .iter()
                .map(|&i| outcome.detections[i].template_symmetry.expect("scored")),
        );
    }
    assert!(on_graspable.len() >= 10, "{on_graspable:?}");
    on_graspable.sort_by(f32::total_cmp);
    assert!(on_graspable[on_graspable.len() / 2] > 0.9, "graspable: {on_graspable:?}");
    let yolo = ENGINE
        .refine(&shot(Preset::Poses, 0).view(), &RefineParams { strategy: RefineStrategy::None, ..params })
        .expect("refine");
    assert!(yolo.detections.iter().all(|d| d.template_symmetry.is_none()));
}

#[test]
fn frame_sizes_from_a_template_to_full_hd_in_gray_or_rgb() {
    let shot = shot(Preset::Poses, 6);
    let t = shot.graspable()[0];
    let crop = shot.crop_at(t);
    let template = TemplateSpec::Pixels(crop.clone());
    // A frame that is exactly the template: a 1x1 score map of 1.
    let luma = crop.to_luma8();
    let tiny = FrameView::gray(TEMPLATE_SIDE, TEMPLATE_SIDE, &luma).expect("tiny");
    let m = ENGINE.match_template(&tiny, &template, &MatchParams::default()).expect("tiny match");
    assert!(m.best_score > 0.99 && m.detections.len() == 1);
    // Gray and RGB copies of a frame give the same answer.
    let gray_pixels =
        GrayImage::from_rgb8(shot.frame.width, shot.frame.height, &shot.frame.rgb).expect("gray").to_luma8();
    let gray = FrameView::gray(shot.frame.width, shot.frame.height, &gray_pixels).expect("gray frame");
    let a = ENGINE.match_template(&gray, &template, &MatchParams::default()).expect("gray");
    let b = ENGINE.match_template(&shot.view(), &template, &MatchParams::default()).expect("rgb");
    assert!((a.best_score - b.best_score).abs() < 0.01);
    // 1920x1080 of the same workspace: three frame pixels per template pixel.
    let big = render(&Scene::generate(SceneConfig {
        width: 1920,
        height: 1080,
        ..SceneConfig::new(Preset::Poses, 6)
    }));
    let big_view = FrameView::rgb(big.width, big.height, &big.rgb).expect("big");
    let scale = 1920.0 / 640.0;
    let hd = ENGINE
        .match_template(&big_view, &template, &MatchParams { scale, ..MatchParams::default() })
        .expect("hd");
    let best = hd.detections.first().expect("found at full HD");
    let expected = [t.grasp_px[0] * 3.0, t.grasp_px[1] * 3.0];
    assert!(near(&best.bbox, expected, 40.0) || hd.detections.iter().any(|d| near(&d.bbox, expected, 24.0)));
    let small = [0u8; 32 * 32];
    assert!(ENGINE
        .match_template(&FrameView::gray(32, 32, &small).expect("32"), &template, &MatchParams::default())
        .is_err());
}

#[test]
fn bad_requests_are_errors_not_panics() {
    let shot = shot(Preset::Poses, 1);
    let view = shot.view();
    let nan = TemplateSpec::Latent([f32::NAN, 0.0, 0.0, 0.0]);
    assert!(ENGINE.match_template(&view, &nan, &MatchParams::default()).is_err());
    assert!(ENGINE.match_template(&view, &TemplateSpec::Library(1 << 30), &MatchParams::default()).is_err());
    let wrong_size = TemplateSpec::Pixels(GrayImage::filled(10, 10, 0.5).expect("img"));
    assert!(ENGINE.match_template(&view, &wrong_size, &MatchParams::default()).is_err());
    let bad_threshold = MatchParams { threshold: f32::NAN, ..MatchParams::default() };
    assert!(ENGINE.match_template(&view, &TemplateSpec::Latent([0.0; 4]), &bad_threshold).is_err());
    let bad_scale = MatchParams { scale: 0.0, ..MatchParams::default() };
    assert!(ENGINE.match_template(&view, &TemplateSpec::Latent([0.0; 4]), &bad_scale).is_err());
    let bad_refine = RefineParams { proposal_threshold: 2.0, ..RefineParams::default() };
    assert!(ENGINE.refine(&view, &bad_refine).is_err());
    let nan_box = [Detection { bbox: BBox::new(f32::NAN, 0.0, 10.0, 10.0), score: 0.5, class: 0 }];
    assert!(ENGINE.refine_proposals(&view, &nan_box, &RefineParams::default()).is_err());
    let zero_k = UpdateParams {
        cem: kernels::cem::CemParams { samples: 0, ..Default::default() },
        ..UpdateParams::default()
    };
    assert!(ENGINE.update_template(&view, &UpdateStrategy::Cem, &zero_k).is_err());
}

#[test]
fn windows_at_template_scale_fit_the_vae_better_than_resized_boxes() {
    // The VAE learned fixed-scale grasp-centred crops (a nut is ~44 of 64
    // pixels); resizing the box to 64x64 (the paper's rule) magnifies the nut
    // and the templates no longer fit it. The median over the proposals
    // near graspable nuts: a few score low under either crop (with the
    // round-3 detector, 2 of 13 here at 0.28 and 0.44, 0.12 and 0.36 boxed).
    let shot = shot(Preset::Poses, 4);
    let median_nut_score = |crop: CropMode| {
        let params =
            RefineParams { strategy: RefineStrategy::Reconstruction, crop, ..RefineParams::default() };
        let outcome = ENGINE.refine(&shot.view(), &params).expect("refine");
        let nuts = proposals_on_graspable(&shot, &outcome);
        assert!(!nuts.is_empty());
        let mut scores: Vec<f32> = nuts.iter().filter_map(|&i| outcome.detections[i].match_score).collect();
        scores.sort_by(f32::total_cmp);
        scores[scores.len() / 2]
    };
    let (template_scale, boxed) =
        (median_nut_score(CropMode::TemplateScale), median_nut_score(CropMode::Box));
    assert!(template_scale > 0.9, "template-scale windows score {template_scale} (boxes {boxed})");
    assert!(template_scale > boxed + 0.2, "template scale {template_scale} vs resized boxes {boxed}");
}

#[test]
fn a_passed_deadline_answers_with_the_best_so_far_flagged_partial() {
    let shot = shot(Preset::Poses, 4);
    let past = Some(std::time::Instant::now());
    let params = RefineParams { strategy: RefineStrategy::Cem, deadline: past, ..RefineParams::default() };
    let cut = ENGINE.refine(&shot.view(), &params).expect("refine");
    assert!(cut.partial);
    assert!(cut.detections.iter().all(|d| d.iterations == 0 && d.match_score.is_some()));
    let full = ENGINE.refine(&shot.view(), &RefineParams { deadline: None, ..params }).expect("refine");
    assert!(!full.partial && full.detections.iter().all(|d| d.iterations >= 1));
    let update = ENGINE
        .update_template(
            &shot.view(),
            &UpdateStrategy::Cem,
            &UpdateParams { deadline: past, ..UpdateParams::default() },
        )
        .expect("update");
    assert!(update.partial && update.iterations == 0 && update.stop.is_none());
}

#[test]
fn a_part_over_the_grasp_point_lowers_the_seal_score_more_than_the_match_score() {
    let shot = shot(Preset::Poses, 3);
    let nut = shot.graspable()[0];
    let template = TemplateSpec::Pixels(shot.crop_at(nut));
    let clean = ENGINE.match_template(&shot.view(), &template, &MatchParams::default()).expect("match");
    let at = |outcome: &engine::MatchOutcome| {
        *outcome.detections.iter().find(|d| near(&d.bbox, nut.grasp_px, 3.0)).expect("the nut is found")
    };
    let before = at(&clean);
    assert!(before.score > 0.99 && before.seal_score > 0.99, "{before:?}");
    // A bright bar, as another part's edge, across one side of the grasp point.
    let mut rgb = shot.frame.rgb.clone();
    let (gx, gy) = (nut.grasp_px[0].round() as usize, nut.grasp_px[1].round() as usize);
    for y in gy - 2..gy + 6 {
        for x in gx - 12..gx + 12 {
            let i = 3 * (y * shot.frame.width + x);
            rgb[i..i + 3].copy_from_slice(&[235, 235, 235]);
        }
    }
    let covered = FrameView::rgb(shot.frame.width, shot.frame.height, &rgb).expect("frame");
    let low = MatchParams { threshold: 0.3, ..MatchParams::default() };
    let after = ENGINE.match_template(&covered, &template, &low).expect("match");
    let after = at(&after);
    assert!(after.score >= 0.68, "the whole window still matches: {after:?}");
    assert!(after.seal_score < 0.9, "the seal disk does not: {after:?}");
    assert!(before.score - after.score < before.seal_score - after.seal_score, "{before:?} → {after:?}");
    // The hybrid reports the same check for a refined box.
    let [x1, y1, x2, y2] = nut.visible_box.expect("a graspable nut is visible");
    let proposal =
        [Detection { bbox: BBox::new(x1 as f32, y1 as f32, x2 as f32, y2 as f32), score: 0.9, class: 0 }];
    let params = RefineParams { strategy: RefineStrategy::CemWarm, ..RefineParams::default() };
    let refined = |frame: &FrameView<'_>| {
        ENGINE.refine_proposals(frame, &proposal, &params).expect("refine").detections[0].clone()
    };
    let (clean, covered) = (refined(&shot.view()), refined(&covered));
    let seal = |d: &engine::RefinedDetection| d.seal_score.expect("a template was scored");
    assert!(seal(&clean) > 0.95, "{clean:?}");
    let [px, py] = clean.grasp_point.expect("a template was aligned");
    let off = (f64::from(px) - nut.grasp_px[0]).hypot(f64::from(py) - nut.grasp_px[1]);
    assert!(off <= 2.0, "grasp point {off:.1} px from the truth: {clean:?}");
    assert!(covered.accepted && seal(&covered) < 0.9, "{covered:?}");
    let none = RefineParams { strategy: RefineStrategy::None, ..params };
    let yolo = ENGINE.refine_proposals(&shot.view(), &proposal, &none).expect("none");
    assert_eq!(yolo.detections[0].seal_score, None, "YOLO alone scores no template");
}

#[test]
fn template_peaks_add_boxes_only_where_yolo_proposed_none_and_only_sealed_ones_are_kept() {
    let plain = RefineParams { strategy: RefineStrategy::CemWarm, ..RefineParams::default() };
    let with_peaks = RefineParams { peak_proposals: Some(engine::PeakProposals::default()), ..plain };
    let mut added = 0;
    for seed in 0..2 {
        let shot = shot(Preset::Overlap, seed);
        let base = ENGINE.refine(&shot.view(), &plain).expect("refine");
        let more = ENGINE.refine(&shot.view(), &with_peaks).expect("refine with peaks");
        // YOLO's boxes come first and are scored as before.
        assert!(more.detections.len() >= base.detections.len());
        for (a, b) in base.detections.iter().zip(&more.detections) {
            assert_eq!((a.bbox, a.source), (b.bbox, b.source));
        }
        for peak in &more.detections[base.detections.len()..] {
            assert_eq!(peak.source, engine::ProposalSource::TemplatePeak);
            let (cx, cy) = peak.bbox.center();
            let inside = |d: &engine::RefinedDetection| {
                d.bbox.x1 <= cx && cx <= d.bbox.x2 && d.bbox.y1 <= cy && cy <= d.bbox.y2
            };
            assert!(!base.detections.iter().any(inside), "seed {seed}: a peak inside a YOLO proposal");
            if peak.accepted {
                let floor = engine::PeakProposals::default().min_seal;
                assert!(peak.seal_score.is_some_and(|s| s >= floor) && peak.score >= 0.5);
            }
            added += 1;
        }
        let unsealable = RefineParams {
            peak_proposals: Some(engine::PeakProposals { min_seal: 1.01, ..Default::default() }),
            ..plain
        };
        let none = ENGINE.refine(&shot.view(), &unsealable).expect("refine");
        assert!(none.detections[base.detections.len()..].iter().all(|d| !d.accepted));
    }
    assert!(added > 0, "overlap piles leave nuts YOLO did not propose");
}

#[test]
fn a_nut_cut_by_the_frames_edge_is_found_only_when_windows_may_reach_past_it() {
    let shot = shot(Preset::Poses, 3);
    let nut = shot
        .graspable()
        .into_iter()
        .find(|t| t.grasp_px[0] > 80.0 && t.grasp_px[1] > 80.0 && t.grasp_px[1] < 400.0)
        .expect("a graspable nut away from the edges");
    let template = TemplateSpec::Pixels(shot.crop_at(nut));
    // The frame cut 16 pixels left of the nut's grasp point: its window
    // would reach 16 pixels past the left edge.
    let gray = GrayImage::from_rgb8(shot.frame.width, shot.frame.height, &shot.frame.rgb).expect("gray");
    let left = nut.grasp_px[0].round() as usize - 16;
    let cut = gray.crop(left, 0, shot.frame.width - left, shot.frame.height).expect("cut").to_luma8();
    let view = FrameView::gray(shot.frame.width - left, shot.frame.height, &cut).expect("cut frame");
    let at = [nut.grasp_px[0] - left as f64, nut.grasp_px[1]];
    let inside = ENGINE.match_template(&view, &template, &MatchParams::default()).expect("match");
    assert!(!inside.detections.iter().any(|d| near(&d.bbox, at, 6.0)), "{:?}", inside.detections);
    let past = MatchParams { past_edge_px: 24, ..MatchParams::default() };
    let reaching = ENGINE.match_template(&view, &template, &past).expect("match past the edge");
    let found = reaching.detections.iter().find(|d| near(&d.bbox, at, 3.0)).expect("the cut nut is found");
    assert!(found.score > 0.8 && found.seal_score > 0.9, "{found:?}");
    // Peaks wholly inside score as before.
    assert!(reaching.best_score >= inside.best_score);
    // A template search's peaks are given in frame pixels too: every
    // centre lies in the frame, none further than 24 pixels past its edge.
    let update = UpdateParams { past_edge_px: 24, ..UpdateParams::default() };
    let searched = ENGINE.update_template(&view, &UpdateStrategy::Cem, &update).expect("update");
    let (w, h) = ((shot.frame.width - left) as f32, shot.frame.height as f32);
    assert!(!searched.detections.is_empty());
    for d in &searched.detections {
        let (cx, cy) = d.center();
        assert!((8.0..=w - 8.0).contains(&cx) && (8.0..=h - 8.0).contains(&cy), "{d:?}");
        assert!(d.bbox.x1 >= -24.0 && d.bbox.y1 >= -24.0 && d.bbox.x2 <= w + 24.0 && d.bbox.y2 <= h + 24.0);
    }
    let too_far = MatchParams { past_edge_px: 33, ..MatchParams::default() };
    let refused = ENGINE.match_template(&view, &template, &too_far).expect_err("33 is over half a template");
    assert!(refused.to_string().contains("past_edge_px"), "{refused}");
}
