//! `latentpick eval picking`: bins cleared through the real cell loop, CEM
//! against linear search (Tables 2–7, Figs. 13–20).

use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::{command_line, mean_sd, picking_describe, plots, write, CommonArgs};

/// `latentpick eval picking` flags.
#[derive(Debug, Clone, Args)]
pub struct PickingArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Conditions (bin presets).
    #[arg(long, value_delimiter = ',', default_value = "poses,overlap,lighting")]
    pub conditions: Vec<String>,
    /// How the bin is seen: paper (the presets' overhead camera),
    /// randomized, held_out or held_out_5 (a pinhole camera and a look
    /// drawn per trial; the held-out styles were never trained on, and
    /// held_out_5 never tuned or chosen on either).
    #[arg(long, default_value = "paper", value_parser = crate::simulate::parse_style)]
    pub style: sim::look::Style,
    /// Update strategies: cem, cem_warm, linear:N. In hybrid mode they
    /// make the full-frame template search the cell falls back on.
    #[arg(long, value_delimiter = ',', default_value = "cem,linear:150,linear:300,linear:600,linear:1500")]
    pub strategies: Vec<api::UpdateStrategyName>,
    /// The cell's loop: template (paper §4.1, the paper's picking trials)
    /// or hybrid (§4.2: YOLO proposals refined by templates).
    #[arg(long, value_enum, default_value = "template")]
    pub mode: cell::pick::Mode,
    /// Hybrid mode's refine strategy: cem, cem_warm, reconstruction, none.
    #[arg(long, default_value = "cem_warm")]
    pub refine_strategy: api::RefineStrategyName,
    /// Nuts per bin (10 with --quick).
    #[arg(long)]
    pub nuts: Option<usize>,
    /// The simulated arm runs this many times faster (robot time is scaled back).
    #[arg(long, default_value_t = 50.0)]
    pub speedup: f64,
    /// The paper's loop as written: no retry memory, no stuck spots, no sweeps, no seal check.
    #[arg(long)]
    pub paper_loop: bool,
    /// Seal score a candidate needs (0: off); `--paper-loop` turns it off.
    /// Used as it is only with `--fixed-seal`; otherwise the cell
    /// calibrates the floor from each trial's first frames.
    #[arg(long, default_value_t = cell::pick::MIN_SEAL_SCORE)]
    pub min_seal_score: f32,
    /// Use `--min-seal-score` as a fixed floor instead of calibrating it.
    #[arg(long)]
    pub fixed_seal: bool,
    /// Scale the threshold by what a fresh bin's best nut scores in each
    /// trial's first frames (true) or use it as it is (false); unset: the
    /// mode's default (on in hybrid mode, off in template mode).
    #[arg(long)]
    pub calibrate_threshold: Option<bool>,
    /// The calibrated seal floor's margin.
    #[arg(long, default_value_t = cell::seal::DEFAULT_MARGIN)]
    pub seal_margin: f32,
    /// How far the simulated suction cup gives, mm: 25 (a spring level
    /// compensator, the default) or 4 (the Magician's stock bellows cup).
    #[arg(long, default_value_t = cell::simbin::SPRING_TRAVEL_MM)]
    pub cup_travel_mm: f64,
    /// Pick each nut at its height from the simulated stereo pair (a
    /// styled bin only) instead of at the fixed table-plane Z.
    #[arg(long)]
    pub stereo: bool,
    /// With `--stereo`: the cell's `[stereo]` settings.
    #[command(flatten)]
    pub stereo_flags: super::picking_stereo::StereoFlags,
    /// A sweep frees failed spots only within its reach and where the next
    /// frame shows the pile changed (`pick.stuck_until_changed`; true, the
    /// cell's default since 2026-12-24, also given bare; `false` for the
    /// rows run before).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_value_t = true, default_missing_value = "true")]
    pub stuck_until_changed: bool,
    /// A sweep aim the next frame shows as it was is not aimed at again, and
    /// a frame with only such aims is stirred where the trial has not swept
    /// (`pick.stir_unmoved`; true, the cell's default since 2026-12-24, also
    /// given bare; `false` for the rows run before).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_value_t = true, default_missing_value = "true")]
    pub stir_unmoved: bool,
    /// Template mode: a frame whose passing candidates were all passed over
    /// is followed by a new template search, not a match
    /// (`pick.search_after_passed_over`; unset: the cell's default).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_missing_value = "true")]
    pub search_after_passed_over: Option<bool>,
    /// Hybrid mode: while a sweep is left, a box YOLO is less confident of
    /// than this waits for a sweep (`pick.min_box_confidence`; unset: the
    /// cell's default, 0: off; 0.5 in `box_confidence/`, tried, not
    /// adopted).
    #[arg(long)]
    pub min_box_confidence: Option<f32>,
    /// Once no sweep is left, this many failed attempts in a row end the
    /// trial (`pick.halt_after_failures`; unset: the cell's default, 3
    /// since 2026-12-24; 0: never, as in the rows run before).
    #[arg(long)]
    pub halt_after_failures: Option<u32>,
    /// How far the full-frame template searches' windows may reach past
    /// the frame's edges, template pixels (`pick.past_edge_px`; 0: inside
    /// only, the cell's default).
    #[arg(long, default_value_t = 0)]
    pub past_edge_px: u32,
    /// The same once no sweep is left (`pick.past_edge_px_after_sweeps`;
    /// unset: the cell's default, 24 since 2026-12-25; 0: as
    /// `--past-edge-px`, as in the rows run before).
    #[arg(long)]
    pub past_edge_px_after_sweeps: Option<u32>,
    /// The sweep budget counts the sweeps since the last successful pick
    /// (`pick.sweeps_restart_on_pick`; true, the cell's default, also
    /// given bare; `false` for the rows run before 2026-12-22).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_value_t = true, default_missing_value = "true")]
    pub sweeps_restart_on_pick: bool,
    /// Weak matches the frame's edge cuts, or near the workspace's edge,
    /// are swept along that edge, on their outer side
    /// (`pick.sweep_edge_inward`; true, the cell's default, also given
    /// bare; `false` for the rows run before 2026-12-22).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_value_t = true, default_missing_value = "true")]
    pub sweep_edge_inward: bool,
    /// The seal floor once no sweep is left (`pick.min_seal_after_sweeps`;
    /// 0: none, the cell's default).
    #[arg(long, default_value_t = 0.0)]
    pub min_seal_after_sweeps: f32,
    /// Templates under this symmetry score are not picked with (`pick.min_template_symmetry`; 0: off; unset: the mode's).
    #[arg(long)]
    pub min_template_symmetry: Option<f32>,
    /// While a sweep is left, a candidate scoring under this share of the
    /// trial's reference score waits for a sweep
    /// (`pick.wait_below_reference_share`; 0: off; unset: the cell's default).
    #[arg(long)]
    pub wait_below_reference_share: Option<f32>,
    /// Hybrid mode: when boxes pass but none is picked, aim the sweep at a
    /// full-frame template search's peaks (`pick.sweep_aims_from_search`;
    /// unset: the cell's default, on since 2026-12-24; bare: true; `false`
    /// for the rows run before).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_missing_value = "true")]
    pub sweep_aims_from_search: Option<bool>,
    /// Sweeps since the last pick before the search aims them
    /// (`pick.sweep_aims_from_search_after`; unset: the cell's default, 3;
    /// 0 for the `sweep_aims/` rows of 2026-12-23).
    #[arg(long)]
    pub sweep_aims_from_search_after: Option<u32>,
    /// Hybrid mode: the order in which passing boxes are tried
    /// (`pick.box_order`; unset: the cell's default, `match`).
    #[arg(long, value_enum)]
    pub box_order: Option<cell::pick::BoxOrder>,
    /// Hybrid mode: pick the fallback template search's peaks that reach
    /// template mode's threshold when no box can be picked
    /// (`pick.fallback_pick_threshold`); unset: the cell's default.
    #[arg(long)]
    pub fallback_picks: Option<bool>,
    /// Run no trials: redraw the score-per-cycle plot from the picking.json
    /// already in `--out`.
    #[arg(long)]
    pub replot: bool,
}

