//! `latentpick eval search`: one CEM search on one frame, step by step
//! (Figs. 9–10).
//!
//! The search starts where the paper's does (μ₀ = 0, Σ₀ = I, K = 150).
//! With the paper's rule (stop when det Σ < 0.2 · det Σ₀) it stops after a
//! step or two on our frames, which makes a short trajectory; so the same
//! search (same seed, hence the same first steps) also runs on to a tighter
//! rule, `--det-ratio`, and the figures show all of it with the paper's stop
//! marked. Each step's template is the one decoded from the sampling
//! distribution's mean, scored by its best ZNCC over the frame, as the
//! paper's Fig. 10 shows it.

use anyhow::Context;
use clap::Args;
use engine::update::to_latent;
use engine::{Engine, FrameView, UpdateOutcome, UpdateParams, UpdateStrategy};
use kernels::cem::{CemParams, Gaussian};
use kernels::image::GrayImage;
use kernels::zncc::MatchContext;
use serde_json::json;
use sim::scene::Preset;
use vision::{Latent, LATENT_DIM, TEMPLATE_SIDE};

use super::plots::{self, Step, Tile};
use super::{command_line, eval_scene, load_engine, write, CommonArgs};

/// `latentpick eval search` flags.
#[derive(Debug, Clone, Args)]
pub struct SearchArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Scene condition of the frame (the scene is `--seed`'s).
    #[arg(long, default_value = "lighting", value_parser = crate::simulate::parse_preset)]
    pub condition: Preset,
    /// The continued search stops when det Σ < this · det Σ₀ (the paper's rule is 0.2).
    #[arg(long, default_value_t = 1e-4)]
    pub det_ratio: f64,
    /// At most this many steps in the continued search.
    #[arg(long, default_value_t = 25)]
    pub max_iterations: usize,
}

/// One step of the search as the figures show it.
#[derive(Debug, Clone)]
pub struct SearchStep {
    /// 0 for the start, then the step number.
    pub step: usize,
    /// The sampling distribution after the step (before it, for the start).
    pub distribution: Step,
    /// `det Σ / det Σ₀`.
    pub det_ratio: f64,
    /// Best and mean elite score among the step's samples (none at the start).
    pub sample_scores: Option<(f64, f64)>,
    /// The template decoded from the mean.
    pub template: GrayImage,
    /// Its best ZNCC over the frame.
    pub score: f32,
    /// Top-left corner of that best match.
    pub at: (usize, usize),
}

/// A step before its template is decoded: distribution, det ratio, sample scores.
type Stage = (Step, f64, Option<(f64, f64)>);

/// A whole search: the steps, and how many of them the paper's rule takes.
#[derive(Debug)]
pub struct SearchRun {
    /// The start and every step.
    pub steps: Vec<SearchStep>,
    /// Steps the paper's rule (det ratio 0.2) takes before it stops.
    pub paper_iterations: usize,
    /// The paper-rule search's final mean (also step `paper_iterations`'s mean).
    pub paper_latent: Latent,
    /// The frame's 64×64 window where the last step's template fits best.
    pub window: GrayImage,
}

