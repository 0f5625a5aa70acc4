//! The HTTP routes.

use std::sync::Arc;
use std::time::{Duration, Instant};

use api::{
    DetectResponse, DetectedBox, ErrorBody, ImageSize, MatchResponse, RefineResponse, RefinedDetection,
    TemplateResponse, Timings,
};
use axum::body::Body;
use axum::extract::{Query, RawQuery, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use engine::TemplateSpec;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use utoipa::OpenApi;

use crate::convert::{self, ms, offset_box, wire_peak, wire_timings};
use crate::error::ApiError;
use crate::input::OwnedFrame;
use crate::state::AppState;
use crate::workers::Refusal;

/// The OpenAPI document of these routes.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "latentpick",
        description = "Template search in a VAE latent space for robotic bin picking."
    ),
    paths(refine, template, match_latent, detect, template_png, healthz, readyz, metrics),
    components(schemas(
        api::RefineParams,
        api::TemplateParams,
        api::MatchParams,
        api::DetectParams,
        api::FrameParams,
        RefineResponse,
        TemplateResponse,
        MatchResponse,
        DetectResponse,
        ErrorBody
    ))
)]
pub struct ApiDoc;

/// A request's frame and parameters, read off the body and query.
struct Decoded<P> {
    frame: OwnedFrame,
    offset: (f32, f32),
    params: P,
    decode_image: Duration,
}

/// The cell a request's API key names (set by the auth layer).
#[derive(Debug, Clone)]
pub struct Cell(pub String);

fn engine_of(state: &AppState) -> Result<(Arc<engine::Engine>, api::ModelVersions), ApiError> {
    state.engine().map(|(e, v)| (Arc::clone(e), v.clone())).ok_or_else(ApiError::not_ready)
}

async fn read_body(state: &AppState, headers: &HeaderMap, body: Body) -> Result<bytes::Bytes, ApiError> {
    let limit = state.limits.max_body_bytes;
    let declared =
        headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    let too_large =
        || ApiError::too_large("payload_too_large", format!("the body is above the {limit}-byte limit"));
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(too_large());
    }
    axum::body::to_bytes(body, limit).await.map_err(|_| too_large())
}

/// The raw parts of a frame request, from either front.
pub struct FrameInput {
    /// The media type of the body.
    pub content_type: Option<String>,
    /// The query string (HTTP only).
    pub query: Option<String>,
    /// Parameters given outside the query (gRPC's `params_json`).
    pub extra: serde_json::Map<String, serde_json::Value>,
    /// The body.
    pub body: bytes::Bytes,
}

async fn decode<P>(
    state: &AppState,
    input: FrameInput,
    roi: impl Fn(&P) -> Option<[f32; 4]>,
) -> Result<Decoded<P>, ApiError>
where
    P: DeserializeOwned + Serialize + Default,
{
    let started = Instant::now();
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
    Ok(Decoded { frame, offset, params, decode_image: started.elapsed() })
}

async fn http_input(
    state: &AppState,
    headers: &HeaderMap,
    query: Option<String>,
    body: Body,
) -> Result<FrameInput, ApiError> {
    let body = read_body(state, headers, body).await?;
    let content_type = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).map(str::to_string);
    Ok(FrameInput { content_type, query, extra: serde_json::Map::new(), body })
}

