//! The wire types of latentpick's HTTP API (JSON), shared by the server and
//! the cell daemon. Every request parameter is optional and has the paper's
//! default; the OpenAPI document (`api/openapi.json`) is generated from
//! these types and the server's routes.
//!
//! Two-part values (latents, boxes, regions) are JSON arrays; in a query
//! string they are comma-separated (`z=0.1,-0.2,0,1.5`). Unknown keys are
//! rejected by the server (serde cannot deny them through `flatten`).

pub mod encoded;
mod strategy;

pub use strategy::{RefineStrategyName, UpdateStrategyName};

use serde::{Deserialize, Deserializer, Serialize};
use utoipa::ToSchema;

/// A point of the VAE's 4-D latent space: a template, as it travels.
pub type Latent = [f32; 4];

/// A box in frame pixels: left, top, right, bottom.
pub type BoxXyxy = [f32; 4];

/// Accepts `[a, b, c, d]` or `"a,b,c,d"` (the query-string form).
fn four_floats<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<[f32; 4]>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Form {
        Array(Vec<f32>),
        Text(String),
    }
    let values: Vec<f32> = match Option::<Form>::deserialize(deserializer)? {
        None => return Ok(None),
        Some(Form::Array(v)) => v,
        Some(Form::Text(t)) => t
            .split(',')
            .map(|p| p.trim().parse::<f32>().map_err(|e| serde::de::Error::custom(format!("{p:?}: {e}"))))
            .collect::<Result<_, _>>()?,
    };
    let array: [f32; 4] = values
        .try_into()
        .map_err(|v: Vec<f32>| serde::de::Error::custom(format!("expected 4 numbers, got {}", v.len())))?;
    if array.iter().any(|v| !v.is_finite()) {
        return Err(serde::de::Error::custom("values must be finite (no NaN or infinity)"));
    }
    Ok(Some(array))
}

/// The body of every error response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong.
    pub error: ErrorDetail,
}

/// A machine-readable code and a human-readable message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable code, e.g. `payload_too_large`, `unsupported_media_type`, `invalid_image`,
    /// `invalid_params`, `overloaded`, `deadline_exceeded`, `unauthorized`, `not_ready`.
    pub code: String,
    /// What happened, for people.
    pub message: String,
}

/// Image size, as decoded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ImageSize {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
}

/// Where the request's time went, in milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Timings {
    /// Waiting in the queue for a worker.
    pub queue_ms: f64,
    /// Reading the body and decoding the image.
    pub decode_image_ms: f64,
    /// YOLO.
    pub detect_ms: f64,
    /// VAE decoder.
    pub decode_ms: f64,
    /// VAE encoder.
    pub encode_ms: f64,
    /// ZNCC.
    pub match_ms: f64,
    /// The engine call as a whole (the stages above and its own bookkeeping).
    pub compute_ms: f64,
    /// Request received to response ready.
    pub total_ms: f64,
}

/// Versions of the models that answered: the first 12 hex digits of each file's SHA-256.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ModelVersions {
    /// YOLOv8n.
    pub detector: String,
    /// VAE decoder.
    pub decoder: String,
    /// VAE encoder.
    pub encoder: String,
    /// Template library.
    pub template_library: String,
}

/// Parameters shared by every frame request.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FrameParams {
    /// Width of a raw gray body (`application/octet-stream`); ignored for PNG and JPEG.
    pub width: Option<u32>,
    /// Height of a raw gray body.
    pub height: Option<u32>,
    /// Only look inside this box of the frame (pixels, xyxy); results are in frame pixels.
    #[serde(default, deserialize_with = "four_floats")]
    #[schema(value_type = Option<Vec<f32>>)]
    pub roi: Option<BoxXyxy>,
    /// Give up with 504 if the work has not started within this many milliseconds.
    pub deadline_ms: Option<u64>,
    /// With `deadline_ms`: once the deadline passes mid-search, stop and answer
    /// with the best so far (`partial: true`) instead of running to the end.
    pub best_so_far: Option<bool>,
    /// Frame pixels per template pixel (1 for the training scale, 3 for 1920-wide frames of the same workspace).
    pub scale: Option<f32>,
    /// The frame's pixels per millimetre on the working plane, as the
    /// cell's calibration measures it: the server divides it by its
    /// templates' pixels per millimetre (the model manifest's) for the
    /// scale. Ignored when `scale` is given.
    pub pixels_per_mm: Option<f32>,
    /// Seed of the search (0).
    pub seed: Option<u64>,
}

