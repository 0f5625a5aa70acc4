//! Wire parameters to engine parameters, and engine results to wire answers.

use api::{MatchPeak, SearchStep, SearchSummary, Timings as WireTimings};
use engine::{
    CropMode, MatchDetection, MatchParams, RefineParams, RefineStrategy, Timings, UpdateParams,
    UpdateStrategy,
};
use kernels::boxes::BBox;
use kernels::cem::{CemParams, StopReason};

use crate::error::OpError;

/// Milliseconds of a duration.
pub fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The engine's stage timings on the wire (queue, image and totals filled in by the caller).
pub fn wire_timings(t: &Timings) -> WireTimings {
    WireTimings {
        detect_ms: ms(t.detect),
        decode_ms: ms(t.decode),
        encode_ms: ms(t.encode),
        match_ms: ms(t.matching),
        compute_ms: ms(t.total),
        ..WireTimings::default()
    }
}

/// A box moved by the region-of-interest offset.
pub fn offset_box(b: &BBox, (dx, dy): (f32, f32)) -> [f32; 4] {
    [b.x1 + dx, b.y1 + dy, b.x2 + dx, b.y2 + dy]
}

/// A matching peak on the wire, in frame pixels.
pub fn wire_peak(d: &MatchDetection, offset: (f32, f32)) -> MatchPeak {
    let (cx, cy) = d.center();
    MatchPeak {
        bbox: offset_box(&d.bbox, offset),
        center: [cx + offset.0, cy + offset.1],
        score: d.score,
        seal_score: Some(d.seal_score),
    }
}

fn unit(name: &str, v: Option<f32>, default: f32) -> Result<f32, OpError> {
    let v = v.unwrap_or(default);
    if !(0.0..=1.0).contains(&v) {
        return Err(OpError::invalid_params(format!("{name} {v} must be within 0..=1")));
    }
    Ok(v)
}

fn cem_params(
    samples: Option<u32>,
    det_ratio: Option<f64>,
    max_iterations: Option<u32>,
    default_samples: usize,
) -> Result<CemParams, OpError> {
    let samples = samples.map_or(default_samples, |s| s as usize);
    if !(2..=2000).contains(&samples) {
        return Err(OpError::invalid_params(format!("samples {samples} must be within 2..=2000")));
    }
    let det_ratio = det_ratio.unwrap_or(0.2);
    if !(det_ratio > 0.0 && det_ratio < 1.0) {
        return Err(OpError::invalid_params(format!("det_ratio {det_ratio} must be within (0, 1)")));
    }
    let max_iterations = max_iterations.map_or(50, |m| m as usize);
    if !(1..=200).contains(&max_iterations) {
        return Err(OpError::invalid_params(format!(
            "max_iterations {max_iterations} must be within 1..=200"
        )));
    }
    Ok(CemParams { samples, det_ratio, max_iterations, ..CemParams::default() })
}

/// A refined box's source as the API names it.
pub fn source_name(source: engine::ProposalSource) -> &'static str {
    match source {
        engine::ProposalSource::Detector => "yolo",
        engine::ProposalSource::TemplatePeak => "template_peak",
    }
}

/// The scale a request asks for: `scale`, else its `pixels_per_mm` over
/// the templates' (`template_pixels_per_mm`), else 1.
pub fn frame_scale(p: &api::FrameParams, template_pixels_per_mm: f64) -> Result<f32, OpError> {
    match (p.scale, p.pixels_per_mm) {
        (Some(scale), _) => Ok(scale),
        (None, Some(ppm)) if ppm.is_finite() && ppm > 0.0 => {
            Ok((f64::from(ppm) / template_pixels_per_mm) as f32)
        }
        (None, Some(ppm)) => Err(OpError::invalid_params(format!("pixels_per_mm {ppm} must be positive"))),
        (None, None) => Ok(1.0),
    }
}

