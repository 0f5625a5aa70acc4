//! Engine benchmarks on the default 640×480 simulator frame (`poses`, seed 0).
//!
//! `cargo bench -p engine --bench engine` — first prints a report of what
//! each procedure does on that frame (CEM iterations, scores, proposals,
//! where the time goes), then divan's timings. Threads: rayon and ONNX
//! Runtime both use every core unless `RAYON_NUM_THREADS` says otherwise.

use std::sync::LazyLock;
use std::time::Duration;

use engine::{Engine, FrameView, RefineParams, RefineStrategy, TemplateSpec, UpdateParams, UpdateStrategy};
use sim::render::{render, Rendered};
use sim::scene::{Preset, Scene, SceneConfig};
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

static ENGINE: LazyLock<Engine> = LazyLock::new(|| {
    let models =
        Models::load(&default_models_dir(), SessionOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    Engine::new(models)
});

static FRAME: LazyLock<Rendered> =
    LazyLock::new(|| render(&Scene::generate(SceneConfig::new(Preset::Poses, 0))));

/// A fuller bin (40 nuts) of the same preset, for about 25 proposals.
static DENSE: LazyLock<Rendered> = LazyLock::new(|| {
    render(&Scene::generate(SceneConfig { nuts: 40, ..SceneConfig::new(Preset::Poses, 0) }))
});

fn view() -> FrameView<'static> {
    FrameView::rgb(FRAME.width, FRAME.height, &FRAME.rgb).unwrap_or_else(|e| panic!("{e}"))
}

fn dense_view() -> FrameView<'static> {
    FrameView::rgb(DENSE.width, DENSE.height, &DENSE.rgb).unwrap_or_else(|e| panic!("{e}"))
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The template a cell would hold before an update: the cold search's answer on another scene.
fn previous_template() -> TemplateSpec {
    let other = render(&Scene::generate(SceneConfig::new(Preset::Poses, 1)));
    let view = FrameView::rgb(other.width, other.height, &other.rgb).unwrap_or_else(|e| panic!("{e}"));
    let update = ENGINE.update_template(&view, &UpdateStrategy::Cem, &UpdateParams::default());
    TemplateSpec::Latent(update.unwrap_or_else(|e| panic!("{e}")).latent)
}

static PREVIOUS: LazyLock<TemplateSpec> = LazyLock::new(previous_template);

fn report() {
    println!("frame: poses seed 0, {}x{}; threads: {}", FRAME.width, FRAME.height, rayon_threads());
    let strategies = [
        ("cem (paper)", UpdateStrategy::Cem),
        ("cem warm", UpdateStrategy::CemWarm { previous: PREVIOUS.clone() }),
        ("linear 150", UpdateStrategy::Linear(150)),
        ("linear 1500", UpdateStrategy::Linear(1500)),
    ];
    for (name, strategy) in strategies {
        for seed in 0..3 {
            let params = UpdateParams { seed, ..UpdateParams::default() };
            let u = ENGINE.update_template(&view(), &strategy, &params).unwrap_or_else(|e| panic!("{e}"));
            let t = u.timings;
            println!(
                "update {name:12} seed {seed}: {} iterations, {} templates, best {:.3}, {} peaks >= 0.68; \
                 total {:.0} ms = decode {:.0} + match {:.0} + encode {:.0}",
                u.iterations,
                u.evaluations,
                u.best_score,
                u.detections.len(),
                ms(t.total),
                ms(t.decode),
                ms(t.matching),
                ms(t.encode),
            );
        }
    }
    let frames = [("25 nuts", view()), ("40 nuts", dense_view())];
    let strategies =
        [RefineStrategy::Cem, RefineStrategy::CemWarm, RefineStrategy::Reconstruction, RefineStrategy::None];
    for ((frame_name, frame), strategy) in frames.iter().flat_map(|f| strategies.iter().map(move |s| (f, *s)))
    {
        let params = RefineParams { strategy, ..RefineParams::default() };
        let r = ENGINE.refine(frame, &params).unwrap_or_else(|e| panic!("{e}"));
        let n = r.detections.len();
        let iterations: usize = r.detections.iter().map(|d| d.iterations).sum();
        let scores: Vec<f32> = r.detections.iter().filter_map(|d| d.match_score).collect();
        let mean_score = scores.iter().sum::<f32>() / scores.len().max(1) as f32;
        let t = r.timings;
        println!(
            "refine {frame_name}, {strategy:?}: {n} proposals, {} accepted, mean {:.2} iterations, mean match score {mean_score:.3}, \
             {} decoder calls; total {:.0} ms = detect {:.0} + decode {:.0} + match {:.0} + encode {:.0}; \
             {:.1} ms per proposal after detection",
            r.accepted().len(), iterations as f64 / n.max(1) as f64, r.decoder_calls,
            ms(t.total), ms(t.detect), ms(t.decode), ms(t.matching), ms(t.encode),
            (ms(t.total) - ms(t.detect)) / n.max(1) as f64,
        );
    }
}

