//! `latentpick demo`: the paper's template update (§3.5) and full-frame
//! matching (§4.1) on a synthetic bin, with the analytic generator in place
//! of the VAE decoder. Prints the CEM trace, the detections and their AP.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use kernels::ap::{average_precision, ImageResult};
use kernels::boxes::BBox;
use kernels::cem::{Cem, CemParams, Samples};
use kernels::image::{GrayImage, TemplateBatch};
use kernels::peaks::{find_peaks, PeakParams};
use kernels::zncc::MatchContext;
use kernels::KernelError;
use rand::SeedableRng;

use crate::synthetic::{render_scene, render_template, TEMPLATE};

/// Arguments of `latentpick demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Seed of the scene and of the search.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Frame width.
    #[arg(long, default_value_t = 640)]
    width: usize,
    /// Frame height.
    #[arg(long, default_value_t = 480)]
    height: usize,
    /// Parts in the bin.
    #[arg(long, default_value_t = 12)]
    parts: usize,
    /// Match threshold (the paper's 0.68).
    #[arg(long, default_value_t = 0.68)]
    threshold: f32,
    /// Write frame.png and template.png into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

impl Default for DemoArgs {
    fn default() -> Self {
        Self { seed: 7, width: 640, height: 480, parts: 12, threshold: 0.68, out: None }
    }
}

/// Renders one template per sample and returns each one's best ZNCC over the frame.
fn score_samples(ctx: &MatchContext, samples: Samples<'_>) -> Result<Vec<f64>, KernelError> {
    let mut pixels = vec![0.0f32; samples.len() * TEMPLATE * TEMPLATE];
    for (z, out) in samples.iter().zip(pixels.chunks_exact_mut(TEMPLATE * TEMPLATE)) {
        render_template(z, out);
    }
    let batch = TemplateBatch::new(TEMPLATE, TEMPLATE, &pixels)?;
    Ok(ctx.best_batch(&batch.views())?.iter().map(|b| f64::from(b.score)).collect())
}

/// Runs the demo.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    // A part needs its 64x64 window plus a margin to be placed.
    anyhow::ensure!(args.width >= 72 && args.height >= 72, "the frame must be at least 72x72 so a part fits");
    anyhow::ensure!(args.parts >= 1, "--parts must be at least 1");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    // The parts in this bin look like latent (0.8, -0.6, 0.5, 0.9); the
    // search starts from N(0, I) and does not know that.
    let scene = render_scene(&mut rng, args.width, args.height, args.parts, &[0.8, -0.6, 0.5, 0.9]);
    println!("latentpick demo: the kernels on a synthetic bin (seed {})", args.seed);
    println!(
        "frame {}x{}, {} parts, 64x64 templates from an analytic 4-D generator (stand-in for the VAE decoder)",
        args.width,
        args.height,
        scene.centres.len()
    );

    let started = Instant::now();
    let ctx = MatchContext::new(scene.frame.view(), TEMPLATE, TEMPLATE)?;
    let context_time = started.elapsed();
    let cem = Cem::new(CemParams::default()).context("paper parameters")?;
    let search_started = Instant::now();
    let outcome = cem.run(None, &mut rng, |s| score_samples(&ctx, s))?;
    let search_time = search_started.elapsed();
    println!(
        "\ntemplate update (CEM, K=150, elite 30%, stop at det(S) < 0.2 det(S0)): {} iterations ({:?}), {} templates scored in {:.0} ms (+{:.0} ms frame context)",
        outcome.iterations,
        outcome.stop,
        outcome.evaluations,
        search_time.as_secs_f64() * 1e3,
        context_time.as_secs_f64() * 1e3
    );
    for r in &outcome.trace {
        println!(
            "  iteration {}: best {:.3}, mean elite {:.3}, det(S) {:.4}, mean [{}]",
            r.iteration,
            r.best_score,
            r.mean_elite_score,
            r.det,
            r.mean.iter().map(|v| format!("{v:+.2}")).collect::<Vec<_>>().join(", ")
        );
    }

    let mut template = vec![0.0f32; TEMPLATE * TEMPLATE];
    render_template(&outcome.mean, &mut template);
    let template = GrayImage::new(TEMPLATE, TEMPLATE, template)?;
    let map = ctx.score_map(template.view())?;
    let peaks = find_peaks(
        &map,
        &PeakParams { threshold: args.threshold, ..PeakParams::for_template(TEMPLATE, TEMPLATE) },
    );
    let best = map.best();
    println!(
        "\nfinal template (decoded from the mean): best score {:.3} at ({}, {})",
        best.score, best.x, best.y
    );

    let truth: Vec<BBox> = scene
        .centres
        .iter()
        .map(|&(x, y)| BBox::from_center(x, y, TEMPLATE as f32, TEMPLATE as f32))
        .collect();
    let detections: Vec<(BBox, f32)> = peaks.iter().map(|p| (p.bbox(TEMPLATE, TEMPLATE), p.score)).collect();
    let curve = average_precision(&[ImageResult { detections, ground_truth: truth }], 0.5)
        .context("no part could be placed in the frame, so AP is undefined")?;
    println!(
        "matching (threshold {}): {} detections, {} of {} parts found, AP@0.5 = {:.3}",
        args.threshold,
        peaks.len(),
        curve.true_positives,
        curve.ground_truth,
        curve.ap
    );
    if let Some(pick) = peaks.first() {
        let (cx, cy) = pick.center(TEMPLATE, TEMPLATE);
        println!("pick target (best peak): centre ({cx:.1}, {cy:.1}) px, score {:.3}", pick.score);
    }

    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        crate::imageio::save_gray(&scene.frame, &dir.join("frame.png"))?;
        crate::imageio::save_gray(&template, &dir.join("template.png"))?;
        println!("wrote frame.png and template.png to {}", dir.display());
    }
    Ok(())
}
