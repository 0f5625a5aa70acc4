//! The server's operations, shared by the HTTP routes and the gRPC
//! service: decode a frame request, run the engine on the worker pool,
//! answer with the `api` response structs (plain data; neither front's
//! encoding) and any PNGs as raw bytes ([`WithPngs`]). Errors are
//! [`OpError`]s, which each front maps to its own codes.

use std::sync::Arc;
use std::time::{Duration, Instant};

use api::{
    DetectResponse, DetectedBox, ImageSize, MatchResponse, RefineResponse, RefinedDetection,
    TemplateResponse, Timings,
};
use engine::TemplateSpec;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::convert::{self, ms, offset_box, wire_peak, wire_timings};
use crate::error::OpError;
use crate::input::OwnedFrame;
use crate::state::AppState;
use crate::workers::Refusal;

/// A request's frame and parameters, read off the body and query.
struct Decoded<P> {
    frame: OwnedFrame,
    offset: (f32, f32),
    params: P,
    decode_image: Duration,
    /// Held while the frame is: [`AppState::frames`].
    _permit: tokio::sync::OwnedSemaphorePermit,
}

pub(crate) fn engine_of(state: &AppState) -> Result<(Arc<engine::Engine>, api::ModelVersions), OpError> {
    state.engine().map(|(e, v)| (Arc::clone(e), v.clone())).ok_or_else(OpError::not_ready)
}

/// The raw parts of a frame request, from either front.
#[derive(Debug)]
pub struct FrameInput {
    /// The media type of the body.
    pub content_type: Option<String>,
    /// The query string (HTTP only).
    pub query: Option<String>,
    /// Parameters given outside the query (the gRPC request's typed fields).
    pub extra: serde_json::Map<String, serde_json::Value>,
    /// The body.
    pub body: bytes::Bytes,
}

async fn decode<P>(
    state: &AppState,
    input: FrameInput,
    roi: impl Fn(&P) -> Option<[f32; 4]>,
) -> Result<Decoded<P>, OpError>
where
    P: DeserializeOwned + Serialize + Default,
{
    let started = Instant::now();
    let permit = Arc::clone(&state.frames).try_acquire_owned().map_err(|_| OpError::overloaded())?;
    let (frame, params) = crate::input::decode_request_with::<P>(
        input.content_type.as_deref(),
        input.query.as_deref(),
        input.extra,
        input.body,
        &state.limits,
    )
    .await?;
    let (frame, offset) = match roi(&params) {
        Some(r) => frame.crop(r)?,
        None => (frame, (0.0, 0.0)),
    };
    Ok(Decoded { frame, offset, params, decode_image: started.elapsed(), _permit: permit })
}

/// Runs an engine call on the worker pool, recording queue and compute time.
async fn on_worker<T: Send + 'static>(
    state: &AppState,
    route: &str,
    deadline_ms: Option<u64>,
    job: impl FnOnce() -> Result<T, OpError> + Send + 'static,
) -> Result<(T, Duration), OpError> {
    let deadline = deadline_ms.map(Duration::from_millis);
    match state.pool.run(deadline, job).await {
        Ok(done) => {
            state.metrics.record_job(route, done.queued, done.compute);
            Ok((done.value?, done.queued))
        }
        Err(Refusal::Overloaded) => Err(OpError::overloaded()),
        Err(Refusal::DeadlineExceeded { waited }) => {
            Err(OpError::deadline(ms(waited), deadline_ms.unwrap_or(0)))
        }
        Err(Refusal::Gone) => Err(OpError::internal("the worker failed")),
    }
}

/// The instant a best-so-far search must stop, when the request asks for one.
fn best_so_far_deadline(frame: &api::FrameParams, started: Instant) -> Option<Instant> {
    match (frame.best_so_far, frame.deadline_ms) {
        (Some(true), Some(ms)) => Some(started + Duration::from_millis(ms)),
        _ => None,
    }
}

fn size(frame: &OwnedFrame) -> ImageSize {
    ImageSize { width: frame.width as u32, height: frame.height as u32 }
}