/// Runs an engine call on the worker pool, recording queue and compute time.
async fn on_worker<T: Send + 'static>(
    state: &AppState,
    route: &str,
    deadline_ms: Option<u64>,
    job: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<(T, Duration), ApiError> {
    let deadline = deadline_ms.map(Duration::from_millis);
    match state.pool.run(deadline, job).await {
        Ok(done) => {
            state.metrics.record_job(route, done.queued, done.compute);
            Ok((done.value?, done.queued))
        }
        Err(Refusal::Overloaded) => Err(ApiError::overloaded()),
        Err(Refusal::DeadlineExceeded { waited }) => {
            Err(ApiError::deadline(ms(waited), deadline_ms.unwrap_or(0)))
        }
        Err(Refusal::Gone) => Err(ApiError::internal("the worker failed")),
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

/// Finishes timings and answers with JSON and a `Server-Timing` header.
fn answer<T: Serialize>(body: T, timings: &Timings) -> Response {
    let mut response = Json(body).into_response();
    let header_value = format!(
        "queue;dur={:.1}, image;dur={:.1}, detect;dur={:.1}, decode;dur={:.1}, encode;dur={:.1}, match;dur={:.1}, total;dur={:.1}",
        timings.queue_ms, timings.decode_image_ms, timings.detect_ms, timings.decode_ms, timings.encode_ms,
        timings.match_ms, timings.total_ms
    );
    if let Ok(v) = HeaderValue::from_str(&header_value) {
        response.headers_mut().insert("server-timing", v);
    }
    response
}

fn finish(mut timings: Timings, started: Instant, queued: Duration, decode_image: Duration) -> Timings {
    timings.queue_ms = ms(queued);
    timings.decode_image_ms = ms(decode_image);
    timings.total_ms = ms(started.elapsed());
    timings
}

/// The hybrid (paper §4.2): YOLO proposals re-scored by adaptive templates.
#[utoipa::path(post, path = "/v1/refine",
    request_body(description = "image/png, image/jpeg, raw gray (application/octet-stream with width and height), or multipart/form-data with image and params (JSON, fields of RefineParams); parameters may also come in the query",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = RefineResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn refine(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    RawQuery(query): RawQuery,
    body: Body,
) -> Result<Response, ApiError> {
    let input = http_input(&state, &headers, query, body).await?;
    let response = refine_core(&state, input).await?;
    let timings = response.timings;
    Ok(answer(response, &timings))
}

/// Each refined detection's template as base64 PNG (`None` without a latent),
/// decoded in one decoder call.
fn template_pngs(
    engine: &engine::Engine,
    outcome: &engine::RefineOutcome,
) -> Result<Vec<Option<String>>, ApiError> {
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
                decoded.get(next).ok_or_else(|| ApiError::internal("decoder returned too few templates"))?;
            next += 1;
            let pixels = kernels::image::GrayImage::new(view.width(), view.height(), view.pixels().to_vec())
                .map_err(|e| ApiError::internal(e.to_string()))?;
            Ok(Some(convert::base64_png(&convert::template_png(&pixels)?)))
        })
        .collect()
}

/// The work of `refine`, shared by the HTTP and gRPC fronts.
pub async fn refine_core(state: &Arc<AppState>, input: FrameInput) -> Result<RefineResponse, ApiError> {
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
        .enumerate()
        .map(|(i, det)| RefinedDetection {
            bbox: offset_box(&det.bbox, offset),
            yolo_confidence: det.yolo_confidence,
            match_score: det.match_score,
            seal_score: det.seal_score,
            grasp_point: det.grasp_point.map(|[x, y]| [x + offset.0, y + offset.1]),
            score: det.score,
            accepted: det.accepted,
            latent: det.latent,
            iterations: det.iterations as u32,
            template_png: templates.get(i).cloned().flatten(),
            source: Some(convert::source_name(det.source).to_string()),
        })
        .collect();
    let timings = finish(wire_timings(&outcome.timings), started, queued, d.decode_image);
    Ok(RefineResponse { image, detections, partial: outcome.partial, timings, models })
}

/// Template update on the frame (paper §3.5).
#[utoipa::path(post, path = "/v1/template",
    request_body(description = "the image as for /v1/refine; parameters: TemplateParams",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = TemplateResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn template(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    RawQuery(query): RawQuery,
    body: Body,
) -> Result<Response, ApiError> {
    let input = http_input(&state, &headers, query, body).await?;
    let response = template_core(&state, input).await?;
    let timings = response.timings;
    Ok(answer(response, &timings))
}

/// The work of `template`, shared by the HTTP and gRPC fronts.
pub async fn template_core(state: &Arc<AppState>, input: FrameInput) -> Result<TemplateResponse, ApiError> {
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
        let png = if with_png {
            Some(convert::base64_png(&convert::template_png(&update.template)?))
        } else {
            None
        };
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
        template_png: png,
        partial: update.partial,
        timings,
        models,
    };
    Ok(response)
}

/// Full-frame matching of a given latent (paper §4.1).
#[utoipa::path(post, path = "/v1/match",
    request_body(description = "the image as for /v1/refine; parameters: MatchParams (latent required)",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = MatchResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn match_latent(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    RawQuery(query): RawQuery,
    body: Body,
) -> Result<Response, ApiError> {
    let input = http_input(&state, &headers, query, body).await?;
    let response = match_core(&state, input).await?;
    let timings = response.timings;
    Ok(answer(response, &timings))
}

/// The work of `match_latent`, shared by the HTTP and gRPC fronts.
pub async fn match_core(state: &Arc<AppState>, input: FrameInput) -> Result<MatchResponse, ApiError> {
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
        timings,
        models,
    };
    Ok(response)
}

/// YOLO alone.
#[utoipa::path(post, path = "/v1/detect",
    request_body(description = "the image as for /v1/refine; parameters: DetectParams",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = DetectResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn detect(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    RawQuery(query): RawQuery,
    body: Body,
) -> Result<Response, ApiError> {
    let input = http_input(&state, &headers, query, body).await?;
    let response = detect_core(&state, input).await?;
    let timings = response.timings;
    Ok(answer(response, &timings))
}

/// The work of `detect`, shared by the HTTP and gRPC fronts.
pub async fn detect_core(state: &Arc<AppState>, input: FrameInput) -> Result<DetectResponse, ApiError> {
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

/// Query of `GET /v1/template.png`.
#[derive(Debug, Deserialize)]
pub struct LatentQuery {
    /// The latent, comma-separated.
    z: String,
}

/// A latent rendered as a 64×64 PNG.
#[utoipa::path(get, path = "/v1/template.png", params(("z" = String, Query, description = "four comma-separated numbers")),
    responses((status = 200, content_type = "image/png", body = Vec<u8>), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody)))]
