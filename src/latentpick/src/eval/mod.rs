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
//! - `search` (Figs. 9–10): one CEM search on one frame, step by step: the
//!   trajectory of the sampling distribution in latent space and the
//!   template decoded from its mean at each step, with that template's score.
//! - `generalization`: AP in the styles trained on and in styles never seen.
//! - `depth`: depth at graspable nuts from the simulated stereo pair.
//!
//! Scenes use seeds from 200 000 on, away from every training (0–69) and
//! held-out (100 000–100 019) seed of the shipped models.

mod depth;
mod detection;
mod generalization;
mod picking;
mod picking_describe;
mod picking_stereo;
mod plots;
mod search;
mod update_cost;

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use engine::Engine;
use kernels::boxes::BBox;
use sim::parts::PartClass;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::{ground_truth, PartTruth, MAX_GRASP_TILT_DEG};
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

pub use depth::DepthArgs;
pub use detection::DetectionArgs;
pub use generalization::GeneralizationArgs;
pub use picking::PickingArgs;
pub use search::SearchArgs;
pub use update_cost::UpdateCostArgs;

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
    /// One CEM search step by step: latent trajectory and decoded templates (Figs. 9–10).
    Search(SearchArgs),
    /// AP in style and out of style: the paper and randomized styles we
    /// train on, our held-out style and another renderer's scenes.
    Generalization(GeneralizationArgs),
    /// Depth at graspable nuts from the simulated stereo pair, against truth.
    Depth(DepthArgs),
}

/// The stereo depth match's ring, as `eval depth` and `eval picking` take it.
#[derive(Debug, Clone, Args)]
pub struct RingArgs {
    /// The grasp ring's outer radius, mm (`stereo.ring_outer_mm`; unset:
    /// the cell's default).
    #[arg(long)]
    pub ring_outer_mm: Option<f64>,
    /// Least margin of the best match over one more than 2 px away
    /// (`stereo.min_uniqueness`; unset: the cell's default).
    #[arg(long)]
    pub min_uniqueness: Option<f32>,
    /// A second ring's outer radius, mm, matched where the first gives no
    /// depth (`stereo.retry_ring_outer_mm`; 0: off; unset: the cell's default).
    #[arg(long)]
    pub retry_ring_outer_mm: Option<f64>,
}