/// `POST /v1/refine` parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RefineParams {
    /// Frame, region, deadline, scale and seed.
    #[serde(flatten)]
    pub frame: FrameParams,
    /// `cem_warm` (default), `cem` (the paper's), `reconstruction` or `none` (YOLO alone).
    pub strategy: Option<String>,
    /// YOLO confidence from which a box is a proposal (0.1).
    pub proposal_threshold: Option<f32>,
    /// Score from which a refined box is accepted (0.5).
    pub accept_threshold: Option<f32>,
    /// YOLO NMS IoU (0.7).
    pub nms_iou: Option<f32>,
    /// Extra template pixels searched around each window (0).
    pub margin: Option<u32>,
    /// `template_scale` (default) or `box` (the paper's resized box).
    pub crop: Option<String>,
    /// Also propose where the template of the best accepted box (or a
    /// full-frame CEM search's) peaks and YOLO proposed nothing (false).
    pub peaks: Option<bool>,
    /// With `peaks`: the seal score a peak's box needs to be accepted (0.8).
    pub peak_seal: Option<f32>,
    /// CEM samples per step (150 cold, 45 warm).
    pub samples: Option<u32>,
    /// CEM stop ratio det Σ / det Σ₀ (0.2).
    pub det_ratio: Option<f64>,
    /// CEM step cap (50).
    pub max_iterations: Option<u32>,
    /// Return each detection's template as a base64 PNG.
    pub return_templates: Option<bool>,
    /// How accepted boxes are ranked, what `score` holds:
    /// `match_times_confidence` (default: the match score times YOLO's
    /// confidence, which ranked at or above YOLO alone in every style we
    /// measured) or `match` (the paper's). Acceptance is by the match score
    /// either way.
    pub rank: Option<String>,
}

/// One refined proposal.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RefinedDetection {
    /// YOLO's box, frame pixels, xyxy.
    #[serde(rename = "box")]
    #[schema(value_type = Vec<f32>)]
    pub bbox: BoxXyxy,
    /// YOLO's confidence.
    pub yolo_confidence: f32,
    /// The best template's ZNCC against the window (absent for strategy `none`).
    pub match_score: Option<f32>,
    /// Where the template sits best within 8 template pixels of the box's
    /// centre, frame pixels: the pick point (templates are centred on the
    /// grasp point). Absent for strategy `none` and from servers before it
    /// was added.
    #[serde(default)]
    #[schema(value_type = Option<Vec<f32>>)]
    pub grasp_point: Option<[f32; 2]>,
    /// The template's ZNCC over the suction cup's seal disk alone (20
    /// template pixels, about 6 mm, around `grasp_point`): well below
    /// `match_score` when another part lies over the grasp point. Absent
    /// for strategy `none` and from servers before it was added.
    #[serde(default)]
    pub seal_score: Option<f32>,
    /// How point symmetric the box's template is (as
    /// [`TemplateResponse::template_symmetry`]): low when the search fitted
    /// it to a tilted nut, a blur of several parts or a part off its
    /// centre. Absent for strategy `none` and from servers before it was
    /// added.
    #[serde(default)]
    pub template_symmetry: Option<f32>,
    /// The ranking score (`rank`): the match score, times YOLO's
    /// confidence by default; YOLO's confidence for strategy `none`.
    pub score: f32,
    /// Whether the match score (YOLO's confidence for strategy `none`)
    /// reaches the acceptance threshold.
    pub accepted: bool,
    /// The template's latent.
    #[schema(value_type = Option<Vec<f32>>)]
    pub latent: Option<Latent>,
    /// CEM steps taken.
    pub iterations: u32,
    /// `yolo` for a detector box, `template_peak` for a box the full-frame
    /// template search added (`peaks=true`). Absent from servers before it
    /// was added.
    #[serde(default)]
    pub source: Option<String>,
    /// The template, PNG, base64 (when asked for).
    pub template_png: Option<String>,
}

/// `POST /v1/refine` answer.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RefineResponse {
    /// The decoded image's size.
    pub image: ImageSize,
    /// Every proposal, best YOLO confidence first.
    pub detections: Vec<RefinedDetection>,
    /// Whether the deadline cut the searches short (`best_so_far`).
    pub partial: bool,
    /// Where the time went.
    pub timings: Timings,
    /// Which models answered.
    pub models: ModelVersions,
}

