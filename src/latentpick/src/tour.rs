//! `latentpick tour`: the paper's procedures with the shipped models on one
//! simulated bin. Template update by CEM (§3.5), full-frame matching (§4.1),
//! and hybrid YOLO refinement (§4.2) against YOLO alone, scored against the
//! simulator's ground truth.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use engine::{
    Engine, FrameView, MatchParams, RefineParams, RefineStrategy, TemplateSpec, UpdateParams, UpdateStrategy,
};
use kernels::ap::{average_precision, ImageResult};
use kernels::boxes::BBox;
use sim::parts::PartClass;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::ground_truth;
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

/// Arguments of `latentpick tour`.
#[derive(Debug, Args)]
pub struct TourArgs {
    /// Scene condition: poses, overlap, lighting, coins, washers or stacked.
    #[arg(long, default_value = "coins", value_parser = crate::simulate::parse_preset)]
    preset: Preset,
    /// Seed of the scene and of the searches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Folder holding manifest.json and the model files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Write frame.png and template.png into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

impl Default for TourArgs {
    fn default() -> Self {
        Self { preset: Preset::Coins, seed: 0, models: None, out: None }
    }
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Runs the demo.
pub fn run(args: &TourArgs) -> anyhow::Result<()> {
    let dir = args.models.clone().unwrap_or_else(default_models_dir);
    let started = Instant::now();
    let models = Models::load(&dir, SessionOptions::default()).context("loading the models")?;
    let engine = Engine::new(models);
    println!("latentpick tour: {} scene, seed {}", args.preset.name(), args.seed);
    println!("models from {} loaded in {:.0} ms", dir.display(), ms(started.elapsed()));

    let scene = Scene::generate(SceneConfig::new(args.preset, args.seed));
    let rendered = render(&scene);
    let truth = ground_truth(&scene, &rendered);
    let frame = FrameView::rgb(rendered.width, rendered.height, &rendered.rgb)?;
    let graspable: Vec<_> = truth.iter().filter(|t| t.graspable).collect();
    let distractors = truth.iter().filter(|t| t.class != PartClass::Nut).count();
    println!(
        "frame {}x{}: {} parts, {} graspable nuts, {} distractors",
        rendered.width,
        rendered.height,
        truth.len(),
        graspable.len(),
        distractors
    );

    let params = UpdateParams { seed: args.seed, ..UpdateParams::default() };
    let update = engine.update_template(&frame, &UpdateStrategy::Cem, &params)?;
    println!(
        "\ntemplate update (CEM, K = 150, paper's det-ratio rule): {} iterations, {} templates, best ZNCC {:.3}, {:.0} ms \
         (decode {:.0}, match {:.0})",
        update.iterations,
        update.evaluations,
        update.best_score,
        ms(update.timings.total),
        ms(update.timings.decode),
        ms(update.timings.matching)
    );
    for r in &update.trace {
        println!(
            "  step {}: best {:.3}, elite mean {:.3}, det(Σ) {:.2e}",
            r.iteration, r.best_score, r.mean_elite_score, r.det
        );
    }
    let z = update.latent;
    println!("  latent z = [{:.3}, {:.3}, {:.3}, {:.3}]", z[0], z[1], z[2], z[3]);

    let found =
        engine.match_template(&frame, &TemplateSpec::Latent(update.latent), &MatchParams::default())?;
    let on_target = |b: &BBox| {
        let (cx, cy) = b.center();
        graspable.iter().any(|t| {
            ((t.grasp_px[0] as f32 - cx).powi(2) + (t.grasp_px[1] as f32 - cy).powi(2)).sqrt() <= 8.0
        })
    };
    let hits = found.detections.iter().filter(|d| on_target(&d.bbox)).count();
    println!(
        "\nfull-frame matching (threshold 0.68): {} peaks, {hits} within 8 px of a graspable nut's grasp point",
        found.detections.len()
    );
    if let Some(best) = found.detections.first() {
        let (x, y) = best.center();
        let verdict = if on_target(&best.bbox) { "a graspable nut" } else { "not a graspable nut" };
        println!("  pick target: ({x:.0}, {y:.0}), score {:.3}: {verdict}", best.score);
    }

    let truth_boxes: Vec<BBox> = graspable
        .iter()
        .filter_map(|t| t.visible_box)
        .map(|[x1, y1, x2, y2]| BBox::new(x1 as f32, y1 as f32, x2 as f32, y2 as f32))
        .collect();
    println!("\nhybrid refinement of YOLO proposals (threshold 0.1, accept at 0.5), AP at IoU 0.5 on graspable nuts:");
    for strategy in
        [RefineStrategy::None, RefineStrategy::Reconstruction, RefineStrategy::CemWarm, RefineStrategy::Cem]
    {
        let params = RefineParams { strategy, seed: args.seed, ..RefineParams::default() };
        let outcome = engine.refine(&frame, &params)?;
        let kept: Vec<(BBox, f32)> = outcome.accepted().iter().map(|d| (d.bbox, d.score)).collect();
        let image = ImageResult { detections: kept.clone(), ground_truth: truth_boxes.clone() };
        let ap = average_precision(&[image], 0.5).map_or(f64::NAN, |c| c.ap);
        println!(
            "  {:15} AP {ap:.3}: {} proposals, {} accepted, {:.0} ms (detect {:.0}, decode {:.0}, match {:.0}, encode {:.0})",
            format!("{strategy:?}"),
            outcome.detections.len(),
            kept.len(),
            ms(outcome.timings.total),
            ms(outcome.timings.detect),
            ms(outcome.timings.decode),
            ms(outcome.timings.matching),
            ms(outcome.timings.encode)
        );
    }

    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        let (w, h) = (rendered.width as u32, rendered.height as u32);
        image::RgbImage::from_raw(w, h, rendered.rgb.clone())
            .context("frame size")?
            .save(out.join("frame.png"))?;
        crate::imageio::save_gray(&update.template, &out.join("template.png"))?;
        println!("\nwrote frame.png and template.png to {}", out.display());
    }
    Ok(())
}