pub async fn template_png(
    State(state): State<Arc<AppState>>,
    query: Result<Query<LatentQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    engine_of(&state)?;
    let Query(q) = query.map_err(|e| ApiError::invalid_params(format!("give z=a,b,c,d: {e}")))?;
    let object = serde_json::json!({ "latent": q.z });
    let params: api::MatchParams =
        serde_json::from_value(object).map_err(|e| ApiError::invalid_params(e.to_string()))?;
    let latent = params.latent.ok_or_else(|| ApiError::invalid_params("give z=a,b,c,d"))?;
    let png = render_core(&state, latent).await?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

/// A latent decoded and encoded as PNG, on a worker.
pub async fn render_core(state: &Arc<AppState>, latent: engine::Latent) -> Result<Vec<u8>, ApiError> {
    let (engine, _) = engine_of(state)?;
    let (png, _) = on_worker(state, "/v1/template.png", None, move || {
        let mut t = engine::Timings::default();
        let pixels = engine.template_pixels(&TemplateSpec::Latent(latent), &mut t)?;
        convert::template_png(&pixels)
    })
    .await?;
    Ok(png)
}

/// Alive: the process answers.
#[utoipa::path(get, path = "/healthz", responses((status = 200, description = "alive")))]
pub async fn healthz() -> &'static str {
    "ok\n"
}

/// Ready: the models are loaded and warmed.
#[utoipa::path(get, path = "/readyz", responses((status = 200, description = "ready"), (status = 503, body = ErrorBody)))]
pub async fn readyz(State(state): State<Arc<AppState>>) -> Result<&'static str, ApiError> {
    state.engine().map(|_| "ready\n").ok_or_else(ApiError::not_ready)
}

/// Prometheus metrics.
#[utoipa::path(get, path = "/metrics", responses((status = 200, content_type = "text/plain", body = String)))]
pub async fn metrics(State(state): State<Arc<AppState>>) -> Response {
    use std::sync::atomic::Ordering;
    let g = &state.pool.gauges;
    let text = state.metrics.render(
        state.pool.workers(),
        g.busy.load(Ordering::SeqCst),
        g.queued.load(Ordering::SeqCst),
        state.pool.capacity(),
    );
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text).into_response()
}

/// The OpenAPI document.
pub async fn openapi() -> Response {
    Json(ApiDoc::openapi()).into_response()
}

/// JSON 404 for unknown paths.
pub async fn not_found() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such route; see /openapi.json")
}

/// Checks the bearer token on `/v1` routes when keys are configured, and names the cell.
pub async fn authenticate(State(state): State<Arc<AppState>>, mut request: Request, next: Next) -> Response {
    let cell = if state.keys.enabled() && request.uri().path().starts_with("/v1/") {
        let token = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::trim);
        match token.and_then(|t| state.keys.cell_of(t)) {
            Some(cell) => cell.to_string(),
            None => {
                let mut response = ApiError::new(
                    StatusCode::UNAUTHORIZED,
                    "unauthorized",
                    "a valid bearer token is required",
                )
                .into_response();
                response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
                response.extensions_mut().insert(Cell("unauthenticated".to_string()));
                return response;
            }
        }
    } else {
        "-".to_string()
    };
    request.extensions_mut().insert(Cell(cell.clone()));
    let mut response = next.run(request).await;
    response.extensions_mut().insert(Cell(cell));
    response
}

/// Request ids, metrics and one log line per request.
pub async fn observe(State(state): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let started = Instant::now();
    let route = request
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    let incoming = request
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| {
            !v.is_empty()
                && v.len() <= 64
                && v.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        })
        .map(str::to_string);
    let id = incoming
        .unwrap_or_else(|| format!("lp-{:x}", NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)));
    let method = request.method().clone();
    let _in_flight = state.metrics.enter();
    let mut response = next.run(request).await;
    let status = response.status().as_u16();
    let cell = response.extensions().get::<Cell>().map_or_else(|| "-".to_string(), |c| c.0.clone());
    let elapsed = started.elapsed();
    state.metrics.record_request(&route, status, &cell, elapsed);
    if let Ok(v) = HeaderValue::from_str(&id) {
        response.headers_mut().insert("x-request-id", v);
    }
    tracing::info!(request_id = %id, %method, route = %route, status, cell = %cell, ms = ms(elapsed), "request");
    response
}