impl RingArgs {
    /// Sets the flags given on the cell's `[stereo]` section.
    pub fn apply(&self, stereo: &mut cell::stereo::StereoSection) {
        stereo.ring_outer_mm = self.ring_outer_mm.unwrap_or(stereo.ring_outer_mm);
        stereo.min_uniqueness = self.min_uniqueness.unwrap_or(stereo.min_uniqueness);
        stereo.retry_ring_outer_mm = self.retry_ring_outer_mm.unwrap_or(stereo.retry_ring_outer_mm);
    }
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

/// Runs an `eval` subcommand.
pub fn run(command: &EvalCommand) -> anyhow::Result<()> {
    match command {
        EvalCommand::Detection(a) => detection::run(a),
        EvalCommand::UpdateCost(a) => update_cost::run(a),
        EvalCommand::Search(a) => search::run(a),
        EvalCommand::Generalization(a) => generalization::run(a),
        EvalCommand::Depth(a) => depth::run(a),
        EvalCommand::Picking(a) => {
            server::init_logging_with_default("text", "error");
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(picking::run(a))
        }
    }
}

/// Whether a style is one the models were trained on (the paper presets
/// and `randomized`); every other style is held out.
fn in_style(style: &str) -> bool {
    matches!(style, "paper" | "randomized")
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

/// The shipped models (or `--models`), loaded once.
fn load_engine(common: &CommonArgs) -> anyhow::Result<Engine> {
    let dir = common.models.clone().unwrap_or_else(default_models_dir);
    let models = Models::load(&dir, SessionOptions::default()).context("loading the models")?;
    Ok(Engine::new(models))
}

/// Writes `text` to `out/name`, creating `out`.
fn write(out: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join(name);
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// A scene rendered, with its graspable nuts' visible boxes.
struct EvalScene {
    rgb: Vec<u8>,
    width: usize,
    height: usize,
    truth: Vec<BBox>,
    /// Every other visible part's box and why it is not a graspable nut.
    others: Vec<(BBox, NotGraspable)>,
    /// Frame pixels per template pixel, as a cell's calibration gives it:
    /// the camera's pixels per millimetre on the table at the frame's
    /// centre over the templates' ([`sim::export::TEMPLATE_PIXELS_PER_MM`]).
    scale: f32,
}

/// What the evaluation needs of one part's truth.
struct TruthRow {
    class: PartClass,
    graspable: bool,
    top_most: bool,
    tilt_deg: f64,
    visible_box: Option<[usize; 4]>,
}

impl From<&PartTruth> for TruthRow {
    fn from(t: &PartTruth) -> Self {
        Self {
            class: t.class,
            graspable: t.graspable,
            top_most: t.top_most,
            tilt_deg: t.tilt_deg,
            visible_box: t.visible_box,
        }
    }
}

/// Why a visible part is not in the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NotGraspable {
    /// A coin (a distractor).
    Coin,
    /// A washer (a distractor).
    Washer,
    /// A nut with another part over it within the cup's reach.
    Covered,
    /// A nut tilted past the gripper's limit.
    Tilted,
    /// A nut hidden below the visible share the rule asks for.
    Hidden,
}

impl NotGraspable {
    /// The reason as the tables print it.
    fn label(self) -> &'static str {
        match self {
            NotGraspable::Coin => "coin",
            NotGraspable::Washer => "washer",
            NotGraspable::Covered => "nut, covered at its grasp point",
            NotGraspable::Tilted => "nut, tilted too far",
            NotGraspable::Hidden => "nut, too little visible",
        }
    }

    /// Why `truth`'s part is not graspable; `None` when it is.
    fn of(truth: &TruthRow) -> Option<Self> {
        if truth.graspable {
            return None;
        }
        Some(match truth.class {
            PartClass::Coin => NotGraspable::Coin,
            PartClass::Washer => NotGraspable::Washer,
            PartClass::Nut if !truth.top_most => NotGraspable::Covered,
            PartClass::Nut if truth.tilt_deg > MAX_GRASP_TILT_DEG => NotGraspable::Tilted,
            PartClass::Nut => NotGraspable::Hidden,
        })
    }
}

/// Generates and renders the paper-style scene of `preset` and `seed`.
fn eval_scene(preset: Preset, seed: u64) -> EvalScene {
    EvalScene::generate(SceneConfig::new(preset, seed))
}

impl EvalScene {
    /// Generates and renders the scene `config` describes, in its style.
    fn generate(config: SceneConfig) -> EvalScene {
        let scene = Scene::generate(config);
        let rendered = render(&scene);
        let rows: Vec<TruthRow> = ground_truth(&scene, &rendered).iter().map(TruthRow::from).collect();
        let (cx, cy) = (rendered.width as f64 / 2.0, rendered.height as f64 / 2.0);
        let ppm = scene.camera().pixels_per_mm_at(cx, cy, 0.0);
        Self::from_rows(rendered.rgb, rendered.width, rendered.height, &rows, ppm)
    }

    fn from_rows(rgb: Vec<u8>, width: usize, height: usize, rows: &[TruthRow], ppm: f64) -> EvalScene {
        let (mut truth, mut others) = (Vec::new(), Vec::new());
        for part in rows {
            let Some([x1, y1, x2, y2]) = part.visible_box else { continue };
            let bbox = BBox::new(x1 as f32, y1 as f32, x2 as f32, y2 as f32);
            match NotGraspable::of(part) {
                None => truth.push(bbox),
                Some(reason) => others.push((bbox, reason)),
            }
        }
        let scale = (ppm / sim::export::TEMPLATE_PIXELS_PER_MM) as f32;
        EvalScene { rgb, width, height, truth, others, scale }
    }