fn rayon_threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from))
}

fn main() {
    report();
    divan::main();
}

#[divan::bench(sample_count = 10)]
fn update_cem_paper(bencher: divan::Bencher) {
    bencher.bench(|| {
        ENGINE
            .update_template(&view(), &UpdateStrategy::Cem, &UpdateParams::default())
            .map(|u| u.best_score)
            .ok()
    });
}

#[divan::bench(sample_count = 10)]
fn update_cem_warm(bencher: divan::Bencher) {
    let strategy = UpdateStrategy::CemWarm { previous: PREVIOUS.clone() };
    bencher.bench(|| {
        ENGINE.update_template(&view(), &strategy, &UpdateParams::default()).map(|u| u.best_score).ok()
    });
}

#[divan::bench(args = [150, 300, 600, 1500], sample_count = 5)]
fn update_linear(bencher: divan::Bencher, n: usize) {
    bencher.bench(|| {
        ENGINE
            .update_template(&view(), &UpdateStrategy::Linear(n), &UpdateParams::default())
            .map(|u| u.best_score)
            .ok()
    });
}

fn one_proposal() -> Vec<kernels::boxes::Detection> {
    let all =
        ENGINE.refine(&view(), &RefineParams { strategy: RefineStrategy::None, ..RefineParams::default() });
    let all = all.unwrap_or_else(|e| panic!("{e}"));
    let best = all.detections.first().unwrap_or_else(|| panic!("no proposal on the bench frame"));
    vec![kernels::boxes::Detection { bbox: best.bbox, score: best.yolo_confidence, class: 0 }]
}

#[divan::bench(args = ["cem", "cem_warm", "reconstruction"], sample_count = 10)]
fn refine_one_proposal(bencher: divan::Bencher, strategy: &str) {
    let strategy = match strategy {
        "cem" => RefineStrategy::Cem,
        "cem_warm" => RefineStrategy::CemWarm,
        _ => RefineStrategy::Reconstruction,
    };
    let boxes = one_proposal();
    let params = RefineParams { strategy, ..RefineParams::default() };
    bencher.bench(|| ENGINE.refine_proposals(&view(), &boxes, &params).map(|r| r.detections.len()).ok());
}

#[divan::bench(args = ["cem", "cem_warm", "reconstruction", "none"], sample_count = 3)]
fn refine_frame(bencher: divan::Bencher, strategy: &str) {
    let strategy = match strategy {
        "cem" => RefineStrategy::Cem,
        "cem_warm" => RefineStrategy::CemWarm,
        "reconstruction" => RefineStrategy::Reconstruction,
        _ => RefineStrategy::None,
    };
    let params = RefineParams { strategy, ..RefineParams::default() };
    bencher.bench(|| ENGINE.refine(&view(), &params).map(|r| r.detections.len()).ok());
}

#[divan::bench(args = ["cem", "cem_warm"], sample_count = 3)]
fn refine_frame_40_nuts(bencher: divan::Bencher, strategy: &str) {
    let strategy = if strategy == "cem" { RefineStrategy::Cem } else { RefineStrategy::CemWarm };
    let params = RefineParams { strategy, ..RefineParams::default() };
    bencher.bench(|| ENGINE.refine(&dense_view(), &params).map(|r| r.detections.len()).ok());
}
