//! `latentpick eval detection`: AP of YOLO alone, reconstruction and the
//! hybrid over random piles (Tables 8–10, Figs. 24–29).

use std::collections::BTreeMap;
use std::time::Instant;

use clap::Args;
use engine::{FrameView, RefineParams, RefineStrategy};
use kernels::ap::{ap_ceiling, average_precision, ImageResult};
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
    /// YOLO confidence from which a box becomes a proposal for the
    /// re-scoring methods (the engine's default, 0.1).
    #[arg(long, default_value_t = RefineParams::default().proposal_threshold, value_parser = parse_confidence)]
    pub proposal_threshold: f32,
}

/// A confidence in `0..=1`.
fn parse_confidence(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!("{v} is outside 0..=1")),
        Err(e) => Err(e.to_string()),
    }
}

/// The paper's coins goal: hybrid AP at least this much above YOLO's.
const COINS_GAIN_GOAL: f64 = 0.15;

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
    /// Accepted boxes on no graspable nut, by what they lie on.
    false_positives: BTreeMap<&'static str, usize>,
}

/// The graspable nuts over a condition's trials, and those no proposal
/// reaches, in all and beside a coin or washer.
#[derive(Default)]
struct ProposalReach {
    /// Graspable nuts.
    graspable: usize,
    /// Graspable nuts that touch a coin or a washer.
    graspable_beside_distractor: usize,
    /// Graspable nuts with no proposal at IoU > 0.5.
    unproposed: usize,
    /// Those of them that touch a coin or a washer.
    unproposed_beside_distractor: usize,
}