/// `POST /v1/template` parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TemplateParams {
    /// Frame, region, deadline, scale and seed.
    #[serde(flatten)]
    pub frame: FrameParams,
    /// `cem` (default; the paper's), `cem_warm` (needs `latent`), or `linear:N` for N library templates.
    pub strategy: Option<String>,
    /// The template in use now (its latent); required by `cem_warm`.
    #[serde(default, deserialize_with = "four_floats")]
    #[schema(value_type = Option<Vec<f32>>)]
    pub latent: Option<Latent>,
    /// Lowest peak reported (0.68).
    pub threshold: Option<f32>,
    /// CEM samples per step (150 cold, 45 warm).
    pub samples: Option<u32>,
    /// CEM stop ratio (0.2).
    pub det_ratio: Option<f64>,
    /// CEM step cap (50).
    pub max_iterations: Option<u32>,
    /// Return the new template as a base64 PNG.
    pub return_template: Option<bool>,
    /// How far, in template pixels, a template's window may reach past the
    /// frame's (or region's) edges, which are repeated there: 0 (the
    /// default) scores only windows wholly inside, so a part within half a
    /// template (32) of the edge is never found; at most 32.
    pub past_edge_px: Option<u32>,
}

/// A peak of full-frame matching.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MatchPeak {
    /// The template's footprint, frame pixels, xyxy.
    #[serde(rename = "box")]
    #[schema(value_type = Vec<f32>)]
    pub bbox: BoxXyxy,
    /// The pick point: the footprint's centre.
    #[schema(value_type = Vec<f32>)]
    pub center: [f32; 2],
    /// ZNCC.
    pub score: f32,
    /// ZNCC over the suction cup's seal disk alone (20 template pixels, about
    /// 6 mm, around `center`): well below `score` when another part lies
    /// over the grasp point. Absent from servers before it was added.
    #[serde(default)]
    pub seal_score: Option<f32>,
}

/// One CEM step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SearchStep {
    /// Step number, from 1.
    pub iteration: u32,
    /// Best sample score of the step.
    pub best_score: f64,
    /// Mean elite score.
    pub mean_elite_score: f64,
    /// det Σ after the refit.
    pub det: f64,
}

/// What the search did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SearchSummary {
    /// `cem`, `cem_warm` or `linear:N`.
    pub strategy: String,
    /// CEM steps (0 for linear search).
    pub iterations: u32,
    /// Templates scored.
    pub evaluations: u32,
    /// `converged`, `iteration_cap`, or absent for linear search.
    pub stop: Option<String>,
    /// The library crop linear search chose.
    pub library_index: Option<u32>,
    /// One entry per CEM step.
    pub trace: Vec<SearchStep>,
}

/// `POST /v1/template` answer.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TemplateResponse {
    /// The decoded image's size.
    pub image: ImageSize,
    /// The new template's latent: send it with the next request.
    #[schema(value_type = Vec<f32>)]
    pub latent: Latent,
    /// Its best ZNCC over the frame.
    pub best_score: f32,
    /// Its peaks at or above the threshold, best first; the first is the pick target.
    pub detections: Vec<MatchPeak>,
    /// The search.
    pub search: SearchSummary,
    /// The template, PNG, base64 (when asked for).
    pub template_png: Option<String>,
    /// Whether the deadline cut the search short (`best_so_far`).
    pub partial: bool,
    /// How point symmetric the template is about its centre: ZNCC of its
    /// middle 36 px with their 180° rotation about the best point within
    /// 3 px of the window's centre, as they are or with the half darker
    /// (or brighter) than their median clipped to it, whichever is
    /// highest; in `[-1, 1]`. A centred nut, washer or coin seen square-on
    /// scores 0.9 and over, its cast shadow included; a template fitted to
    /// a tilted nut or a blur of several, or whose part lies off its
    /// centre, far lower (0.2–0.6), and its peaks on flat nuts land beside
    /// them.
    /// Absent from servers before it was added.
    #[serde(default)]
    pub template_symmetry: Option<f32>,
    /// Where the time went.
    pub timings: Timings,
    /// Which models answered.
    pub models: ModelVersions,
}

/// `POST /v1/match` parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MatchParams {
    /// Frame, region, deadline, scale and seed.
    #[serde(flatten)]
    pub frame: FrameParams,
    /// The template to match (required).
    #[serde(default, deserialize_with = "four_floats")]
    #[schema(value_type = Option<Vec<f32>>)]
    pub latent: Option<Latent>,
    /// Lowest peak reported (0.68).
    pub threshold: Option<f32>,
    /// At most this many peaks (64).
    pub max_detections: Option<u32>,
    /// How far a template's window may reach past the frame's edges (see
    /// [`TemplateParams::past_edge_px`]; 0 by default, at most 32).
    pub past_edge_px: Option<u32>,
}

/// The most a template's window may reach past the frame's edges
/// (`past_edge_px` of [`TemplateParams`] and [`MatchParams`]): half a
/// 64-pixel template, so a window's centre stays in the frame.
pub const MAX_PAST_EDGE_PX: u32 = 32;