/// Runs CEM on `frame` twice from the same seed, with the paper's stop rule
/// and with `cem` (a tighter one), and decodes and scores the continued
/// search's mean at every step.
pub fn search_steps(
    engine: &Engine,
    frame: &FrameView<'_>,
    cem: CemParams,
    seed: u64,
) -> anyhow::Result<SearchRun> {
    let paper = engine.update_template(
        frame,
        &UpdateStrategy::Cem,
        &UpdateParams { seed, ..UpdateParams::default() },
    )?;
    let long: UpdateOutcome = engine.update_template(
        frame,
        &UpdateStrategy::Cem,
        &UpdateParams { cem, seed, ..UpdateParams::default() },
    )?;
    let start = Gaussian::standard(LATENT_DIM)?;
    let start = Step { mean: start.mean().to_vec(), covariance: start.covariance().to_vec() };
    let distributions: Vec<Stage> = std::iter::once((start, 1.0, None))
        .chain(long.trace.iter().map(|r| {
            let step = Step { mean: r.mean.clone(), covariance: r.covariance.clone() };
            (step, r.det, Some((r.best_score, r.mean_elite_score)))
        }))
        .collect();
    let latents: Vec<Latent> = distributions.iter().map(|(s, ..)| to_latent(&s.mean)).collect();
    let decoded = engine.models().decoder.decode(&latents)?;
    let batch = decoded.batch()?;
    let gray = engine::frame::to_gray(frame)?;
    let context = MatchContext::new(gray.view(), TEMPLATE_SIDE, TEMPLATE_SIDE)?;
    let best = context.best_batch(&batch.views())?;
    let steps: Vec<SearchStep> = distributions
        .into_iter()
        .zip(batch.views())
        .zip(best)
        .enumerate()
        .map(|(step, (((distribution, det_ratio, sample_scores), view), best))| {
            Ok(SearchStep {
                step,
                distribution,
                det_ratio,
                sample_scores,
                template: GrayImage::new(TEMPLATE_SIDE, TEMPLATE_SIDE, view.pixels().to_vec())?,
                score: best.score,
                at: (best.x, best.y),
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let last = steps.last().context("the search has no steps")?;
    let window = gray.crop(last.at.0, last.at.1, TEMPLATE_SIDE, TEMPLATE_SIDE)?;
    Ok(SearchRun { steps, paper_iterations: paper.iterations, paper_latent: paper.latent, window })
}

/// Runs the search and writes its table, JSON and the two figures.
pub fn run(args: &SearchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.det_ratio > 0.0 && args.det_ratio < 1.0,
        "--det-ratio {} must lie in (0, 1)",
        args.det_ratio
    );
    anyhow::ensure!(args.max_iterations >= 1, "--max-iterations must be at least 1");
    let engine = load_engine(&args.common)?;
    let seed = args.common.seed;
    let scene = eval_scene(args.condition, seed);
    let frame = FrameView::rgb(scene.width, scene.height, &scene.rgb)?;
    let cem =
        CemParams { det_ratio: args.det_ratio, max_iterations: args.max_iterations, ..CemParams::default() };
    let search = search_steps(&engine, &frame, cem, seed)?;
    let paper_stop = search.paper_iterations;

    let mut table = String::from(
        "| step | mean (z1, z2, z3, z4) | det Σ / det Σ₀ | best sample | mean elite | ZNCC of the mean's template |\n|---|---|---|---|---|---|\n",
    );
    for s in &search.steps {
        let z: Vec<String> = s.distribution.mean.iter().map(|v| format!("{v:+.2}")).collect();
        let (best, elite) =
            s.sample_scores.map_or(("".into(), "".into()), |(b, e)| (format!("{b:.3}"), format!("{e:.3}")));
        let mark = if s.step == paper_stop { " (paper's rule stops)" } else { "" };
        table.push_str(&format!(
            "| {}{mark} | ({}) | {:.2e} | {best} | {elite} | {:.3} |\n",
            s.step,
            z.join(", "),
            s.det_ratio,
            s.score
        ));
    }
    let command = command_line();
    let md = format!(
        "# The search itself (Figs. 9–10)\n\n`{command}`\n\nOne 640×480 `{}` frame (seed {seed}). CEM from μ₀ = 0, Σ₀ = I, K = 150, elite 0.3. \
         The paper's rule (det Σ < 0.2 · det Σ₀) stops after {paper_stop} step(s); the same search continues to det Σ < {:.0e} · det Σ₀ \
         (or {} steps). Scores are each mean's decoded template's best ZNCC over the frame.\n\n{table}\n\
         ![trajectory](search_trajectory.svg)\n\n![templates](search_templates.svg)\n",
        args.condition.name(),
        args.det_ratio,
        args.max_iterations
    );
    print!("{md}");
    let out = &args.common.out;
    write(out, "search.md", &md)?;
    let steps_json: Vec<_> = search
        .steps
        .iter()
        .map(|s| {
            json!({
                "step": s.step, "mean": s.distribution.mean, "covariance": s.distribution.covariance,
                "det_ratio": s.det_ratio, "sample_scores": s.sample_scores.map(|(b, e)| json!({"best": b, "mean_elite": e})),
                "score": s.score, "at": [s.at.0, s.at.1],
            })
        })
        .collect();
    let doc = json!({
        "command": command, "condition": args.condition.name(), "seed": seed,
        "det_ratio": args.det_ratio, "max_iterations": args.max_iterations,
        "paper_iterations": paper_stop, "paper_latent": search.paper_latent, "steps": steps_json,
    });
    write(out, "search.json", &serde_json::to_string_pretty(&doc)?)?;

    let distributions: Vec<Step> = search.steps.iter().map(|s| s.distribution.clone()).collect();
    plots::trajectory(
        &out.join("search_trajectory.svg"),
        &format!(
            "CEM in latent space: means and 1-σ sampling ranges per step (green: start, red star: finish, ring: the paper's stop after {paper_stop})"
        ),
        &distributions,
        Some(paper_stop),
    )?;
    let tiles: Vec<Tile> = search
        .steps
        .iter()
        .map(|s| Tile {
            image: s.template.clone(),
            label: match s.step {
                0 => "start".to_string(),
                k if k == paper_stop => format!("step {k} (paper)"),
                k => format!("step {k}"),
            },
            detail: format!("ZNCC {:.3}", s.score),
        })
        .chain(std::iter::once(Tile {
            image: search.window,
            label: "frame".into(),
            detail: "at the best match".into(),
        }))
        .collect();
    plots::template_strip(
        &out.join("search_templates.svg"),
        "The template decoded from the mean at each step, and its best ZNCC over the frame",
        &tiles,
    )?;
    eprintln!(
        "wrote search.md, search.json, search_trajectory.svg and search_templates.svg to {}",
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::scene::Preset;

    #[test]
    fn the_continued_search_begins_with_the_paper_search_and_improves_on_the_start() {
        let common = CommonArgs {
            trials: None,
            quick: true,
            seed: super::super::EVAL_SEED,
            out: "unused".into(),
            models: None,
        };
        let engine = load_engine(&common).expect("the committed models");
        let scene = eval_scene(Preset::Lighting, common.seed);
        let frame = FrameView::rgb(scene.width, scene.height, &scene.rgb).expect("frame");
        let cem = CemParams { det_ratio: 1e-3, max_iterations: 8, ..CemParams::default() };
        let run = search_steps(&engine, &frame, cem, 7).expect("search");
        assert!(run.paper_iterations >= 1 && run.steps.len() > run.paper_iterations, "{}", run.steps.len());
        // Same seed: the continued search's step `paper_iterations` is where the paper's stopped.
        let at_stop = &run.steps[run.paper_iterations].distribution.mean;
        for (a, b) in at_stop.iter().zip(run.paper_latent) {
            assert!((a - f64::from(b)).abs() < 1e-5, "{at_stop:?} vs {:?}", run.paper_latent);
        }
        let (first, last) = (&run.steps[0], run.steps.last().expect("steps"));
        assert_eq!((first.step, first.det_ratio), (0, 1.0));
        assert!(first.sample_scores.is_none() && last.sample_scores.is_some());
        assert!(last.det_ratio < run.steps[1].det_ratio, "the sampling range shrinks");
        assert!(
            last.score > first.score,
            "the search improves on the origin: {} vs {}",
            last.score,
            first.score
        );
        assert!(last.score > 0.68, "the final template detects: {}", last.score);
    }
}
