//! `latentpick sim …`: render simulated bin scenes and their ground truth.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};
use serde_json::{json, Value};
use sim::camera::Camera;
use sim::look::Style;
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
    /// Side of the crops around grasp points (at the templates' scale).
    #[arg(long, default_value_t = 64)]
    crop_size: usize,
    /// How scenes are rendered: paper (the presets' overhead look),
    /// randomized (the training style), held_out or held_out_5 (the
    /// held-out families: never train on them).
    #[arg(long, default_value = "paper", value_parser = parse_style)]
    style: Style,
    /// Nuts per scene; styled scenes draw 10–35 from their seed when unset,
    /// paper scenes have 25.
    #[arg(long)]
    nuts: Option<usize>,
    /// Scenes rendered at once (default: the machine's cores).
    #[arg(long)]
    jobs: Option<usize>,
}

/// Arguments of `latentpick sim render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Condition: poses, overlap, lighting, coins, washers or stacked.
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
    /// How the scene is rendered: paper, randomized, held_out or held_out_5.
    #[arg(long, default_value = "paper", value_parser = parse_style)]
    style: Style,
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

/// Parses a style name for clap.
pub fn parse_style(name: &str) -> Result<Style, String> {
    Style::parse(name)
}

/// The configuration of export scene `seed` of `preset` in `style`: paper
/// scenes as the presets make them; styled scenes with `nuts`, or 10–35
/// nuts drawn from the seed.
pub fn export_config(preset: Preset, style: Style, seed: u64, nuts: Option<usize>) -> SceneConfig {
    let drawn = 10 + (seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 32) as usize % 26;
    let nuts = nuts.unwrap_or(if style == Style::Paper { 25 } else { drawn });
    SceneConfig { nuts, ..SceneConfig::styled(preset, style, seed) }
}

/// A file stem naming a scene: `<preset>_<seed>`, with the style in front
/// when it is not the paper's.
pub fn scene_stem(config: &SceneConfig) -> String {
    match config.style {
        Style::Paper => format!("{}_{:05}", config.preset.name(), config.seed),
        style => format!("{}_{}_{:06}", style.name(), config.preset.name(), config.seed),
    }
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

/// A scene's truth file: its settings, its camera and every part's truth.
pub fn scene_json(scene: &Scene, truth: &[PartTruth]) -> Value {
    let config = &scene.config;
    let camera = match scene.camera() {
        Camera::Overhead { ppm } => json!({"model": "overhead", "pixels_per_mm": ppm}),
        Camera::Pinhole(c) => json!({
            "model": "pinhole",
            "position_mm": [c.position.x, c.position.y, c.position.z],
            "axes": c.axes.map(|a| [a.x, a.y, a.z]),
            "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "k1": c.k1, "k2": c.k2,
        }),
    };
    let centre = (config.width as f64 / 2.0, config.height as f64 / 2.0);
    json!({
        "preset": config.preset.name(),
        "style": config.style.name(),
        "seed": config.seed,
        "width": config.width,
        "height": config.height,
        "pixels_per_mm": scene.camera().pixels_per_mm_at(centre.0, centre.1, 0.0),
        "camera": camera,
        "floor": scene.look.as_ref().map(|l| format!("{:?}", l.floor.family)),
        "parts": truth.iter().map(truth_json).collect::<Vec<_>>(),
    })
}

fn write_json(path: &std::path::Path, value: &Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising the truth")?;
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// What one exported scene added.
#[derive(Default)]
struct Exported {
    crops: usize,
    labelled: usize,
}

fn export_one(config: SceneConfig, args: &ExportArgs, dirs: &[PathBuf; 4]) -> anyhow::Result<Exported> {
    let [images, labels, crops_dir, scenes] = dirs;
    let scene = Scene::generate(config);
    let frame = render(&scene);
    let truth = ground_truth(&scene, &frame);
    let stem = scene_stem(&config);
    let (w, h) = (frame.width as u32, frame.height as u32);
    let lines = sim::export::yolo_labels(&truth, frame.width, frame.height);
    std::fs::write(labels.join(format!("{stem}.txt")), lines.join("\n") + "\n")
        .with_context(|| format!("cannot write labels of {stem}"))?;
    let mut done = Exported { labelled: lines.len(), crops: 0 };
    for crop in sim::export::template_crops(&scene, &frame, &truth, args.crop_size) {
        let side = crop.size as u32;
        let image = image::GrayImage::from_raw(side, side, crop.pixels).context("crop size")?;
        image.save(crops_dir.join(format!("{stem}_{:03}.png", crop.index)))?;
        done.crops += 1;
    }
    write_json(&scenes.join(format!("{stem}.json")), &scene_json(&scene, &truth))?;
    let rgb = image::RgbImage::from_raw(w, h, frame.rgb).context("frame size")?;
    rgb.save(images.join(format!("{stem}.png")))?;
    Ok(done)
}

fn export(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.crop_size >= 8, "crops must be at least 8 pixels");
    let dirs = ["images", "labels", "crops", "scenes"].map(|d| args.out.join(d));
    for dir in &dirs {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let configs: Vec<SceneConfig> = args
        .presets
        .iter()
        .flat_map(|&p| (0..args.count).map(move |k| (p, k)))
        .map(|(preset, k)| export_config(preset, args.style, args.seed + k, args.nuts))
        .collect();
    let total = configs.len();
    let jobs =
        args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let progress = std::sync::Mutex::new((0usize, Exported::default()));
    std::thread::scope(|s| -> anyhow::Result<()> {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                s.spawn(|| -> anyhow::Result<()> {
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&config) = configs.get(i) else { return Ok(()) };
                        let one = export_one(config, args, &dirs)?;
                        let mut p = progress.lock().map_err(|_| anyhow::anyhow!("a worker panicked"))?;
                        p.0 += 1;
                        p.1.crops += one.crops;
                        p.1.labelled += one.labelled;
                        eprint!(
                            "\rexporting scenes: {}/{total}, {} crops, {} labelled nuts",
                            p.0, p.1.crops, p.1.labelled
                        );
                    }
                })
            })
            .collect();
        for w in workers {
            w.join().map_err(|_| anyhow::anyhow!("an export worker panicked"))??;
        }
        Ok(())
    })?;
    eprintln!();
    let done = progress.into_inner().map_err(|_| anyhow::anyhow!("a worker panicked"))?.1;
    println!(
        "{total} scenes, {} labelled nuts, {} crops -> {}",
        done.labelled,
        done.crops,
        args.out.display()
    );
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
        ..SceneConfig::styled(args.preset, args.style, args.seed)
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
        write_json(path, &scene_json(&scene, &truth))?;
    }
    Ok(())
}
