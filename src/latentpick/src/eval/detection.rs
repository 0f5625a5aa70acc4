//! `latentpick eval detection`: AP of YOLO alone, reconstruction and the
//! hybrid over random piles (Tables 8–10, Figs. 24–29).

use std::time::Instant;

use clap::Args;
use engine::{FrameView, RefineParams, RefineStrategy};
use kernels::ap::{average_precision, ImageResult};
use serde_json::json;
use sim::scene::Preset;

use super::{command_line, eval_scene, load_engine, mean_sd, plots, write, CommonArgs};

/// `latentpick eval detection` flags.
#[derive(Debug, Clone, Args)]
pub struct DetectionArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Conditions: coins, washers (both by default).
    #[arg(long, value_delimiter = ',', default_value = "coins,washers", value_parser = crate::simulate::parse_preset)]
    pub conditions: Vec<Preset>,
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

/// Runs the detection evaluation and writes its table, JSON and plots.
pub fn run(args: &DetectionArgs) -> anyhow::Result<()> {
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
        plots::pr_curves(
            &args.common.out.join(&plot),
            &format!("{} (pooled over {trials} trials)", preset.name()),
            &curves,
        )?;
        json_conditions.push(json!({
            "condition": preset.name(), "trials": trials, "seeds": [args.common.seed, args.common.seed + trials as u64 - 1],
            "methods": json_methods, "plot": plot,
        }));
    }
    let command = command_line();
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
