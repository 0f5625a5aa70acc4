//! `latentpick eval generalization`: detection AP in the styles the models
//! were trained on and in styles they never saw.
//!
//! Conditions, each with coins and with washers (`--presets`: other
//! presets, such as the crowded `clustered` bins, in the simulator's styles):
//! - in style: the paper presets (`paper`) and the randomized style
//!   (`randomized`), both generated on other seeds than training's;
//! - out of style: our held-out family (`held_out`: a machine-vision dome,
//!   pale felt and chipped safety-painted steel floors, mirror-polished
//!   stainless nuts, a bright soft-focus camera; see `sim::look`), never
//!   trained on, the fifth held-out family (`held_out_5`: fluorescent
//!   tubes, spangled galvanised sheet and stained concrete, bead-blasted
//!   nuts, a steep tone curve with strong sharpening), never trained,
//!   tuned or chosen on, and
//!   scenes from another renderer (`blender`: Cycles path tracing, rigid-body
//!   piles, committed under `models/eval/blender/` by
//!   `models/blender_bins.py`).
//!
//! Methods: YOLO alone (accepting at confidence 0.5, the paper's protocol),
//! YOLO's every proposal (confidence ≥ 0.1, a detector's usual AP: how well
//! it ranks, whatever its confidence scale), reconstruction, the hybrid
//! (CEM warm start), the hybrid's boxes ranked by match score × YOLO's
//! confidence, the hybrid at the threshold a cell calibrates from the
//! scene's own best match (`cell::threshold`), and the hybrid with extra
//! proposals from the peaks of a full-frame template search. Every frame is matched at the
//! scale its camera gives (pixels per millimetre on the table, as a cell's
//! calibration measures it, over the templates').

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use engine::{FrameView, PeakProposals, RefineOutcome, RefineParams, RefineStrategy, RefinedDetection};
use kernels::ap::{ap_ceiling, average_precision, ImageResult};
use kernels::boxes::BBox;
use serde_json::json;
use sim::look::Style;
use sim::scene::{Preset, SceneConfig};

use super::{command_line, in_style, load_engine, mean_sd, write, CommonArgs, EvalScene, NotGraspable};

/// `latentpick eval generalization` flags.
#[derive(Debug, Clone, Args)]
pub struct GeneralizationArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Folder of another renderer's scenes: `coins/` and `washers/`, each of
    /// PNG frames with their truth JSON beside them.
    #[arg(long, default_value = "models/eval/blender")]
    pub blender: PathBuf,
    /// Styles to evaluate (paper, randomized, held_out, held_out_5, blender).
    #[arg(long, value_delimiter = ',', default_value = "paper,randomized,held_out,held_out_5,blender")]
    pub styles: Vec<String>,
    /// Conditions (presets) to evaluate in each style: the distractor sets,
    /// or e.g. `clustered` (crowded bins; the Blender style has only coins
    /// and washers).
    #[arg(long, value_delimiter = ',', default_value = "coins,washers", value_parser = crate::simulate::parse_preset)]
    pub presets: Vec<Preset>,
    /// Seal score a template-peak proposal needs to be kept (the seal check
    /// that passes over covered nuts).
    #[arg(long, default_value_t = 0.8)]
    pub peak_seal: f32,
}

/// The methods compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Method {
    Yolo,
    /// YOLO's every proposal (confidence ≥ the proposal threshold, 0.1)
    /// ranked by its confidence: the run of [`Method::Yolo`], not cut at
    /// the accept threshold.
    YoloEveryProposal,
    Reconstruction,
    Hybrid,
    /// The hybrid's accepted boxes ranked by match score × YOLO's
    /// confidence, as `/v1/refine` ranks them by default
    /// ([`engine::Ranking::MatchTimesConfidence`]; no search of its own:
    /// it re-ranks the hybrid's, which the same seed makes the same).
    HybridTimesConfidence,
    /// The hybrid's boxes accepted at the threshold a hybrid-mode cell
    /// calibrates ([`cell::threshold::threshold_for`], from the scene's best
    /// match as a cell's first frame gives it; no search of its own).
    HybridCalibrated,
    /// Those boxes ranked by match score × YOLO's confidence: what
    /// `/v1/refine`'s default ranking gives a client that asks with the
    /// calibrated threshold.
    HybridCalibratedTimesConfidence,
    HybridWithPeaks,
}