/// `/v1/refine` parameters for the engine; `template_pixels_per_mm` is the models'.
pub fn refine_params(p: &api::RefineParams, template_pixels_per_mm: f64) -> Result<RefineParams, OpError> {
    let strategy =
        match p.strategy.as_deref().unwrap_or("cem_warm").parse().map_err(OpError::invalid_params)? {
            api::RefineStrategyName::Cem => RefineStrategy::Cem,
            api::RefineStrategyName::CemWarm => RefineStrategy::CemWarm,
            api::RefineStrategyName::Reconstruction => RefineStrategy::Reconstruction,
            api::RefineStrategyName::None => RefineStrategy::None,
        };
    let crop = match p.crop.as_deref().unwrap_or("template_scale") {
        "template_scale" => CropMode::TemplateScale,
        "box" => CropMode::Box,
        other => return Err(OpError::invalid_params(format!("crop {other:?}: use template_scale or box"))),
    };
    let ranking = match p.rank.as_deref().unwrap_or("match_times_confidence") {
        "match_times_confidence" => engine::Ranking::MatchTimesConfidence,
        "match" => engine::Ranking::Match,
        other => {
            return Err(OpError::invalid_params(format!(
                "rank {other:?}: use match_times_confidence or match"
            )))
        }
    };
    let defaults = RefineParams::default();
    let warm_samples = p.samples.map_or(defaults.warm.samples, |s| s as usize);
    let cem = cem_params(p.samples, p.det_ratio, p.max_iterations, 150)?;
    let accept = p.accept_threshold.unwrap_or(defaults.accept_threshold);
    if !(-1.0..=1.0).contains(&accept) {
        return Err(OpError::invalid_params(format!("accept_threshold {accept} must be within -1..=1")));
    }
    Ok(RefineParams {
        strategy,
        proposal_threshold: unit("proposal_threshold", p.proposal_threshold, defaults.proposal_threshold)?,
        nms_iou: unit("nms_iou", p.nms_iou, defaults.nms_iou)?,
        accept_threshold: accept,
        margin: p.margin.map_or(0, |m| m as usize),
        scale: frame_scale(&p.frame, template_pixels_per_mm)?,
        crop,
        cem,
        warm: engine::WarmStart { samples: warm_samples, ..defaults.warm },
        seed: p.frame.seed.unwrap_or(0),
        peak_proposals: match p.peaks {
            Some(true) => {
                let min_seal = p.peak_seal.unwrap_or(engine::PeakProposals::default().min_seal);
                if !(-1.0..=1.0).contains(&min_seal) {
                    return Err(OpError::invalid_params(format!(
                        "peak_seal {min_seal} must be within -1..=1"
                    )));
                }
                Some(engine::PeakProposals { min_seal, ..engine::PeakProposals::default() })
            }
            _ => None,
        },
        ranking,
        ..defaults
    })
}

/// `/v1/template` parameters for the engine; `template_pixels_per_mm` is the models'.
pub fn update_params(
    p: &api::TemplateParams,
    template_pixels_per_mm: f64,
) -> Result<(UpdateStrategy, UpdateParams, String), OpError> {
    let name = p.strategy.clone().unwrap_or_else(|| "cem".to_string());
    let strategy = match name.parse::<api::UpdateStrategyName>().map_err(OpError::invalid_params)? {
        api::UpdateStrategyName::Cem => UpdateStrategy::Cem,
        api::UpdateStrategyName::CemWarm => {
            let previous = p.latent.ok_or_else(|| {
                OpError::invalid_params("strategy cem_warm starts from the current template: give latent")
            })?;
            UpdateStrategy::CemWarm { previous: engine::TemplateSpec::Latent(previous) }
        }
        api::UpdateStrategyName::Linear(n) => UpdateStrategy::Linear(n),
    };
    let defaults = UpdateParams::default();
    let warm_samples = p.samples.map_or(defaults.warm.samples, |s| s as usize);
    let threshold = p.threshold.unwrap_or(defaults.threshold);
    if !(-1.0..=1.0).contains(&threshold) {
        return Err(OpError::invalid_params(format!("threshold {threshold} must be within -1..=1")));
    }
    let params = UpdateParams {
        cem: cem_params(p.samples, p.det_ratio, p.max_iterations, 150)?,
        warm: engine::WarmStart { samples: warm_samples, ..defaults.warm },
        threshold,
        scale: frame_scale(&p.frame, template_pixels_per_mm)?,
        past_edge_px: past_edge(p.past_edge_px)?,
        seed: p.frame.seed.unwrap_or(0),
        deadline: None,
    };
    Ok((strategy, params, name))
}

