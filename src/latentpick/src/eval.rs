//! `latentpick eval`: the paper's experiments on our simulator, deterministic
//! by seed. Each subcommand prints a markdown table and writes it, with the
//! raw figures as JSON (and plots as SVG), into `--out`.
//!
//! - `detection` (Tables 8–10, Figs. 24–29): AP at IoU 0.5 of YOLO alone,
//!   VAE reconstruction and the hybrid (paper start and warm start), over
//!   random nut piles with coins or washers; mean ± sd over trials and the
//!   pooled precision–recall curves.
//! - `update-cost` (Table 1): time per template update for linear search
//!   over 150/300/600/1500 templates and CEM (paper start and warm start).
//! - `picking` (Tables 2–7, Figs. 13–20): bins of 25 nuts in the `poses`,
//!   `overlap` and `lighting` conditions, cleared through the real cell loop
//!   (HTTP to an in-process server, the simulated Magician over its serial
//!   protocol) with CEM or linear search as the update; success rate,
//!   percent cleared and picks per hour, and the match score per cycle.
//!
//! Scenes use seeds from 200 000 on, away from every training (0–69) and
//! held-out (100 000–100 019) seed of the shipped models.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};
use engine::{Engine, FrameView, RefineParams, RefineStrategy, TemplateSpec, UpdateParams, UpdateStrategy};
use kernels::ap::{average_precision, ImageResult, PrCurve};
use kernels::boxes::BBox;
use serde_json::json;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::ground_truth;
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

/// First scene seed of the evaluation: disjoint from the models' data.
pub const EVAL_SEED: u64 = 200_000;

/// `latentpick eval` subcommands.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// AP of YOLO alone, reconstruction and the hybrid (Tables 8–10).
    Detection(DetectionArgs),
    /// Time per template update, linear search against CEM (Table 1).
    UpdateCost(UpdateCostArgs),
    /// Bin-picking trials through the cell loop: CEM against linear search (Tables 2–7).
    Picking(PickingArgs),
}

/// What every evaluation takes.
#[derive(Debug, Clone, Args)]
pub struct CommonArgs {
    /// Trials per condition (each a fresh scene).
    #[arg(long)]
    pub trials: Option<usize>,
    /// The small size CI runs (3 trials; picking: 1 trial of 10 nuts).
    #[arg(long)]
    pub quick: bool,
    /// First scene seed; trial t uses seed + t.
    #[arg(long, default_value_t = EVAL_SEED)]
    pub seed: u64,
    /// Folder for the tables, JSON and plots.
    #[arg(long, default_value = "eval-out")]
    pub out: PathBuf,
    /// Folder holding manifest.json and the model files.
    #[arg(long)]
    pub models: Option<PathBuf>,
}

impl CommonArgs {
    /// `--trials`, else `quick` or `full` as `--quick` says.
    fn trials(&self, full: usize, quick: usize) -> usize {
        self.trials.unwrap_or(if self.quick { quick } else { full }).max(1)
    }
}

/// `latentpick eval detection` flags.
#[derive(Debug, Clone, Args)]
pub struct DetectionArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Conditions: coins, washers (both by default).
    #[arg(long, value_delimiter = ',', default_value = "coins,washers", value_parser = crate::simulate::parse_preset)]
    pub conditions: Vec<Preset>,
}

/// `latentpick eval update-cost` flags.
#[derive(Debug, Clone, Args)]
pub struct UpdateCostArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Scene condition of the frames.
    #[arg(long, default_value = "lighting", value_parser = crate::simulate::parse_preset)]
    pub condition: Preset,
}

/// `latentpick eval picking` flags.
#[derive(Debug, Clone, Args)]
pub struct PickingArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Conditions (bin presets).
    #[arg(long, value_delimiter = ',', default_value = "poses,overlap,lighting")]
    pub conditions: Vec<String>,
    /// Update strategies: cem, cem_warm, linear:N.
    #[arg(long, value_delimiter = ',', default_value = "cem,linear:150,linear:300,linear:600,linear:1500")]
    pub strategies: Vec<String>,
    /// Nuts per bin (10 with --quick).
    #[arg(long)]
    pub nuts: Option<usize>,
    /// The simulated arm runs this many times faster (robot time is scaled back).
    #[arg(long, default_value_t = 50.0)]
    pub speedup: f64,
    /// The paper's loop as written: no retry memory, no stuck spots, no sweeps.
    #[arg(long)]
    pub paper_loop: bool,
}