impl PickingArgs {
    /// Whether the trials' loop calibrates its threshold: as told, else the
    /// mode's default; never the paper's loop.
    fn calibrates_threshold(&self) -> bool {
        !self.paper_loop && self.calibrate_threshold.unwrap_or(self.mode.calibrates_threshold())
    }
}

/// The plot's name in `--out`.
const PLOT: &str = "picking_scores.svg";

/// `--replot`: redraws the plot from `out/picking.json`.
fn replot(out: &std::path::Path) -> anyhow::Result<()> {
    let path = out.join("picking.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let doc: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    plots::score_per_cycle(&out.join(PLOT), &plots::picking_panels(&doc)?)?;
    eprintln!("redrew {} from {}", out.join(PLOT).display(), path.display());
    Ok(())
}

/// One trial's figures, as the table needs them.
struct PickTrial {
    success_rate: Option<f64>,
    cleared: Option<f64>,
    picks_per_hour: Option<f64>,
    attempts: u64,
    updates: u64,
    /// The frame the first attempt acted on.
    first_attempt_frame: Option<u64>,
    /// The match threshold in force at the end of the trial.
    threshold: Option<f32>,
    /// Attempts picked at a height from the stereo pair, at a loose
    /// match's height, at the fallback Z, and candidates passed over for
    /// their measured tilt, as leaning (raised, matched weakly) and as the
    /// floor ([`cell::pick::TrialReport::height_counts`]).
    heights: [u64; 6],
    /// Milliseconds measuring heights per attempt.
    depth_ms_per_attempt: Option<f64>,
    /// (score of the chosen candidate, whether that frame was updated) per attempt.
    cycles: Vec<(f64, bool)>,
}

/// `--stereo-fallback`'s value, by the cell's config names.
/// The cell's settings for one trial: `strategy` on a `condition` bin of
/// `nuts` from `seed`, against the server at `url`, recording under
/// `records/<condition>/<strategy>`.
fn trial_config(
    args: &PickingArgs,
    url: &str,
    condition: &str,
    strategy: api::UpdateStrategyName,
    seed: u64,
    nuts: usize,
    records: &std::path::Path,
) -> cell::config::CellConfig {
    let mut config = cell::config::CellConfig::default();
    config.server.url = url.to_string();
    config.status.addr = None;
    config.pick.mode = args.mode;
    config.pick.refine_strategy = args.refine_strategy;
    config.pick.update_strategy = strategy;
    config.pick.seed = Some(seed);
    config.pick.min_seal_score = args.min_seal_score;
    config.pick.calibrate_seal = !args.fixed_seal;
    config.pick.seal_margin = args.seal_margin;
    config.pick.calibrate_threshold = args.calibrate_threshold;
    if let Some(on) = args.fallback_picks {
        config.pick.fallback_pick_threshold = on.then_some(cell::pick::config::FALLBACK_PICK_THRESHOLD);
    }
    config.pick.stuck_until_changed = args.stuck_until_changed;
    config.pick.stir_unmoved = args.stir_unmoved;
    config.pick.search_after_passed_over =
        args.search_after_passed_over.unwrap_or(config.pick.search_after_passed_over);
    if let Some(c) = args.min_box_confidence {
        config.pick.min_box_confidence = c;
    }
    if let Some(n) = args.halt_after_failures {
        config.pick.halt_after_failures = n;
    }
    config.pick.past_edge_px = args.past_edge_px;
    if let Some(px) = args.past_edge_px_after_sweeps {
        config.pick.past_edge_px_after_sweeps = px;
    }
    config.pick.sweeps_restart_on_pick = args.sweeps_restart_on_pick;
    config.pick.sweep_edge_inward = args.sweep_edge_inward;
    config.pick.min_seal_after_sweeps = args.min_seal_after_sweeps;
    config.pick.min_template_symmetry = args.min_template_symmetry;
    if let Some(share) = args.wait_below_reference_share {
        config.pick.wait_below_reference_share = share;
    }
    if let Some(on) = args.sweep_aims_from_search {
        config.pick.sweep_aims_from_search = on;
    }
    if let Some(after) = args.sweep_aims_from_search_after {
        config.pick.sweep_aims_from_search_after = after;
    }
    if let Some(order) = args.box_order {
        config.pick.box_order = order;
    }
    if args.paper_loop {
        config.pick.paper_loop();
    }
    config.sim.speedup = args.speedup;
    config.sim.bin.preset = condition.to_string();
    config.sim.bin.style = args.style.name().to_string();
    config.sim.bin.cup_travel_mm = args.cup_travel_mm;
    config.stereo.enabled = args.stereo;
    args.stereo_flags.apply(&mut config.stereo);
    config.sim.bin.seed = seed;
    config.sim.bin.nuts = nuts;
    config.record.dir = Some(records.join(condition).join(strategy.to_string().replace(':', "-")));
    config
}

/// Runs every condition × strategy for the trials and writes the table,
/// JSON and the score-per-cycle plot.
pub async fn run(args: &PickingArgs) -> anyhow::Result<()> {
    if args.replot {
        return replot(&args.common.out);
    }
    let trials = args.common.trials(5, 1);
    let nuts = args.nuts.unwrap_or(if args.common.quick { 10 } else { 25 });
    for c in &args.conditions {
        crate::simulate::parse_preset(c).map_err(|e| anyhow::anyhow!(e))?;
    }
    let records = args.common.out.join("picking-records");
    // Every trial's settings are checked before the server starts; only the
    // server's address and the seed differ between trials of a row.
    for condition in &args.conditions {
        for strategy in &args.strategies {
            trial_config(args, "http://127.0.0.1", condition, *strategy, args.common.seed, nuts, &records)
                .validate()
                .with_context(|| format!("{condition} {strategy}: the cell's settings"))?;
        }
    }
    // In hybrid mode `/v1/template` is asked only for the fallback search.
    let (mode_text, searches) = match args.mode {
        cell::pick::Mode::Template => ("template mode".to_string(), "template updates"),
        cell::pick::Mode::Hybrid => {
            (format!("hybrid mode (refine strategy {})", args.refine_strategy), "fallback template searches")
        }
    };
    let addr = crate::demo::start_server(args.common.models.clone()).await?;
    let url = format!("http://{addr}");
    let mut table = format!(
        "| condition | style | strategy | success rate | percent cleared | picks per hour | attempts | {searches} | frame of the first attempt (worst trial) | threshold (lowest–highest trial) | Z from stereo / from a loose match / fallback / passed over tilted / leaning / floor (all trials) | depth ms per attempt (mean) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut rows = Vec::new();
    let mut plotted = Vec::new();
    for condition in &args.conditions {
        let mut panel = plots::Panel { title: condition.clone(), series: Vec::new() };
        for strategy in &args.strategies {
            let mut results = Vec::new();
            for t in 0..trials {
                let seed = args.common.seed + t as u64;
                let config = trial_config(args, &url, condition, *strategy, seed, nuts, &records);
                let dir = config.record.dir.clone().context("a trial records its attempts")?;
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
                    first_attempt_frame: r.first_attempt_frame,
                    threshold: r.threshold,
                    heights: r.height_counts(),
                    depth_ms_per_attempt: (r.attempts > 0).then(|| r.depth_ms / r.attempts as f64),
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
            // A trial that never attempted a pick is the worst.
            let first: Option<Vec<u64>> = results.iter().map(|t| t.first_attempt_frame).collect();
            let first = first.and_then(|f| f.into_iter().max()).map_or("none".to_string(), |f| f.to_string());
            let style = args.style.name();
            let thresholds: Vec<f32> = results.iter().filter_map(|t| t.threshold).collect();
            let span = match (
                thresholds.iter().copied().reduce(f32::min),
                thresholds.iter().copied().reduce(f32::max),
            ) {
                (Some(lo), Some(hi)) => format!("{lo:.2}–{hi:.2}"),
                _ => "–".to_string(),
            };
            let heights = if args.stereo {
                let sums = (0..6).map(|i| results.iter().map(|t| t.heights[i]).sum::<u64>().to_string());
                sums.collect::<Vec<_>>().join(" / ")
            } else {
                "–".to_string()
            };
            let (depth_ms, _) = stat(&|t| t.depth_ms_per_attempt);
            let depth_ms = if args.stereo { format!("{depth_ms:.1}") } else { "–".to_string() };
            table.push_str(&format!(
                "| {condition} | {style} | {strategy} | {sr:.1} ± {sr_sd:.1} % | {cl:.1} ± {cl_sd:.1} % | {pph:.0} ± {pph_sd:.0} | {att:.1} | {upd:.1} | {first} | {span} | {heights} | {depth_ms} |\n"
            ));
            rows.push(json!({
                "condition": condition, "strategy": strategy,
                "success_rate": results.iter().map(|t| t.success_rate).collect::<Vec<_>>(),
                "percent_cleared": results.iter().map(|t| t.cleared).collect::<Vec<_>>(),
                "picks_per_hour": results.iter().map(|t| t.picks_per_hour).collect::<Vec<_>>(),
                "attempts": results.iter().map(|t| t.attempts).collect::<Vec<_>>(),
                "template_updates": results.iter().map(|t| t.updates).collect::<Vec<_>>(),
                "first_attempt_frame": results.iter().map(|t| t.first_attempt_frame).collect::<Vec<_>>(),
                "threshold": results.iter().map(|t| t.threshold).collect::<Vec<_>>(),
                "z_from_stereo": results.iter().map(|t| t.heights[0]).collect::<Vec<_>>(),
                "z_loose": results.iter().map(|t| t.heights[1]).collect::<Vec<_>>(),
                "z_fallback": results.iter().map(|t| t.heights[2]).collect::<Vec<_>>(),
                "tilt_refusals": results.iter().map(|t| t.heights[3]).collect::<Vec<_>>(),
                "leaning_refusals": results.iter().map(|t| t.heights[4]).collect::<Vec<_>>(),
                "floor_refusals": results.iter().map(|t| t.heights[5]).collect::<Vec<_>>(),
                "depth_ms_per_attempt": results.iter().map(|t| t.depth_ms_per_attempt).collect::<Vec<_>>(),
                "score_per_cycle_first_trial": results.first().map(|t| t.cycles.clone()),
            }));
            if let Some(first) = results.first() {
                panel.series.push((strategy.to_string(), first.cycles.clone()));
            }
        }
        plotted.push(panel);
    }
    let plot = PLOT;
    plots::score_per_cycle(&args.common.out.join(plot), &plotted)?;
    let command = command_line();
    // Described from the settings a trial runs with, not from the flags
    // (the condition and the strategy do not enter the description).
    let described =
        trial_config(args, &url, "", api::UpdateStrategyName::Cem, args.common.seed, nuts, &records);
    let (loop_kind, z) =
        (picking_describe::loop_kind(args.paper_loop, &described), picking_describe::heights(&described));
    let cup = format!("a suction cup that gives {} mm, {z}", args.cup_travel_mm);
    let md = format!(
        "# Picking trials (Tables 2–7)\n\n`{command}`\n\n{trials} trials × {nuts} nuts per condition and strategy, {mode_text}, {loop_kind}, {cup}; \
         mean ± sd over trials. Picks per hour: sensing + computation as measured + robot time from the simulated arm's motion model.\n\n{table}"
    );
    print!("{md}");
    write(&args.common.out, "picking.md", &md)?;
    let doc = json!({
        "command": command, "trials": trials, "nuts": nuts, "mode": args.mode, "refine_strategy": args.refine_strategy,
        "style": args.style.name(),
        "paper_loop": args.paper_loop, "fixed_seal": args.fixed_seal, "seal_margin": args.seal_margin,
        "calibrate_threshold": args.calibrates_threshold(),
        "cup_travel_mm": args.cup_travel_mm, "past_edge_px": args.past_edge_px, "past_edge_px_after_sweeps": described.pick.past_edge_px_after_sweeps, "sweeps_restart_on_pick": args.sweeps_restart_on_pick, "sweep_edge_inward": args.sweep_edge_inward, "stuck_until_changed": args.stuck_until_changed, "stir_unmoved": args.stir_unmoved, "stir_at_raised": described.stereo.enabled && described.stereo.stir_at_raised, "min_box_confidence": args.min_box_confidence.unwrap_or(cell::pick::PickSettings::default().min_box_confidence), "halt_after_failures": described.pick.halt_after_failures, "min_seal_after_sweeps": args.min_seal_after_sweeps, "min_template_symmetry": described.pick.min_template_symmetry(), "search_after_passed_over": described.pick.search_after_passed_over,
        "wait_below_reference_share": args.wait_below_reference_share,
        "sweep_aims_from_search": args.sweep_aims_from_search,
        "sweep_aims_from_search_after": args.sweep_aims_from_search_after,
        "box_order": args.box_order,
        "stereo": args.stereo,
        "rows": rows, "plot": plot,
    });
    write(&args.common.out, "picking.json", &serde_json::to_string_pretty(&doc)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_are_grouped_by_condition_in_row_order() {
        let doc = json!({"rows": [
            {"condition": "poses", "strategy": "cem", "score_per_cycle_first_trial": [[0.9, true], [null, false]]},
            {"condition": "overlap", "strategy": "cem", "score_per_cycle_first_trial": [[0.8, false]]},
            {"condition": "poses", "strategy": "linear:150", "score_per_cycle_first_trial": null},
        ]});
        let panels = plots::picking_panels(&doc).expect("panels");
        let titles: Vec<&str> = panels.iter().map(|p| p.title.as_str()).collect();
        assert_eq!(titles, ["poses", "overlap"]);
        assert_eq!(panels[0].series.len(), 2);
        assert_eq!(panels[0].series[0].1[0], (0.9, true));
        assert!(panels[0].series[0].1[1].0.is_nan(), "null (a NaN score) reads back as NaN");
        assert!(panels[0].series[1].1.is_empty());
        assert!(plots::picking_panels(&json!({"rows": [{"strategy": "cem"}]})).is_err());
        assert!(plots::picking_panels(&json!({})).is_err());
    }

    /// `eval picking`'s arguments parsed from `flags`.
    fn try_parse_picking(flags: &[&str]) -> Result<PickingArgs, clap::Error> {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            picking: PickingArgs,
        }
        let argv = std::iter::once("picking").chain(flags.iter().copied());
        <Cli as clap::Parser>::try_parse_from(argv).map(|cli| cli.picking)
    }

    fn parse_picking(flags: &[&str]) -> PickingArgs {
        try_parse_picking(flags).expect("parses")
    }

    #[test]
    fn the_sweep_flags_default_to_the_cells_defaults_and_take_false_for_the_old_rows() {
        let parse = |flags: &[&str]| {
            let args = parse_picking(flags);
            (args.sweeps_restart_on_pick, args.sweep_edge_inward)
        };
        let cell = cell::pick::config::PickSettings::default();
        assert_eq!(parse(&[]), (cell.sweeps_restart_on_pick, cell.sweep_edge_inward));
        assert_eq!(parse(&[]), (true, true));
        assert_eq!(
            parse(&["--sweeps-restart-on-pick", "--sweep-edge-inward"]),
            (true, true),
            "bare, as before"
        );
        assert_eq!(
            parse(&["--sweeps-restart-on-pick", "false", "--sweep-edge-inward", "false"]),
            (false, false)
        );
        assert_eq!(parse(&["--sweeps-restart-on-pick=false", "--sweep-edge-inward"]), (false, true));
    }

    #[test]
    fn sweep_aims_from_search_defaults_to_the_cell_and_takes_false_and_an_after_count() {
        let parse = |flags: &[&str]| {
            let args = parse_picking(flags);
            (args.sweep_aims_from_search, args.sweep_aims_from_search_after)
        };
        assert_eq!(parse(&[]), (None, None), "unset: the cell's default");
        assert_eq!(parse(&["--sweep-aims-from-search"]), (Some(true), None), "bare, as the 2026-12-23 rows");
        assert_eq!(parse(&["--sweep-aims-from-search", "false"]), (Some(false), None));
        assert_eq!(
            parse(&["--sweep-aims-from-search", "--sweep-aims-from-search-after", "0"]),
            (Some(true), Some(0))
        );
        let cell = cell::pick::config::PickSettings::default();
        assert!(cell.sweep_aims_from_search);
        assert_eq!(cell.sweep_aims_from_search_after, 3);
    }

    #[test]
    fn box_order_defaults_to_the_cell_and_takes_match_times_confidence() {
        use cell::pick::BoxOrder;
        assert_eq!(parse_picking(&[]).box_order, None, "unset: the cell's default");
        assert_eq!(cell::pick::config::PickSettings::default().box_order, BoxOrder::Match);
        let args = parse_picking(&["--box-order", "match-times-confidence"]);
        assert_eq!(args.box_order, Some(BoxOrder::MatchTimesConfidence));
        assert!(try_parse_picking(&["--box-order", "confidence"]).is_err(), "not an order");
    }

    #[test]
    fn stereo_flags_set_only_what_they_name_on_the_cells_stereo_section() {
        let shipped = cell::stereo::StereoSection::default();
        let applied = |flags: &[&str]| {
            let mut stereo = shipped.clone();
            parse_picking(flags).stereo_flags.apply(&mut stereo);
            stereo
        };
        assert_eq!(applied(&[]), shipped, "no flag: the cell's defaults");
        let set = applied(&[
            "--max-tilt-deg",
            "25",
            "--prefer-top-within",
            "0",
            "--stereo-fallback",
            "skip",
            "--stereo-lowest-mm",
            "-4",
            "--pass-over-floor",
            "false",
        ]);
        assert_eq!((set.max_tilt_deg, set.prefer_top_within), (25.0, 0.0));
        assert_ne!(shipped.prefer_top_within, 0.0, "so that the flag changed it");
        assert_eq!(set.fallback, cell::stereo::HeightFallback::Skip);
        assert_eq!(set.lowest_mm, -4.0);
        assert!(!set.pass_over_floor);
        assert_eq!(set.min_raised_depth_score, shipped.min_raised_depth_score, "not named: kept");
        assert!(try_parse_picking(&["--stereo-fallback", "hover"]).is_err(), "not a fallback");
    }
}