fn finish(mut timings: Timings, started: Instant, queued: Duration, decode_image: Duration) -> Timings {
    timings.queue_ms = ms(queued);
    timings.decode_image_ms = ms(decode_image);
    timings.total_ms = ms(started.elapsed());
    timings
}

/// An answer and the PNGs it was asked for, as raw bytes: HTTP writes them
/// into the JSON as base64, gRPC sends the bytes.
#[derive(Debug, Clone)]
pub struct WithPngs<T> {
    /// The answer, its PNG fields unset.
    pub response: T,
    /// For refine, one per detection (`None` without a latent); for a
    /// template update, at most one; empty unless asked for.
    pub pngs: Vec<Option<Vec<u8>>>,
}

/// Each refined detection's template as PNG (`None` without a latent),
/// decoded in one decoder call.
fn template_pngs(
    engine: &engine::Engine,
    outcome: &engine::RefineOutcome,
) -> Result<Vec<Option<Vec<u8>>>, OpError> {
    let latents: Vec<engine::Latent> = outcome.detections.iter().filter_map(|d| d.latent).collect();
    let decoded = engine.models().decoder.decode(&latents).map_err(engine::EngineError::from)?;
    let mut next = 0;
    outcome
        .detections
        .iter()
        .map(|d| {
            if d.latent.is_none() {
                return Ok(None);
            }
            let view =
                decoded.get(next).ok_or_else(|| OpError::internal("decoder returned too few templates"))?;
            next += 1;
            let pixels = kernels::image::GrayImage::new(view.width(), view.height(), view.pixels().to_vec())
                .map_err(|e| OpError::internal(e.to_string()))?;
            Ok(Some(convert::template_png(&pixels)?))
        })
        .collect()
}

/// `refine`: YOLO's proposals re-scored by adaptive templates.
pub async fn refine(state: &Arc<AppState>, input: FrameInput) -> Result<WithPngs<RefineResponse>, OpError> {
    let started = Instant::now();
    let (engine, models) = engine_of(state)?;
    let d = decode::<api::RefineParams>(state, input, |p| p.frame.roi).await?;
    let mut params = convert::refine_params(&d.params, engine.models().template_pixels_per_mm)?;
    params.deadline = best_so_far_deadline(&d.params.frame, started);
    let with_templates = d.params.return_templates.unwrap_or(false);
    let (frame, offset) = (d.frame, d.offset);
    let image = size(&frame);
    let ((outcome, templates), queued) =
        on_worker(state, "/v1/refine", d.params.frame.deadline_ms, move || {
            let outcome = engine.refine(&frame.view()?, &params)?;
            let templates = if with_templates { template_pngs(&engine, &outcome)? } else { Vec::new() };
            Ok((outcome, templates))
        })
        .await?;
    let detections = outcome
        .detections
        .iter()
        .map(|det| RefinedDetection {
            bbox: offset_box(&det.bbox, offset),
            yolo_confidence: det.yolo_confidence,
            match_score: det.match_score,
            seal_score: det.seal_score,
            template_symmetry: det.template_symmetry.and_then(finite),
            grasp_point: det.grasp_point.map(|[x, y]| [x + offset.0, y + offset.1]),
            score: det.score,
            accepted: det.accepted,
            latent: det.latent,
            iterations: det.iterations as u32,
            template_png: None,
            source: Some(convert::source_name(det.source).to_string()),
        })
        .collect();
    let timings = finish(wire_timings(&outcome.timings), started, queued, d.decode_image);
    let response = RefineResponse { image, detections, partial: outcome.partial, timings, models };
    Ok(WithPngs { response, pngs: templates })
}