/// `POST /v1/match` answer.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MatchResponse {
    /// The decoded image's size.
    pub image: ImageSize,
    /// Peaks at or above the threshold, best first.
    pub detections: Vec<MatchPeak>,
    /// The best score anywhere.
    pub best_score: f32,
    /// How point symmetric the template is (see
    /// [`TemplateResponse::template_symmetry`]). Absent from servers before
    /// it was added.
    #[serde(default)]
    pub template_symmetry: Option<f32>,
    /// Where the time went.
    pub timings: Timings,
    /// Which models answered.
    pub models: ModelVersions,
}

/// `POST /v1/detect` parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DetectParams {
    /// Frame, region, deadline (scale and seed unused).
    #[serde(flatten)]
    pub frame: FrameParams,
    /// Lowest YOLO confidence (0.25).
    pub confidence: Option<f32>,
    /// NMS IoU (0.7).
    pub nms_iou: Option<f32>,
    /// At most this many boxes (300).
    pub max_detections: Option<u32>,
}

/// A YOLO box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DetectedBox {
    /// Frame pixels, xyxy.
    #[serde(rename = "box")]
    #[schema(value_type = Vec<f32>)]
    pub bbox: BoxXyxy,
    /// YOLO confidence.
    pub confidence: f32,
}

/// `POST /v1/detect` answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DetectResponse {
    /// The decoded image's size.
    pub image: ImageSize,
    /// Boxes, best first.
    pub detections: Vec<DetectedBox>,
    /// Where the time went.
    pub timings: Timings,
    /// Which models answered.
    pub models: ModelVersions,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_strategy_names_parse_and_bad_ones_say_what_is_accepted() {
        assert_eq!("cem".parse(), Ok(UpdateStrategyName::Cem));
        assert_eq!("cem_warm".parse(), Ok(UpdateStrategyName::CemWarm));
        assert_eq!("reconstruction".parse(), Ok(RefineStrategyName::Reconstruction));
        assert_eq!("none".parse(), Ok(RefineStrategyName::None));
        let err = "linear:3".parse::<RefineStrategyName>().expect_err("no linear refine");
        assert!(err.contains("cem_warm, cem, reconstruction or none"), "{err}");
        assert_eq!("linear:150".parse(), Ok(UpdateStrategyName::Linear(150)));
        for bad in ["linear:0", "linear", "linear:x", "linear:-3", "random", "", "CEM"] {
            let e = bad.parse::<UpdateStrategyName>().expect_err(bad);
            assert!(e.contains("use cem, cem_warm or linear:N"), "{e}");
        }
    }

    #[test]
    fn strategy_names_print_as_they_parse_and_read_from_configuration_text() {
        for name in ["cem", "cem_warm", "linear:150"] {
            let s: UpdateStrategyName = name.parse().expect(name);
            assert_eq!(s.to_string(), name);
            assert_eq!(serde_json::to_string(&s).expect("json"), format!("\"{name}\""));
        }
        for name in ["cem", "cem_warm", "reconstruction", "none"] {
            let s: RefineStrategyName = serde_json::from_str(&format!("\"{name}\"")).expect(name);
            assert_eq!(s.to_string(), name);
        }
        let e = serde_json::from_str::<UpdateStrategyName>("\"linear:0\"").expect_err("linear:0");
        assert!(e.to_string().contains("linear:N"), "{e}");
    }

    #[test]
    fn latents_come_as_arrays_or_comma_text_and_must_be_four_finite_numbers() {
        let a: MatchParams = serde_json::from_str(r#"{"latent": [0.5, -1, 0, 2]}"#).expect("array");
        assert_eq!(a.latent, Some([0.5, -1.0, 0.0, 2.0]));
        let b: MatchParams = serde_json::from_str(r#"{"latent": "0.5,-1,0,2"}"#).expect("text");
        assert_eq!(b.latent, a.latent);
        for bad in [
            r#"{"latent": [1, 2, 3]}"#,
            r#"{"latent": "1,2,3,4,5"}"#,
            r#"{"latent": "1,NaN,3,4"}"#,
            r#"{"latent": "1,x,3,4"}"#,
        ] {
            assert!(serde_json::from_str::<MatchParams>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn flattened_frame_parameters_read_from_the_same_object() {
        let p: RefineParams = serde_json::from_str(
            r#"{"strategy": "cem", "seed": 3, "roi": [0, 0, 100, 80], "deadline_ms": 500}"#,
        )
        .expect("params");
        assert_eq!(p.strategy.as_deref(), Some("cem"));
        assert_eq!(p.frame.seed, Some(3));
        assert_eq!(p.frame.roi, Some([0.0, 0.0, 100.0, 80.0]));
    }
}