const METHODS: [(Method, &str); 8] = [
    (Method::Yolo, "YOLO alone"),
    (Method::YoloEveryProposal, "YOLO, every proposal (confidence ≥ 0.1)"),
    (Method::Reconstruction, "reconstruction"),
    (Method::Hybrid, "hybrid (warm start)"),
    (Method::HybridTimesConfidence, "hybrid, ranked by match × confidence"),
    (Method::HybridCalibrated, "hybrid, the cell's calibrated threshold"),
    (Method::HybridCalibratedTimesConfidence, "hybrid, calibrated threshold, ranked by match × confidence"),
    (Method::HybridWithPeaks, "hybrid + template-peak proposals"),
];

/// The scenes of one condition.
fn scenes(
    args: &GeneralizationArgs,
    style: &str,
    preset: Preset,
    trials: usize,
) -> anyhow::Result<Vec<EvalScene>> {
    let seeds = (0..trials as u64).map(|t| args.common.seed + t);
    match style {
        "blender" => {
            let dir = args.blender.join(preset.name());
            let mut pngs: Vec<PathBuf> = std::fs::read_dir(&dir)
                .with_context(|| {
                    format!("cannot read {} (render it with models/blender_bins.py)", dir.display())
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "png"))
                .collect();
            pngs.sort();
            pngs.truncate(trials);
            anyhow::ensure!(!pngs.is_empty(), "no scenes in {}", dir.display());
            pngs.iter().map(|p| EvalScene::load(p)).collect()
        }
        name => {
            let style = Style::parse(name).map_err(anyhow::Error::msg)?;
            Ok(seeds.map(|seed| EvalScene::generate(SceneConfig::styled(preset, style, seed))).collect())
        }
    }
}

/// One method's figures over a condition.
#[derive(Default)]
struct Figures {
    ap: Vec<f64>,
    ms: Vec<f64>,
    pooled: Vec<ImageResult>,
    /// Accepted boxes on a coin or a washer.
    on_distractors: usize,
}

/// One accepted box.
#[derive(Clone)]
struct Accepted {
    bbox: BBox,
    score: f32,
    /// YOLO's confidence in the box (0 for a template-peak proposal).
    confidence: f32,
    /// The seal-disk ZNCC at its grasp point (re-scoring methods).
    seal: Option<f32>,
}

impl Accepted {
    fn of(d: &RefinedDetection) -> Self {
        Accepted { bbox: d.bbox, score: d.score, confidence: d.yolo_confidence, seal: d.seal_score }
    }
}

/// Runs a method with a search of its own on one scene: every refined box.
fn refine(
    engine: &engine::Engine,
    scene: &EvalScene,
    method: Method,
    seed: u64,
    peak_seal: f32,
) -> anyhow::Result<RefineOutcome> {
    let frame = FrameView::rgb(scene.width, scene.height, &scene.rgb)?;
    let strategy = match method {
        Method::Yolo | Method::YoloEveryProposal => RefineStrategy::None,
        Method::Reconstruction => RefineStrategy::Reconstruction,
        Method::Hybrid
        | Method::HybridTimesConfidence
        | Method::HybridCalibrated
        | Method::HybridCalibratedTimesConfidence
        | Method::HybridWithPeaks => RefineStrategy::CemWarm,
    };
    let peak_proposals = (method == Method::HybridWithPeaks)
        .then_some(PeakProposals { min_seal: peak_seal, ..PeakProposals::default() });
    let params =
        RefineParams { strategy, seed, scale: scene.scale, peak_proposals, ..RefineParams::default() };
    Ok(engine.refine(&frame, &params)?)
}

/// The boxes `outcome` accepts.
fn accepted(outcome: &RefineOutcome) -> Vec<Accepted> {
    outcome.accepted().into_iter().map(Accepted::of).collect()
}

/// Every box of `outcome` (YOLO's proposals; AP ranks them by score).
fn every_box(outcome: &RefineOutcome) -> Vec<Accepted> {
    outcome.detections.iter().map(Accepted::of).collect()
}