/// Runs the detection evaluation and writes its table, JSON and plots.
pub fn run(args: &DetectionArgs) -> anyhow::Result<()> {
    let trials = args.common.trials(10, 3);
    let engine = load_engine(&args.common)?;
    let mut table = String::from(
        "| condition | method | AP@0.5 (accepted), mean ± sd | AP@0.5 (all proposals by score) | time per frame |\n|---|---|---|---|---|\n",
    );
    let mut json_conditions = Vec::new();
    let mut readings = Vec::new();
    let mut breakdowns = String::new();
    for &preset in &args.conditions {
        let mut results: Vec<MethodResult> = METHODS.iter().map(|_| MethodResult::default()).collect();
        let mut ceilings = Vec::with_capacity(trials);
        let mut reach = ProposalReach::default();
        for t in 0..trials {
            let seed = args.common.seed + t as u64;
            let scene = eval_scene(preset, seed);
            let frame = FrameView::rgb(scene.width, scene.height, &scene.rgb)?;
            for (m, (_, strategy)) in METHODS.iter().enumerate() {
                let params = RefineParams {
                    strategy: *strategy,
                    seed,
                    proposal_threshold: args.proposal_threshold,
                    ..RefineParams::default()
                };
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
                if *strategy == RefineStrategy::None {
                    let ceiling = ap_ceiling(std::slice::from_ref(&ranked), 0.5).unwrap_or(f64::NAN);
                    ceilings.push(ceiling);
                    for (t, reached) in scene.truth.iter().zip(ranked.reached_ground_truth(0.5)) {
                        let beside = usize::from(scene.touches_distractor(t));
                        reach.graspable += 1;
                        reach.graspable_beside_distractor += beside;
                        if !reached {
                            reach.unproposed += 1;
                            reach.unproposed_beside_distractor += beside;
                        }
                    }
                }
                let r = &mut results[m];
                for (bbox, _) in &accepted.detections {
                    if let Some(reason) = scene.false_positive_reason(bbox) {
                        *r.false_positives.entry(reason).or_default() += 1;
                    }
                }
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
                "accepted_false_positives": r.false_positives,
                "ap_accepted": r.ap_accepted,
                "ap_all_proposals": r.ap_ranked,
                "ms_per_frame": r.ms,
                "ap_mean": ap, "ap_sd": sd,
                "pooled_pr": pooled.map(|c| json!({"ap": c.ap, "precision": c.precision, "recall": c.recall})),
            }));
        }
        let yolo = mean_sd(&results[0].ap_accepted).0;
        let gain = mean_sd(&results[2].ap_accepted).0 - yolo;
        let warm_gain = mean_sd(&results[3].ap_accepted).0 - yolo;
        let (ceiling, ceiling_sd) = mean_sd(&ceilings);
        table.push_str(&format!(
            "| {} | ceiling: any re-scoring of these proposals | {ceiling:.3} ± {ceiling_sd:.3} | | |\n",
            preset.name()
        ));
        table.push_str(&format!(
            "| {} | hybrid − YOLO | {gain:+.3} (paper start), {warm_gain:+.3} (warm start); at most {:+.3} (ceiling − YOLO) | | |\n",
            preset.name(),
            ceiling - yolo
        ));
        let at_least = |a: &MethodResult, b: &MethodResult| {
            a.ap_accepted.iter().zip(&b.ap_accepted).filter(|(x, y)| *x >= *y).count()
        };
        table.push_str(&format!(
            "| {} | hybrid ≥ reconstruction, trials | {}/{trials} (paper start), {}/{trials} (warm start) | | |\n",
            preset.name(),
            at_least(&results[2], &results[1]),
            at_least(&results[3], &results[1]),
        ));
        breakdowns.push_str(&false_positive_table(preset, &results, &reach));
        if preset == Preset::Coins {
            let needed = yolo + COINS_GAIN_GOAL;
            let beyond = if needed > 1.0 { ", above AP's maximum of 1" } else { "" };
            readings.push(format!(
                "The coins goal (hybrid − YOLO ≥ +{COINS_GAIN_GOAL:.2}) needs a hybrid AP of {needed:.3}{beyond}; re-scoring YOLO's proposals can reach at most {ceiling:.3} here."
            ));
        }
        let plot = format!("detection_pr_{}.svg", preset.name());
        plots::pr_curves(
            &args.common.out.join(&plot),
            &format!("{} (pooled over {trials} trials)", preset.name()),
            &curves,
        )?;
        json_conditions.push(json!({
            "condition": preset.name(), "trials": trials, "seeds": [args.common.seed, args.common.seed + trials as u64 - 1],
            "methods": json_methods, "plot": plot,
            "proposal_threshold": args.proposal_threshold, "ap_ceiling": ceilings,
            "graspable_nuts": reach.graspable, "graspable_nuts_touching_a_distractor": reach.graspable_beside_distractor,
            "graspable_nuts_without_proposal": reach.unproposed,
            "graspable_nuts_without_proposal_touching_a_distractor": reach.unproposed_beside_distractor,
        }));
    }
    let command = command_line();
    let md = format!(
        "# Detection (Tables 8–10)\n\n`{command}`\n\nAP at IoU 0.5 against the graspable nuts of each scene; {trials} trials per condition; YOLO boxes from confidence {} are proposals. The ceiling is the AP of a perfect re-scoring of the proposals: the share of graspable nuts some proposal overlaps best at IoU > 0.5.\n\n{table}{}\n{breakdowns}",
        args.proposal_threshold,
        readings.iter().map(|r| format!("\n{r}\n")).collect::<String>()
    );
    print!("{md}");
    write(&args.common.out, "detection.md", &md)?;
    let doc = json!({"command": command, "conditions": json_conditions});
    write(&args.common.out, "detection.json", &serde_json::to_string_pretty(&doc)?)?;
    eprintln!("wrote detection.md, detection.json and the PR plots to {}", args.common.out.display());
    Ok(())
}

/// The accepted boxes that lie on no graspable nut, by what they lie on,
/// per method, and the graspable nuts no proposal reaches: where AP is lost.
fn false_positive_table(preset: Preset, results: &[MethodResult], reach: &ProposalReach) -> String {
    let distractor = if preset == Preset::Washers { "washer" } else { "coin" };
    let mut reasons: Vec<&str> = results.iter().flat_map(|r| r.false_positives.keys().copied()).collect();
    reasons.sort_unstable();
    reasons.dedup();
    let mut out = format!(
        "{}: {} of {} graspable nuts have no proposal at IoU > 0.5: {} of the {} that touch a {distractor}, {} of the {} that do not. Accepted boxes on no graspable nut, all trials:\n\n| lies on | {} |\n|---|{}\n",
        preset.name(),
        reach.unproposed,
        reach.graspable,
        reach.unproposed_beside_distractor,
        reach.graspable_beside_distractor,
        reach.unproposed - reach.unproposed_beside_distractor,
        reach.graspable - reach.graspable_beside_distractor,
        METHODS.map(|(name, _)| name).join(" | "),
        "---|".repeat(METHODS.len()),
    );
    for reason in reasons {
        let counts: Vec<String> =
            results.iter().map(|r| r.false_positives.get(reason).copied().unwrap_or(0).to_string()).collect();
        out.push_str(&format!("| {reason} | {} |\n", counts.join(" | ")));
    }
    out.push('\n');
    out
}