    /// A committed scene: `stem.png` and its truth `stem.json`, in the
    /// schema `latentpick sim export` writes (`models/blender_bins.py`
    /// writes it too).
    fn load(png: &Path) -> anyhow::Result<EvalScene> {
        let json_path = png.with_extension("json");
        let text = std::fs::read_to_string(&json_path)
            .with_context(|| format!("cannot read {}", json_path.display()))?;
        let doc: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{} is not JSON", json_path.display()))?;
        let image = image::open(png).with_context(|| format!("cannot read {}", png.display()))?.to_rgb8();
        let (width, height) = (image.width() as usize, image.height() as usize);
        let ppm = doc["pixels_per_mm"].as_f64().context("truth without pixels_per_mm")?;
        let parts = doc["parts"].as_array().context("truth without parts")?;
        let rows = parts
            .iter()
            .map(|p| {
                let class = match p["class"].as_str() {
                    Some("nut") => PartClass::Nut,
                    Some("coin") => PartClass::Coin,
                    Some("washer") => PartClass::Washer,
                    other => anyhow::bail!("{}: unknown class {other:?}", json_path.display()),
                };
                let visible_box = p["visible_box_xyxy"].as_array().and_then(|b| {
                    let v: Vec<usize> = b.iter().filter_map(|x| x.as_u64().map(|x| x as usize)).collect();
                    (v.len() == 4).then(|| [v[0], v[1], v[2], v[3]])
                });
                Ok(TruthRow {
                    class,
                    graspable: p["graspable"].as_bool().unwrap_or(false),
                    top_most: p["top_most"].as_bool().unwrap_or(false),
                    tilt_deg: p["tilt_deg"].as_f64().unwrap_or(90.0),
                    visible_box,
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Self::from_rows(image.into_raw(), width, height, &rows, ppm))
    }
}

impl EvalScene {
    /// What a box that matches no graspable nut (IoU ≤ 0.5) lies on, as a
    /// label: the other part it overlaps best at IoU > 0.3, or "no single
    /// part". `None` for a box on a graspable nut.
    fn false_positive_reason(&self, bbox: &BBox) -> Option<&'static str> {
        if self.truth.iter().any(|t| bbox.iou(t) > 0.5) {
            return None;
        }
        let best = self.others.iter().map(|(b, why)| (bbox.iou(b), *why)).max_by(|a, b| a.0.total_cmp(&b.0));
        Some(best.filter(|(iou, _)| *iou > 0.3).map_or("no single part", |(_, why)| why.label()))
    }

    /// Whether `bbox` overlaps the visible box of a coin or a washer: the
    /// out-of-training parts whose neighbourhood can blind YOLO to a nut.
    fn touches_distractor(&self, bbox: &BBox) -> bool {
        self.others.iter().any(|(b, why)| {
            matches!(why, NotGraspable::Coin | NotGraspable::Washer) && bbox.intersection(b).is_some()
        })
    }
}

/// How this process was started, as the results record it.
fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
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

    /// Every graspable nut's own box is no false positive; a coin's box is
    /// a coin; a box far from every part lies on no single part.
    #[test]
    fn false_positives_are_told_by_what_they_lie_on() {
        let scene = eval_scene(Preset::Coins, 200_000);
        assert!(!scene.truth.is_empty());
        for t in &scene.truth {
            assert_eq!(scene.false_positive_reason(t), None);
        }
        let coins: Vec<&BBox> =
            scene.others.iter().filter(|(_, why)| *why == NotGraspable::Coin).map(|(b, _)| b).collect();
        assert_eq!(coins.len(), 2, "the coins preset places two coins");
        for coin in coins.iter().filter(|c| scene.truth.iter().all(|t| c.iou(t) <= 0.5)) {
            assert_eq!(scene.false_positive_reason(coin), Some("coin"));
        }
        let nowhere = BBox::new(-500.0, -500.0, -450.0, -450.0);
        assert_eq!(scene.false_positive_reason(&nowhere), Some("no single part"));
        assert!(!scene.touches_distractor(&nowhere));
        assert!(coins.iter().all(|c| scene.touches_distractor(c)));
        // Seed 200 006 has a graspable nut lying on a coin, among nuts
        // that touch none.
        let scene = eval_scene(Preset::Coins, 200_006);
        assert!(scene.truth.iter().any(|t| scene.touches_distractor(t)));
        assert!(scene.truth.iter().any(|t| !scene.touches_distractor(t)));
        // Each other part has one reason, and ungraspable nuts are among them.
        assert!(scene.others.iter().any(|(_, why)| matches!(
            why,
            NotGraspable::Covered | NotGraspable::Tilted | NotGraspable::Hidden
        )));
    }
}