/// `template`: a template update on the frame.
pub async fn template(
    state: &Arc<AppState>,
    input: FrameInput,
) -> Result<WithPngs<TemplateResponse>, OpError> {
    let started = Instant::now();
    let (engine, models) = engine_of(state)?;
    let d = decode::<api::TemplateParams>(state, input, |p| p.frame.roi).await?;
    let (strategy, mut params, name) =
        convert::update_params(&d.params, engine.models().template_pixels_per_mm)?;
    params.deadline = best_so_far_deadline(&d.params.frame, started);
    let with_png = d.params.return_template.unwrap_or(false);
    let (frame, offset) = (d.frame, d.offset);
    let image = size(&frame);
    let ((update, png), queued) = on_worker(state, "/v1/template", d.params.frame.deadline_ms, move || {
        let update = engine.update_template(&frame.view()?, &strategy, &params)?;
        let png = if with_png { Some(convert::template_png(&update.template)?) } else { None };
        Ok((update, png))
    })
    .await?;
    let timings = finish(wire_timings(&update.timings), started, queued, d.decode_image);
    let response = TemplateResponse {
        image,
        latent: update.latent,
        best_score: update.best_score,
        detections: update.detections.iter().map(|p| wire_peak(p, offset)).collect(),
        search: convert::search_summary(name, &update),
        template_png: None,
        partial: update.partial,
        template_symmetry: finite(update.template_symmetry),
        timings,
        models,
    };
    Ok(WithPngs { response, pngs: png.into_iter().map(Some).collect() })
}

/// `match`: full-frame matching of a given latent.
pub async fn match_latent(state: &Arc<AppState>, input: FrameInput) -> Result<MatchResponse, OpError> {
    let started = Instant::now();
    let (engine, models) = engine_of(state)?;
    let d = decode::<api::MatchParams>(state, input, |p| p.frame.roi).await?;
    let (latent, params) = convert::match_params(&d.params, engine.models().template_pixels_per_mm)?;
    let (frame, offset) = (d.frame, d.offset);
    let image = size(&frame);
    let (outcome, queued) = on_worker(state, "/v1/match", d.params.frame.deadline_ms, move || {
        Ok(engine.match_template(&frame.view()?, &TemplateSpec::Latent(latent), &params)?)
    })
    .await?;
    let timings = finish(wire_timings(&outcome.timings), started, queued, d.decode_image);
    let response = MatchResponse {
        image,
        detections: outcome.detections.iter().map(|p| wire_peak(p, offset)).collect(),
        best_score: outcome.best_score,
        template_symmetry: finite(outcome.template_symmetry),
        timings,
        models,
    };
    Ok(response)
}

/// `detect`: YOLO alone.
pub async fn detect(state: &Arc<AppState>, input: FrameInput) -> Result<DetectResponse, OpError> {
    let started = Instant::now();
    let (engine, models) = engine_of(state)?;
    let d = decode::<api::DetectParams>(state, input, |p| p.frame.roi).await?;
    let params = convert::detect_params(&d.params)?;
    let (frame, offset) = (d.frame, d.offset);
    let image = size(&frame);
    let ((boxes, spent), queued) = on_worker(state, "/v1/detect", d.params.frame.deadline_ms, move || {
        let t = Instant::now();
        let boxes =
            engine.models().detector.detect(&frame.view()?, &params).map_err(engine::EngineError::from)?;
        Ok((boxes, t.elapsed()))
    })
    .await?;
    let engine_timings = engine::Timings { detect: spent, total: spent, ..engine::Timings::default() };
    let timings = finish(wire_timings(&engine_timings), started, queued, d.decode_image);
    let detections = boxes
        .iter()
        .map(|b| DetectedBox { bbox: offset_box(&b.bbox, offset), confidence: b.score })
        .collect();
    Ok(DetectResponse { image, detections, timings, models })
}

/// A latent decoded and encoded as PNG, on a worker.
pub async fn render(state: &Arc<AppState>, latent: engine::Latent) -> Result<Vec<u8>, OpError> {
    let (engine, _) = engine_of(state)?;
    let (png, _) = on_worker(state, "/v1/template.png", None, move || {
        let mut t = engine::Timings::default();
        let pixels = engine.template_pixels(&TemplateSpec::Latent(latent), &mut t)?;
        convert::template_png(&pixels)
    })
    .await?;
    Ok(png)
}

/// `v` where it is a number, `None` for NaN or infinity (JSON has neither).
fn finite(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}