/// `boxes` scored by match × YOLO's confidence, as `/v1/refine` ranks them.
fn times_confidence(boxes: &[Accepted]) -> Vec<Accepted> {
    boxes.iter().map(|a| Accepted { score: a.score * a.confidence, ..a.clone() }).collect()
}

/// The hybrid's boxes at the threshold a hybrid-mode cell would calibrate
/// on this scene: the tuned accept threshold scaled by the scene's best
/// match over the hybrid mode's reference ([`cell::pick::Mode::default_reference`]), as a trial's first frame
/// sets it (`cell::threshold`). Boxes are scored by match, as the cell
/// ranks them.
fn calibrated(outcome: &RefineOutcome) -> Vec<Accepted> {
    let threshold = calibrated_threshold(outcome.detections.iter().filter_map(|d| d.match_score));
    outcome
        .detections
        .iter()
        .filter_map(|d| {
            d.match_score.filter(|&s| s >= threshold).map(|s| Accepted { score: s, ..Accepted::of(d) })
        })
        .collect()
}

/// The accept threshold a hybrid-mode cell calibrates from a first frame
/// whose boxes match with `scores` (the tuned threshold when none is finite).
fn calibrated_threshold(scores: impl Iterator<Item = f32>) -> f32 {
    let tuned = engine::ACCEPT_THRESHOLD;
    cell::reference::best_finite(scores).map_or(tuned, |best| {
        cell::threshold::threshold_for(best, tuned, cell::pick::Mode::Hybrid.default_reference())
    })
}

