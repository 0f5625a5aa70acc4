//! `latentpick sim …`: render simulated bin scenes and their ground truth.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};
use serde_json::{json, Value};
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::{ground_truth, PartTruth};

/// `latentpick sim` subcommands.
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Render one scene to a PNG, with its ground truth as JSON.
    Render(RenderArgs),
    /// Write data sets: YOLO frames and labels, grasp-centred crops, scene truth files.
    Export(ExportArgs),
}

/// Arguments of `latentpick sim export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Conditions to draw scenes from, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "poses,overlap,lighting", value_parser = parse_preset)]
    presets: Vec<Preset>,
    /// First seed; scene k of each preset uses seed `seed + k`.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scenes per preset.
    #[arg(long, default_value_t = 10)]
    count: u64,
    /// Output folder: `images/`, `labels/`, `crops/` and `scenes/` go inside.
    #[arg(long)]
    out: PathBuf,
    /// Side of the crops around grasp points.
    #[arg(long, default_value_t = 64)]
    crop_size: usize,
}

/// Arguments of `latentpick sim render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Condition: poses, overlap, lighting, coins or washers.
    #[arg(long, default_value = "poses", value_parser = parse_preset)]
    preset: Preset,
    /// Seed of the scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Image width (the workspace is the same at every size).
    #[arg(long, default_value_t = 640)]
    width: usize,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: usize,
    /// Number of nuts.
    #[arg(long, default_value_t = 25)]
    nuts: usize,
    /// The rendered frame (PNG).
    #[arg(long, default_value = "scene.png")]
    out: PathBuf,
    /// The ground truth (JSON); omitted when not given.
    #[arg(long)]
    truth: Option<PathBuf>,
}

/// Parses a preset name for clap.
pub fn parse_preset(name: &str) -> Result<Preset, String> {
    Preset::from_name(name).ok_or_else(|| {
        let names: Vec<_> = Preset::ALL.iter().map(|p| p.name()).collect();
        format!("unknown preset {name:?}: use one of {}", names.join(", "))
    })
}

/// Runs a `sim` subcommand.
pub fn run(command: &SimCommand) -> anyhow::Result<()> {
    match command {
        SimCommand::Render(args) => render_one(args),
        SimCommand::Export(args) => export(args),
    }
}

fn truth_json(t: &PartTruth) -> Value {
    json!({
        "index": t.index,
        "class": t.class.name(),
        "position_mm": t.position_mm,
        "yaw_deg": t.yaw_deg,
        "tilt_deg": t.tilt_deg,
        "tilt_axis_deg": t.tilt_axis_deg,
        "visible_box_xyxy": t.visible_box,
        "visible_pixels": t.visible_pixels,
        "silhouette_pixels": t.silhouette_pixels,
        "visible_fraction": t.visible_fraction,
        "top_most": t.top_most,
        "grasp_px": t.grasp_px,
        "grasp_mm": t.grasp_mm,
        "graspable": t.graspable,
    })
}

fn scene_json(config: &SceneConfig, truth: &[PartTruth]) -> Value {
    json!({
        "preset": config.preset.name(),
        "seed": config.seed,
        "width": config.width,
        "height": config.height,
        "pixels_per_mm": config.pixels_per_mm(),
        "parts": truth.iter().map(truth_json).collect::<Vec<_>>(),
    })
}

fn write_json(path: &std::path::Path, value: &Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising the truth")?;
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn export(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.crop_size >= 8, "crops must be at least 8 pixels");
    let dirs = ["images", "labels", "crops", "scenes"].map(|d| args.out.join(d));
    for dir in &dirs {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let [images, labels, crops_dir, scenes] = &dirs;
    let total = args.presets.len() as u64 * args.count;
    let (mut done, mut crops, mut labelled) = (0u64, 0usize, 0usize);
    for &preset in &args.presets {
        for k in 0..args.count {
            let config = SceneConfig::new(preset, args.seed + k);
            let scene = Scene::generate(config);
            let frame = render(&scene);
            let truth = ground_truth(&scene, &frame);
            let stem = format!("{}_{:05}", preset.name(), config.seed);
            let (w, h) = (frame.width as u32, frame.height as u32);
            let lines = sim::export::yolo_labels(&truth, frame.width, frame.height);
            labelled += lines.len();
            std::fs::write(labels.join(format!("{stem}.txt")), lines.join("\n") + "\n")
                .with_context(|| format!("cannot write labels of {stem}"))?;
            for crop in sim::export::grasp_crops(&frame, &truth, args.crop_size) {
                let side = crop.size as u32;
                let image = image::GrayImage::from_raw(side, side, crop.pixels).context("crop size")?;
                image.save(crops_dir.join(format!("{stem}_{:03}.png", crop.index)))?;
                crops += 1;
            }
            write_json(&scenes.join(format!("{stem}.json")), &scene_json(&config, &truth))?;
            let rgb = image::RgbImage::from_raw(w, h, frame.rgb).context("frame size")?;
            rgb.save(images.join(format!("{stem}.png")))?;
            done += 1;
            eprint!("\rexporting scenes: {done}/{total}, {crops} crops, {labelled} labelled nuts");
        }
    }
    eprintln!();
    println!("{total} scenes, {labelled} labelled nuts, {crops} crops -> {}", args.out.display());
    Ok(())
}

fn render_one(args: &RenderArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (64..=4096).contains(&args.width) && (64..=4096).contains(&args.height),
        "image sides must be between 64 and 4096 pixels"
    );
    let config = SceneConfig {
        width: args.width,
        height: args.height,
        nuts: args.nuts,
        ..SceneConfig::new(args.preset, args.seed)
    };
    let started = Instant::now();
    let scene = Scene::generate(config);
    let frame = render(&scene);
    let elapsed = started.elapsed();
    let truth = ground_truth(&scene, &frame);
    let image = image::RgbImage::from_raw(frame.width as u32, frame.height as u32, frame.rgb)
        .context("frame size")?;
    image.save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    let graspable = truth.iter().filter(|t| t.graspable).count();
    println!(
        "{} seed {}: {} parts ({} graspable nuts), {}x{}, rendered in {:.0} ms -> {}",
        args.preset.name(),
        args.seed,
        truth.len(),
        graspable,
        args.width,
        args.height,
        elapsed.as_secs_f64() * 1e3,
        args.out.display()
    );
    if let Some(path) = &args.truth {
        write_json(path, &scene_json(&config, &truth))?;
    }
    Ok(())
}
