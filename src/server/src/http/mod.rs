//! The HTTP front: handlers over [`crate::ops`], the auth and observation
//! middleware, the OpenAPI document; [`error`] maps an operation's error to
//! an HTTP answer.

pub mod error;

use std::sync::Arc;
use std::time::Instant;

use api::{DetectResponse, ErrorBody, MatchResponse, RefineResponse, TemplateResponse, Timings};
use axum::body::Body;
use axum::extract::{Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::OpenApi;

use crate::convert::ms;
use crate::error::{ErrorKind, OpError};
use crate::ops::{self, engine_of, FrameInput, WithPngs};
use crate::state::AppState;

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

/// The cell a request's API key names (set by the auth layer).
#[derive(Debug, Clone)]
pub struct Cell(pub String);

async fn read_body(state: &AppState, headers: &HeaderMap, body: Body) -> Result<bytes::Bytes, OpError> {
    let limit = state.limits.max_body_bytes;
    let declared =
        headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    let too_large =
        || OpError::too_large("payload_too_large", format!("the body is above the {limit}-byte limit"));
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(too_large());
    }
    axum::body::to_bytes(body, limit).await.map_err(|_| too_large())
}

/// A frame request as the operations read it: the body (within the size
/// limit), its media type and the query string.
pub struct FrameRequest(FrameInput);

impl axum::extract::FromRequest<Arc<AppState>> for FrameRequest {
    type Rejection = OpError;

    async fn from_request(request: Request, state: &Arc<AppState>) -> Result<Self, OpError> {
        let (parts, body) = request.into_parts();
        let body = read_body(state, &parts.headers, body).await?;
        let header = |name| parts.headers.get(name).and_then(|v: &HeaderValue| v.to_str().ok());
        let content_type = header(header::CONTENT_TYPE).map(str::to_string);
        let query = parts.uri.query().map(str::to_string);
        Ok(Self(FrameInput { content_type, query, extra: serde_json::Map::new(), body }))
    }
}

/// An operation's answer, which carries its timings.
trait Timed: Serialize {
    fn timings(&self) -> &Timings;
}

macro_rules! timed {
    ($($t:ty),*) => {$(
        impl Timed for $t {
            fn timings(&self) -> &Timings {
                &self.timings
            }
        }
    )*};
}
timed!(RefineResponse, TemplateResponse, MatchResponse, DetectResponse);

/// Answers with JSON and a `Server-Timing` header.
fn answer<T: Timed>(body: T) -> Result<Response, OpError> {
    let timings = *body.timings();
    let mut response = Json(body).into_response();
    let header_value = format!(
        "queue;dur={:.1}, image;dur={:.1}, detect;dur={:.1}, decode;dur={:.1}, encode;dur={:.1}, match;dur={:.1}, total;dur={:.1}",
        timings.queue_ms, timings.decode_image_ms, timings.detect_ms, timings.decode_ms, timings.encode_ms,
        timings.match_ms, timings.total_ms
    );
    if let Ok(v) = HeaderValue::from_str(&header_value) {
        response.headers_mut().insert("server-timing", v);
    }
    Ok(response)
}

/// A PNG as the JSON's base64 field.
fn base64_of(png: Option<Vec<u8>>) -> Option<String> {
    png.map(|p| crate::convert::base64_png(&p))
}

/// The hybrid (paper §4.2): YOLO proposals re-scored by adaptive templates.
#[utoipa::path(post, path = "/v1/refine",
    request_body(description = "image/png, image/jpeg, raw gray (application/octet-stream with width and height), or multipart/form-data with image and params (JSON, fields of RefineParams); parameters may also come in the query",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = RefineResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn refine(
    State(state): State<Arc<AppState>>,
    FrameRequest(input): FrameRequest,
) -> Result<Response, OpError> {
    let WithPngs { mut response, pngs } = ops::refine(&state, input).await?;
    for (detection, png) in response.detections.iter_mut().zip(pngs) {
        detection.template_png = base64_of(png);
    }
    answer(response)
}

/// Template update on the frame (paper §3.5).
#[utoipa::path(post, path = "/v1/template",
    request_body(description = "the image as for /v1/refine; parameters: TemplateParams",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = TemplateResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn template(
    State(state): State<Arc<AppState>>,
    FrameRequest(input): FrameRequest,
) -> Result<Response, OpError> {
    let WithPngs { mut response, pngs } = ops::template(&state, input).await?;
    response.template_png = base64_of(pngs.into_iter().next().flatten());
    answer(response)
}

/// Full-frame matching of a given latent (paper §4.1).
#[utoipa::path(post, path = "/v1/match",
    request_body(description = "the image as for /v1/refine; parameters: MatchParams (latent required)",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = MatchResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn match_latent(
    State(state): State<Arc<AppState>>,
    FrameRequest(input): FrameRequest,
) -> Result<Response, OpError> {
    answer(ops::match_latent(&state, input).await?)
}

/// YOLO alone.
#[utoipa::path(post, path = "/v1/detect",
    request_body(description = "the image as for /v1/refine; parameters: DetectParams",
        content((Vec<u8> = "image/png"), (Vec<u8> = "image/jpeg"), (Vec<u8> = "application/octet-stream"), (Vec<u8> = "multipart/form-data"))),
    responses((status = 200, body = DetectResponse), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody), (status = 503, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn detect(
    State(state): State<Arc<AppState>>,
    FrameRequest(input): FrameRequest,
) -> Result<Response, OpError> {
    answer(ops::detect(&state, input).await?)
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
) -> Result<Response, OpError> {
    engine_of(&state)?;
    let Query(q) = query.map_err(|e| OpError::invalid_params(format!("give z=a,b,c,d: {e}")))?;
    let object = serde_json::json!({ "latent": q.z });
    let params: api::MatchParams =
        serde_json::from_value(object).map_err(|e| OpError::invalid_params(e.to_string()))?;
    let latent = params.latent.ok_or_else(|| OpError::invalid_params("give z=a,b,c,d"))?;
    let png = ops::render(&state, latent).await?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

/// Alive: the process answers.
#[utoipa::path(get, path = "/healthz", responses((status = 200, description = "alive")))]
pub async fn healthz() -> &'static str {
    "ok\n"
}

/// Ready: the models are loaded and warmed.
#[utoipa::path(get, path = "/readyz", responses((status = 200, description = "ready"), (status = 503, body = ErrorBody)))]
pub async fn readyz(State(state): State<Arc<AppState>>) -> Result<&'static str, OpError> {
    state.engine().map(|_| "ready\n").ok_or_else(OpError::not_ready)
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
pub async fn not_found() -> OpError {
    OpError::new(ErrorKind::NotFound, "not_found", "no such route; see /openapi.json")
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
                let mut response =
                    OpError::new(ErrorKind::Unauthorized, "unauthorized", "a valid bearer token is required")
                        .into_response();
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