/// Runs an `eval` subcommand.
pub fn run(command: &EvalCommand) -> anyhow::Result<()> {
    match command {
        EvalCommand::Detection(a) => detection(a),
        EvalCommand::UpdateCost(a) => update_cost(a),
        EvalCommand::Picking(a) => {
            server::init_logging_with_default("text", "error");
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(picking(a))
        }
    }
}

/// Mean and sample standard deviation (0 for one value).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() == 1 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

fn load_engine(common: &CommonArgs) -> anyhow::Result<Engine> {
    let dir = common.models.clone().unwrap_or_else(default_models_dir);
    let models = Models::load(&dir, SessionOptions::default()).context("loading the models")?;
    Ok(Engine::new(models))
}

fn write(out: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join(name);
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// A scene of `preset` rendered, with its graspable nuts' visible boxes.
struct EvalScene {
    rgb: Vec<u8>,
    width: usize,
    height: usize,
    truth: Vec<BBox>,
}

fn eval_scene(preset: Preset, seed: u64) -> EvalScene {
    let scene = Scene::generate(SceneConfig::new(preset, seed));
    let rendered = render(&scene);
    let truth = ground_truth(&scene, &rendered)
        .iter()
        .filter(|t| t.graspable)
        .filter_map(|t| t.visible_box)
        .map(|[x1, y1, x2, y2]| BBox::new(x1 as f32, y1 as f32, x2 as f32, y2 as f32))
        .collect();
    EvalScene { rgb: rendered.rgb, width: rendered.width, height: rendered.height, truth }
}

/// The detection methods compared, as the paper names them.
const METHODS: [(&str, RefineStrategy); 4] = [
    ("YOLO alone", RefineStrategy::None),
    ("reconstruction", RefineStrategy::Reconstruction),
    ("hybrid, paper start", RefineStrategy::Cem),
    ("hybrid, warm start", RefineStrategy::CemWarm),
];

/// One method's results over a condition's trials.
#[derive(Default)]
struct MethodResult {
    ap_accepted: Vec<f64>,
    ap_ranked: Vec<f64>,
    ms: Vec<f64>,
    accepted: Vec<ImageResult>,
}

fn detection(args: &DetectionArgs) -> anyhow::Result<()> {
    let trials = args.common.trials(10, 3);
    let engine = load_engine(&args.common)?;
    let mut table = String::from(
        "| condition | method | AP@0.5 (accepted), mean ± sd | AP@0.5 (all proposals by score) | time per frame |\n|---|---|---|---|---|\n",
    );
    let mut json_conditions = Vec::new();
    for &preset in &args.conditions {
        let mut results: Vec<MethodResult> = METHODS.iter().map(|_| MethodResult::default()).collect();
        for t in 0..trials {
            let seed = args.common.seed + t as u64;
            let scene = eval_scene(preset, seed);
            let frame = FrameView::rgb(scene.width, scene.height, &scene.rgb)?;
            for (m, (_, strategy)) in METHODS.iter().enumerate() {
                let params = RefineParams { strategy: *strategy, seed, ..RefineParams::default() };
                let started = Instant::now();
                let outcome = engine.refine(&frame, &params)?;
                let elapsed = started.elapsed().as_secs_f64() * 1e3;
                let accepted = ImageResult {
                    detections: outcome.accepted().iter().map(|d| (d.bbox, d.score)).collect(),
                    ground_truth: scene.truth.clone(),
                };
                let ranked = ImageResult {
                    detections: outcome.detections.iter().map(|d| (d.bbox, d.score)).collect(),
                    ground_truth: scene.truth.clone(),
                };
                let ap = |i: &ImageResult| {
                    average_precision(std::slice::from_ref(i), 0.5).map_or(f64::NAN, |c| c.ap)
                };
                let r = &mut results[m];
                r.ap_accepted.push(ap(&accepted));
                r.ap_ranked.push(ap(&ranked));
                r.ms.push(elapsed);
                r.accepted.push(accepted);
            }
            eprintln!("{} trial {}/{trials} (seed {seed}) done", preset.name(), t + 1);
        }
        let mut curves = Vec::new();
        let mut json_methods = Vec::new();
        for ((name, _), r) in METHODS.iter().zip(&results) {
            let (ap, sd) = mean_sd(&r.ap_accepted);
            let (ranked, ranked_sd) = mean_sd(&r.ap_ranked);
            let (ms, _) = mean_sd(&r.ms);
            table.push_str(&format!(
                "| {} | {name} | {ap:.3} ± {sd:.3} | {ranked:.3} ± {ranked_sd:.3} | {ms:.0} ms |\n",
                preset.name()
            ));
            let pooled = average_precision(&r.accepted, 0.5);
            if let Some(c) = &pooled {
                curves.push((name.to_string(), c.clone()));
            }
            json_methods.push(json!({
                "method": name,
                "ap_accepted": r.ap_accepted,
                "ap_all_proposals": r.ap_ranked,
                "ms_per_frame": r.ms,
                "ap_mean": ap, "ap_sd": sd,
                "pooled_pr": pooled.map(|c| json!({"ap": c.ap, "precision": c.precision, "recall": c.recall})),
            }));
        }
        let gain = mean_sd(&results[2].ap_accepted).0 - mean_sd(&results[0].ap_accepted).0;
        let warm_gain = mean_sd(&results[3].ap_accepted).0 - mean_sd(&results[0].ap_accepted).0;
        table.push_str(&format!(
            "| {} | hybrid − YOLO | {gain:+.3} (paper start), {warm_gain:+.3} (warm start) | | |\n",
            preset.name()
        ));
        let plot = format!("detection_pr_{}.svg", preset.name());
        plot_pr(
            &args.common.out.join(&plot),
            &format!("{} (pooled over {trials} trials)", preset.name()),
            &curves,
        )?;
        json_conditions.push(json!({
            "condition": preset.name(), "trials": trials, "seeds": [args.common.seed, args.common.seed + trials as u64 - 1],
            "methods": json_methods, "plot": plot,
        }));
    }
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let md = format!(
        "# Detection (Tables 8–10)\n\n`{command}`\n\nAP at IoU 0.5 against the graspable nuts of each scene; {trials} trials per condition.\n\n{table}"
    );
    print!("{md}");
    write(&args.common.out, "detection.md", &md)?;
    let doc = json!({"command": command, "conditions": json_conditions});
    write(&args.common.out, "detection.json", &serde_json::to_string_pretty(&doc)?)?;
    eprintln!("wrote detection.md, detection.json and the PR plots to {}", args.common.out.display());
    Ok(())
}

/// A plotters error as ours.
fn plot_error(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("plot: {e}")
}

/// Precision–recall curves, one line per method, as SVG.
fn plot_pr(path: &Path, title: &str, curves: &[(String, PrCurve)]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let root = SVGBackend::new(path, (640, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(0.0f64..1.0, 0.0f64..1.02)
        .map_err(plot_error)?;
    chart.configure_mesh().x_desc("recall").y_desc("precision").draw().map_err(plot_error)?;
    for (i, (name, c)) in curves.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let points: Vec<(f64, f64)> = std::iter::once((0.0, c.precision.first().copied().unwrap_or(1.0)))
            .chain(c.recall.iter().copied().zip(c.precision.iter().copied()))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(plot_error)?
            .label(format!("{name} (AP {:.3})", c.ap))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(|e| anyhow::anyhow!("plot {}: {e}", path.display()))?;
    Ok(())
}

fn update_cost(args: &UpdateCostArgs) -> anyhow::Result<()> {
    let trials = args.common.trials(10, 3);
    let engine = load_engine(&args.common)?;
    let strategies: Vec<(String, Option<UpdateStrategy>)> = [150, 300, 600, 1500]
        .iter()
        .map(|&n| (format!("linear {n}"), Some(UpdateStrategy::Linear(n))))
        .chain([
            ("CEM, paper start".to_string(), Some(UpdateStrategy::Cem)),
            ("CEM, warm start".to_string(), None),
        ])
        .collect();
    let mut ms: Vec<Vec<f64>> = vec![Vec::new(); strategies.len()];
    let mut scores: Vec<Vec<f64>> = vec![Vec::new(); strategies.len()];
    // The warm start departs from the template in use before the update:
    // the previous trial's CEM result (another pile), as in a pick loop.
    let mut previous: Option<TemplateSpec> = None;
    for t in 0..=trials {
        let seed = args.common.seed + t as u64;
        let scene = eval_scene(args.condition, seed);
        let frame = FrameView::rgb(scene.width, scene.height, &scene.rgb)?;
        let params = UpdateParams { seed, ..UpdateParams::default() };
        if t == 0 {
            // A first frame only to have a previous template.
            previous = Some(TemplateSpec::Latent(
                engine.update_template(&frame, &UpdateStrategy::Cem, &params)?.latent,
            ));
            continue;
        }
        let mut cem_latent = None;
        for (i, (_, strategy)) in strategies.iter().enumerate() {
            let strategy = match strategy {
                Some(s) => s.clone(),
                None => {
                    UpdateStrategy::CemWarm { previous: previous.clone().context("a previous template")? }
                }
            };
            let started = Instant::now();
            let outcome = engine.update_template(&frame, &strategy, &params)?;
            ms[i].push(started.elapsed().as_secs_f64() * 1e3);
            scores[i].push(f64::from(outcome.best_score));
            if matches!(strategy, UpdateStrategy::Cem) {
                cem_latent = Some(outcome.latent);
            }
        }
        previous = cem_latent.map(TemplateSpec::Latent);
        eprintln!("update-cost trial {t}/{trials} (seed {seed}) done");
    }
    let mut table =
        String::from("| strategy | time per update, mean ± sd | best ZNCC, mean |\n|---|---|---|\n");
    let mut rows = Vec::new();
    for (i, (name, _)) in strategies.iter().enumerate() {
        let (m, sd) = mean_sd(&ms[i]);
        let (s, _) = mean_sd(&scores[i]);
        table.push_str(&format!("| {name} | {m:.0} ± {sd:.0} ms | {s:.3} |\n"));
        rows.push(json!({"strategy": name, "ms": ms[i], "best_score": scores[i], "ms_mean": m, "ms_sd": sd}));
    }
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    let md = format!(
        "# Template-update cost (Table 1)\n\n`{command}`\n\n{trials} 640×480 `{}` frames, {threads} CPU threads.\n\n{table}",
        args.condition.name()
    );
    print!("{md}");
    write(&args.common.out, "update_cost.md", &md)?;
    let doc = json!({"command": command, "condition": args.condition.name(), "trials": trials, "threads": threads, "strategies": rows});
    write(&args.common.out, "update_cost.json", &serde_json::to_string_pretty(&doc)?)?;
    Ok(())
}

/// `cem`, `cem_warm` or `linear:N` (N ≥ 1), as the server's `strategy` takes them.
fn check_strategy(name: &str) -> anyhow::Result<()> {
    let ok = matches!(name, "cem" | "cem_warm")
        || name.strip_prefix("linear:").and_then(|n| n.parse::<usize>().ok()).is_some_and(|n| n >= 1);
    anyhow::ensure!(ok, "update strategy {name:?}: use cem, cem_warm or linear:N");
    Ok(())
}

/// One trial's figures, as the table needs them.
struct PickTrial {
    success_rate: Option<f64>,
    cleared: Option<f64>,
    picks_per_hour: Option<f64>,
    attempts: u64,
    updates: u64,
    /// (score of the chosen candidate, whether that frame was updated) per attempt.
    cycles: Vec<(f64, bool)>,
}

async fn picking(args: &PickingArgs) -> anyhow::Result<()> {
    let trials = args.common.trials(5, 1);
    let nuts = args.nuts.unwrap_or(if args.common.quick { 10 } else { 25 });
    for c in &args.conditions {
        crate::simulate::parse_preset(c).map_err(|e| anyhow::anyhow!(e))?;
    }
    for s in &args.strategies {
        check_strategy(s)?;
    }
    let addr = crate::demo::start_server(args.common.models.clone()).await?;
    let records = args.common.out.join("picking-records");
    let mut table = String::from(
        "| condition | strategy | success rate | percent cleared | picks per hour | attempts | template updates |\n|---|---|---|---|---|---|---|\n",
    );
    let mut rows = Vec::new();
    let mut plotted = Vec::new();
    for condition in &args.conditions {
        for strategy in &args.strategies {
            let mut results = Vec::new();
            for t in 0..trials {
                let seed = args.common.seed + t as u64;
                let mut config = cell::config::CellConfig::default();
                config.server.url = format!("http://{addr}");
                config.status.addr = None;
                config.pick.mode = cell::pick::Mode::Template;
                config.pick.update_strategy = strategy.clone();
                config.pick.seed = Some(seed);
                if args.paper_loop {
                    config.pick.avoid_repeat_frames = 0;
                    config.pick.max_sweeps = 0;
                    config.pick.stuck_after = 0;
                }
                config.sim.speedup = args.speedup;
                config.sim.bin.preset = condition.clone();
                config.sim.bin.seed = seed;
                config.sim.bin.nuts = nuts;
                let dir = records.join(condition).join(strategy.replace(':', "-"));
                config.record.dir = Some(dir.clone());
                let trial = cell::daemon::run(&config, Arc::default()).await?;
                if let Some(e) = &trial.error {
                    anyhow::bail!("{condition} {strategy} seed {seed}: the trial failed: {e}");
                }
                let r = &trial.report;
                let attempts = cell::record::read_jsonl(&dir.join(&r.trial).join("attempts.jsonl"))
                    .with_context(|| format!("reading the attempts of {}", r.trial))?;
                let cycles = attempts
                    .iter()
                    .map(|a| {
                        let score = a["scores"].get(0).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
                        (score, a["updated"].as_bool().unwrap_or(false))
                    })
                    .collect();
                eprintln!(
                    "{condition} {strategy} seed {seed}: {} attempts, {} successes, cleared {:.0} %, {:.0} picks/h",
                    r.attempts,
                    r.successes,
                    r.percent_cleared.unwrap_or(f64::NAN),
                    r.picks_per_hour.unwrap_or(f64::NAN)
                );
                results.push(PickTrial {
                    success_rate: r.success_rate.map(|v| v * 100.0),
                    cleared: r.percent_cleared,
                    picks_per_hour: r.picks_per_hour,
                    attempts: r.attempts,
                    updates: r.template_updates,
                    cycles,
                });
            }
            let stat = |f: &dyn Fn(&PickTrial) -> Option<f64>| {
                let v: Vec<f64> = results.iter().filter_map(f).collect();
                mean_sd(&v)
            };
            let (sr, sr_sd) = stat(&|t| t.success_rate);
            let (cl, cl_sd) = stat(&|t| t.cleared);
            let (pph, pph_sd) = stat(&|t| t.picks_per_hour);
            let (att, _) = stat(&|t| Some(t.attempts as f64));
            let (upd, _) = stat(&|t| Some(t.updates as f64));
            table.push_str(&format!(
                "| {condition} | {strategy} | {sr:.1} ± {sr_sd:.1} % | {cl:.1} ± {cl_sd:.1} % | {pph:.0} ± {pph_sd:.0} | {att:.1} | {upd:.1} |\n"
            ));
            rows.push(json!({
                "condition": condition, "strategy": strategy,
                "success_rate": results.iter().map(|t| t.success_rate).collect::<Vec<_>>(),
                "percent_cleared": results.iter().map(|t| t.cleared).collect::<Vec<_>>(),
                "picks_per_hour": results.iter().map(|t| t.picks_per_hour).collect::<Vec<_>>(),
                "attempts": results.iter().map(|t| t.attempts).collect::<Vec<_>>(),
                "template_updates": results.iter().map(|t| t.updates).collect::<Vec<_>>(),
                "score_per_cycle_first_trial": results.first().map(|t| t.cycles.clone()),
            }));
            if let Some(first) = results.first() {
                plotted.push((format!("{condition}, {strategy}"), first.cycles.clone()));
            }
        }
    }
    let plot = "picking_scores.svg";
    plot_cycles(&args.common.out.join(plot), &plotted)?;
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let loop_kind = if args.paper_loop {
        "the paper's loop (no retry memory, no sweeps)"
    } else {
        "our loop (retry memory and pile sweeps on)"
    };
    let md = format!(
        "# Picking trials (Tables 2–7)\n\n`{command}`\n\n{trials} trials × {nuts} nuts per condition and strategy, template mode, {loop_kind}; \
         mean ± sd over trials. Picks per hour: sensing + computation as measured + robot time from the simulated arm's motion model.\n\n{table}"
    );
    print!("{md}");
    write(&args.common.out, "picking.md", &md)?;
    let doc = json!({"command": command, "trials": trials, "nuts": nuts, "paper_loop": args.paper_loop, "rows": rows, "plot": plot});
    write(&args.common.out, "picking.json", &serde_json::to_string_pretty(&doc)?)?;
    Ok(())
}

/// Match score per pick cycle, one line per series, updates marked with a dot.
fn plot_cycles(path: &Path, series: &[(String, Vec<(f64, bool)>)]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let cycles = series.iter().map(|s| s.1.len()).max().unwrap_or(1).max(2);
    let root = SVGBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("match score of the picked candidate per cycle (dots: template updated)", ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(1.0f64..cycles as f64, 0.5f64..1.01)
        .map_err(plot_error)?;
    chart.configure_mesh().x_desc("pick cycle").y_desc("ZNCC").draw().map_err(plot_error)?;
    for (i, (name, points)) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let line: Vec<(f64, f64)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.0.is_finite())
            .map(|(k, p)| ((k + 1) as f64, p.0))
            .collect();
        chart
            .draw_series(LineSeries::new(line, color.stroke_width(1)))
            .map_err(plot_error)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        let updates = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.1 && p.0.is_finite())
            .map(|(k, p)| Circle::new(((k + 1) as f64, p.0), 3, color.filled()));
        chart.draw_series(updates).map_err(plot_error)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 11))
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(|e| anyhow::anyhow!("plot {}: {e}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_sd() {
        let (m, sd) = mean_sd(&[1.0, 2.0, 3.0, 4.0]);
        assert!((m - 2.5).abs() < 1e-12);
        assert!((sd - 1.290_994_448_735_805_6).abs() < 1e-12);
        assert_eq!(mean_sd(&[7.0]), (7.0, 0.0));
        assert!(mean_sd(&[]).0.is_nan());
    }

    #[test]
    fn update_strategies_are_checked() {
        for ok in ["cem", "cem_warm", "linear:150"] {
            assert!(check_strategy(ok).is_ok(), "{ok}");
        }
        for bad in ["linear:0", "linear", "linear:x", "random"] {
            assert!(check_strategy(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_cycle_plot_is_written_as_svg() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cycles.svg");
        let series = vec![(
            "lighting, cem".to_string(),
            vec![(0.9, true), (0.85, false), (f64::NAN, false), (0.8, true)],
        )];
        plot_cycles(&path, &series).expect("plot");
        let svg = std::fs::read_to_string(&path).expect("svg");
        assert!(svg.contains("lighting, cem") && svg.matches("<circle").count() >= 2, "two update marks");
    }

    #[test]
    fn a_pr_plot_is_written_as_svg() {
        let dir = tempfile::tempdir().expect("tempdir");
        let gt = vec![BBox::new(0.0, 0.0, 10.0, 10.0), BBox::new(20.0, 20.0, 30.0, 30.0)];
        let image = ImageResult {
            detections: vec![
                (BBox::new(0.0, 0.0, 10.0, 10.0), 0.9),
                (BBox::new(50.0, 50.0, 60.0, 60.0), 0.5),
            ],
            ground_truth: gt,
        };
        let curve = average_precision(&[image], 0.5).expect("curve");
        let path = dir.path().join("pr.svg");
        plot_pr(&path, "test", &[("m".into(), curve)]).expect("plot");
        let svg = std::fs::read_to_string(&path).expect("svg");
        assert!(
            svg.starts_with("<svg") && svg.contains("recall") && svg.contains("AP 0.500"),
            "{}",
            &svg[..200]
        );
    }
}