/// Runs the generalization evaluation and writes its table and JSON.
pub fn run(args: &GeneralizationArgs) -> anyhow::Result<()> {
    let trials = args.common.trials(10, 3);
    let engine = load_engine(&args.common)?;
    let mut table = String::from(
        "| condition | style | in style? | scenes | graspable nuts | YOLO alone | YOLO, every proposal | reconstruction | hybrid (warm), by match | hybrid, by match × confidence (the server's default) | hybrid, the cell's calibrated threshold | the same, by match × confidence | hybrid + peaks | proposal ceiling | hybrid − YOLO (by match / by match × confidence) | accepted on distractors (YOLO / hybrid / hybrid calibrated) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut json_rows = Vec::new();
    let mut seal_table = String::from(
        "| condition | style | accepted graspable nuts | their seal score p10 / p50 | accepted covered or tilted nuts | their seal score p50 / p90 | score − seal, graspable p90 | score − seal, covered or tilted p50 | the cell's calibrated floor, per scene |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for style in &args.styles {
        for &preset in &args.presets {
            let scenes = scenes(args, style, preset, trials)?;
            let mut figures: Vec<Figures> = METHODS.iter().map(|_| Figures::default()).collect();
            let mut ceilings = Vec::new();
            let mut graspable = 0;
            let mut seals = SealStats::default();
            for (k, scene) in scenes.iter().enumerate() {
                let seed = args.common.seed + k as u64;
                graspable += scene.truth.len();
                // The runs that the re-ranking and re-thresholding methods read.
                let (mut yolo_run, mut hybrid_run) = (None, None);
                let (mut hybrid, mut hybrid_calibrated) = (Vec::new(), Vec::new());
                for (m, (method, _)) in METHODS.iter().enumerate() {
                    let started = Instant::now();
                    let accepted = match method {
                        Method::YoloEveryProposal => yolo_run.as_ref().map(every_box).unwrap_or_default(),
                        Method::HybridTimesConfidence => times_confidence(&hybrid),
                        Method::HybridCalibrated => {
                            hybrid_calibrated = hybrid_run.as_ref().map(calibrated).unwrap_or_default();
                            hybrid_calibrated.clone()
                        }
                        Method::HybridCalibratedTimesConfidence => times_confidence(&hybrid_calibrated),
                        _ => {
                            let run = refine(&engine, scene, *method, seed, args.peak_seal)?;
                            let kept = accepted(&run);
                            match method {
                                Method::Yolo => yolo_run = Some(run),
                                Method::Hybrid => hybrid_run = Some(run),
                                _ => {}
                            }
                            kept
                        }
                    };
                    let ms = started.elapsed().as_secs_f64() * 1e3;
                    if *method == Method::Hybrid {
                        seals.note(scene, &accepted);
                        hybrid.clone_from(&accepted);
                    }
                    let detections = accepted.iter().map(|a| (a.bbox, a.score)).collect();
                    let result = ImageResult { detections, ground_truth: scene.truth.clone() };
                    let f = &mut figures[m];
                    f.on_distractors += result
                        .detections
                        .iter()
                        .filter(|(b, _)| {
                            scene.others.iter().any(|(o, why)| {
                                matches!(why, NotGraspable::Coin | NotGraspable::Washer) && b.iou(o) > 0.5
                            })
                        })
                        .count();
                    f.ap.push(
                        average_precision(std::slice::from_ref(&result), 0.5).map_or(f64::NAN, |c| c.ap),
                    );
                    f.ms.push(ms);
                    f.pooled.push(result);
                }
                ceilings.push(yolo_run.as_ref().map_or(f64::NAN, |run| ceiling(scene, run)));
                eprintln!("{style} {} scene {}/{} done", preset.name(), k + 1, scenes.len());
            }
            let cell = |f: &Figures| {
                let (m, sd) = mean_sd(&f.ap);
                format!("{m:.3} ± {sd:.3}")
            };
            let means: Vec<f64> = figures.iter().map(|f| mean_sd(&f.ap).0).collect();
            let (ceiling_mean, _) = mean_sd(&ceilings);
            table.push_str(&format!(
                "| {} | {style} | {} | {} | {graspable} | {} | {} | {} | {} | {} | {} | {} | {} | {ceiling_mean:.3} | {:+.3} / {:+.3} | {} / {} / {} |\n",
                preset.name(),
                if in_style(style) { "yes" } else { "**no**" },
                scenes.len(),
                cell(&figures[0]),
                cell(&figures[1]),
                cell(&figures[2]),
                cell(&figures[3]),
                cell(&figures[4]),
                cell(&figures[5]),
                cell(&figures[6]),
                cell(&figures[7]),
                means[3] - means[0],
                means[4] - means[0],
                figures[0].on_distractors,
                figures[3].on_distractors,
                figures[5].on_distractors,
            ));
            seal_table.push_str(&seals.row(preset.name(), style));
            json_rows.push(json!({
                "seal_scores_graspable": seals.graspable, "seal_scores_covered_or_tilted": seals.covered,
                "score_minus_seal_graspable": seals.graspable_gap, "score_minus_seal_covered_or_tilted": seals.covered_gap,
                "condition": preset.name(), "style": style, "in_style": in_style(style),
                "scenes": scenes.len(), "graspable_nuts": graspable,
                "proposal_ceiling": ceilings,
                "methods": METHODS.iter().zip(&figures).map(|((_, name), f)| json!({
                    "method": name, "ap": f.ap, "ap_mean": mean_sd(&f.ap).0, "ap_sd": mean_sd(&f.ap).1,
                    "pooled_ap": average_precision(&f.pooled, 0.5).map(|c| c.ap),
                    "ms_per_frame": f.ms, "accepted_on_distractors": f.on_distractors,
                })).collect::<Vec<_>>(),
            }));
        }
    }
    let command = command_line();
    let md = format!(
        "# Generalization: detection in style and out of style\n\n`{command}`\n\nAP at IoU 0.5 against the graspable nuts, mean ± sd over scenes. In style: the paper presets and the randomized style the models were trained on (other seeds). Out of style, never trained on: our fourth held-out family (`held_out`, looked at while models and options were chosen), the fifth (`held_out_5`, drawn on 2026-12-24 and first measured with the models and options as they stood then) and another renderer (Blender Cycles). Frames are matched at the scale their camera gives. The hybrid by match is the paper's ranking (and the cell's); by match × confidence keeps the same accepted boxes and orders them by their match score times YOLO's confidence, as `/v1/refine` does by default (`rank`). YOLO alone accepts at confidence 0.5, as the paper does; YOLO's every proposal is the same run not cut there (confidence ≥ 0.1), a detector's usual AP: how well it ranks, whatever its confidence scale. The hybrid at the cell's calibrated threshold accepts the hybrid's boxes at the threshold a hybrid-mode cell calibrates from its first frame (`cell::threshold`: 0.5 × the best match ÷ 0.994, the best match where 0.5 was tuned, and never under 0.3), each scene taken as a fresh bin's first frame; it ranks by match, as the cell does, and the column after it by match × confidence. The proposal ceiling is the AP a perfect re-scoring of YOLO's proposals (confidence ≥ 0.1) would reach.\n\n{table}\n## Seal scores of the hybrid's accepted boxes\n\nThe seal score (the template's ZNCC over the suction cup's disk at the grasp point) by what the box lies on: the cell's seal check must keep the first and pass over the second, in every style.\n\n{seal_table}"
    );
    print!("{md}");
    write(&args.common.out, "generalization.md", &md)?;
    let doc = json!({"command": command, "rows": json_rows});
    write(&args.common.out, "generalization.json", &serde_json::to_string_pretty(&doc)?)?;
    eprintln!("wrote generalization.md and generalization.json to {}", args.common.out.display());
    Ok(())
}

/// Margins of the calibrated seal floor ([`cell::seal`]) the table tries.
const SEAL_MARGINS: [f32; 3] = [1.0, cell::seal::DEFAULT_MARGIN, 4.0];

/// The seal scores of the hybrid's accepted boxes, by what they lie on,
/// and what the cell's calibrated floor would keep of them.
#[derive(Default)]
struct SealStats {
    graspable: Vec<f32>,
    covered: Vec<f32>,
    graspable_gap: Vec<f32>,
    covered_gap: Vec<f32>,
    /// Per margin of [`SEAL_MARGINS`]: graspable nuts at or above the
    /// scene's floor, and covered or tilted nuts below it.
    kept: [usize; 3],
    refused: [usize; 3],
}

impl SealStats {
    fn note(&mut self, scene: &EvalScene, accepted: &[Accepted]) {
        let (mut free, mut covered) = (Vec::new(), Vec::new());
        for a in accepted {
            let Some(seal) = a.seal else { continue };
            if scene.truth.iter().any(|t| a.bbox.iou(t) > 0.5) {
                free.push(seal);
                self.graspable_gap.push(a.score - seal);
            } else if scene.others.iter().any(|(o, why)| {
                matches!(why, NotGraspable::Covered | NotGraspable::Tilted) && a.bbox.iou(o) > 0.5
            }) {
                covered.push(seal);
                self.covered_gap.push(a.score - seal);
            }
        }
        // The cell calibrates on the frame's accepted candidates, whatever they lie on.
        let seals: Vec<f32> = accepted.iter().filter_map(|a| a.seal).collect();
        for (m, margin) in SEAL_MARGINS.iter().enumerate() {
            let mode =
                cell::seal::SealFloor::Calibrated { margin: *margin, at_most: cell::pick::MIN_SEAL_SCORE };
            let mut calibration = cell::seal::SealCalibration::default();
            calibration.observe(mode, &seals);
            let floor = calibration.floor(mode, &seals);
            self.kept[m] += free.iter().filter(|s| **s >= floor).count();
            self.refused[m] += covered.iter().filter(|s| **s < floor).count();
        }
        self.graspable.extend(free);
        self.covered.extend(covered);
    }

    /// What the calibrated floor keeps and refuses, per margin.
    fn floors(&self) -> String {
        SEAL_MARGINS
            .iter()
            .enumerate()
            .map(|(m, margin)| {
                format!(
                    "margin {margin}: keeps {}/{} free, refuses {}/{} covered",
                    self.kept[m],
                    self.graspable.len(),
                    self.refused[m],
                    self.covered.len()
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    fn row(&self, condition: &str, style: &str) -> String {
        let q = |v: &[f32], p: f64| quantile(v, p).map_or("–".to_string(), |x| format!("{x:.3}"));
        format!(
            "| {condition} | {style} | {} | {} / {} | {} | {} / {} | {} | {} | {} |\n",
            self.graspable.len(),
            q(&self.graspable, 0.1),
            q(&self.graspable, 0.5),
            self.covered.len(),
            q(&self.covered, 0.5),
            q(&self.covered, 0.9),
            q(&self.graspable_gap, 0.9),
            q(&self.covered_gap, 0.5),
            self.floors(),
        )
    }
}

/// The `p` quantile of `values` (nearest rank), `None` when empty.
fn quantile(values: &[f32], p: f64) -> Option<f32> {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)])
}

/// The proposal ceiling of one scene: the AP of a perfect re-scoring of
/// YOLO's proposals (`yolo`: its run, every box kept).
fn ceiling(scene: &EvalScene, yolo: &RefineOutcome) -> f64 {
    let ranked = ImageResult {
        detections: yolo.detections.iter().map(|d| (d.bbox, d.score)).collect(),
        ground_truth: scene.truth.clone(),
    };
    ap_ceiling(std::slice::from_ref(&ranked), 0.5).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A committed scene loads with its truth: boxes, reasons and scale.
    #[test]
    fn a_scene_file_loads_with_its_truth_and_scale() {
        let dir = tempfile::tempdir().expect("temp dir");
        let png = dir.path().join("0000.png");
        image::RgbImage::from_pixel(64, 48, image::Rgb([10, 20, 30])).save(&png).expect("png");
        let truth = json!({
            "pixels_per_mm": 6.8,
            "parts": [
                {"class": "nut", "graspable": true, "top_most": true, "tilt_deg": 3.0, "visible_box_xyxy": [1, 2, 11, 12]},
                {"class": "coin", "graspable": false, "top_most": true, "tilt_deg": 0.0, "visible_box_xyxy": [20, 20, 40, 40]},
                {"class": "nut", "graspable": false, "top_most": false, "tilt_deg": 0.0, "visible_box_xyxy": [30, 5, 40, 15]},
                {"class": "nut", "graspable": false, "top_most": true, "tilt_deg": 0.0, "visible_box_xyxy": null},
            ]
        });
        std::fs::write(dir.path().join("0000.json"), truth.to_string()).expect("json");
        let scene = EvalScene::load(&png).expect("loads");
        assert_eq!((scene.width, scene.height, scene.rgb.len()), (64, 48, 64 * 48 * 3));
        assert_eq!(scene.truth, vec![BBox::new(1.0, 2.0, 11.0, 12.0)]);
        let reasons: Vec<NotGraspable> = scene.others.iter().map(|(_, r)| *r).collect();
        assert_eq!(reasons, vec![NotGraspable::Coin, NotGraspable::Covered]);
        assert!((scene.scale - 2.0).abs() < 1e-6, "6.8 px/mm over the templates' 3.4");
        std::fs::write(dir.path().join("0000.json"), r#"{"parts": []}"#).expect("json");
        assert!(EvalScene::load(&png).is_err(), "no pixels_per_mm");
    }

    /// The calibrated accept threshold follows the cell's rule: the tuned
    /// 0.5 where the best box matches as well as where it was tuned, lower
    /// in proportion where every box matches worse, never under the cell's
    /// floor, and the tuned one when no score is finite.
    #[test]
    fn the_calibrated_accept_threshold_is_the_cells() {
        let reference = cell::pick::Mode::Hybrid.default_reference();
        assert!((calibrated_threshold([0.3, reference].into_iter()) - 0.5).abs() < 1e-6);
        let low = calibrated_threshold([0.2, 0.8, f32::NAN].into_iter());
        assert!((low - 0.5 * 0.8 / reference).abs() < 1e-6, "{low}");
        let floor = 0.5 * (1.0 - cell::threshold::MAX_DROP);
        assert!((calibrated_threshold([0.1].into_iter()) - floor).abs() < 1e-6);
        assert_eq!(calibrated_threshold([f32::NAN].into_iter()), 0.5);
        assert_eq!(calibrated_threshold(std::iter::empty()), 0.5);
    }

    #[test]
    fn styles_are_told_in_or_out() {
        assert!(in_style("paper") && in_style("randomized"));
        assert!(!in_style("held_out") && !in_style("held_out_5") && !in_style("blender"));
    }
}
