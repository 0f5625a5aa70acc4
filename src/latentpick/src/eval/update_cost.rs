//! `latentpick eval update-cost`: time per template update, linear search
//! against CEM (Table 1).

use std::time::Instant;

use anyhow::Context;
use clap::Args;
use engine::{FrameView, TemplateSpec, UpdateParams, UpdateStrategy};
use serde_json::json;
use sim::scene::Preset;

use super::{command_line, eval_scene, load_engine, mean_sd, write, CommonArgs};

/// `latentpick eval update-cost` flags.
#[derive(Debug, Clone, Args)]
pub struct UpdateCostArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Scene condition of the frames.
    #[arg(long, default_value = "lighting", value_parser = crate::simulate::parse_preset)]
    pub condition: Preset,
}

/// Times every strategy on the same frames and writes the table and JSON.
pub fn run(args: &UpdateCostArgs) -> anyhow::Result<()> {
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
    let command = command_line();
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