/// `/v1/match` parameters for the engine; `template_pixels_per_mm` is the models'.
pub fn match_params(
    p: &api::MatchParams,
    template_pixels_per_mm: f64,
) -> Result<(engine::Latent, MatchParams), OpError> {
    let latent = p.latent.ok_or_else(|| OpError::invalid_params("give latent: the template to match"))?;
    let defaults = MatchParams::default();
    let params = MatchParams {
        threshold: p.threshold.unwrap_or(defaults.threshold),
        max_detections: p.max_detections.map_or(defaults.max_detections, |m| m as usize),
        scale: frame_scale(&p.frame, template_pixels_per_mm)?,
        past_edge_px: past_edge(p.past_edge_px)?,
    };
    Ok((latent, params))
}

/// `past_edge_px` checked (0 when not given; at most half a template).
fn past_edge(past_edge_px: Option<u32>) -> Result<usize, OpError> {
    let px = past_edge_px.unwrap_or(0) as usize;
    if px > engine::matching::MAX_PAST_EDGE_PX {
        return Err(OpError::invalid_params(format!(
            "past_edge_px {px} must be within 0..={}",
            engine::matching::MAX_PAST_EDGE_PX
        )));
    }
    Ok(px)
}

/// `/v1/detect` parameters for the detector.
pub fn detect_params(p: &api::DetectParams) -> Result<vision::DecodeParams, OpError> {
    let defaults = vision::DecodeParams::default();
    let max = p.max_detections.map_or(defaults.max_detections, |m| m as usize);
    if !(1..=1000).contains(&max) {
        return Err(OpError::invalid_params(format!("max_detections {max} must be within 1..=1000")));
    }
    Ok(vision::DecodeParams {
        confidence: unit("confidence", p.confidence, defaults.confidence)?,
        iou: unit("nms_iou", p.nms_iou, defaults.iou)?,
        max_detections: max,
    })
}

/// The search summary of an update.
pub fn search_summary(strategy: String, u: &engine::UpdateOutcome) -> SearchSummary {
    SearchSummary {
        strategy,
        iterations: u.iterations as u32,
        evaluations: u.evaluations as u32,
        stop: u.stop.map(|s| match s {
            StopReason::Converged => "converged".to_string(),
            StopReason::IterationCap => "iteration_cap".to_string(),
        }),
        library_index: u.library_index.map(|i| i as u32),
        trace: u
            .trace
            .iter()
            .map(|r| SearchStep {
                iteration: r.iteration as u32,
                best_score: r.best_score,
                mean_elite_score: r.mean_elite_score,
                det: r.det,
            })
            .collect(),
    }
}

/// A 64×64 gray template as PNG bytes.
pub fn template_png(template: &kernels::image::GrayImage) -> Result<Vec<u8>, OpError> {
    let (w, h) = (template.width() as u32, template.height() as u32);
    let img = image::GrayImage::from_raw(w, h, template.to_luma8())
        .ok_or_else(|| OpError::internal("template buffer size"))?;
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .map_err(|e| OpError::internal(format!("PNG encoding: {e}")))?;
    Ok(out)
}

/// PNG bytes as base64 text.
pub fn base64_png(png: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wire_and_the_engine_agree_how_far_a_window_may_reach_past_the_edge() {
        assert_eq!(api::MAX_PAST_EDGE_PX as usize, engine::matching::MAX_PAST_EDGE_PX);
        assert_eq!(past_edge(None).expect("default"), 0);
        assert_eq!(past_edge(Some(api::MAX_PAST_EDGE_PX)).expect("the limit"), 32);
        assert!(past_edge(Some(api::MAX_PAST_EDGE_PX + 1)).is_err());
    }
}
