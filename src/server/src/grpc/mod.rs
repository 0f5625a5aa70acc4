//! The gRPC front (tonic): the same operations as `/v1`, from
//! `api/latentpick.proto`, each with its own typed request ([`params`] reads
//! it as the HTTP API's parameters).

mod params;

use std::sync::Arc;

use tonic::{Request, Response, Status};

use crate::error::{ErrorKind, OpError};
use crate::ops::{self, FrameInput};
use crate::state::AppState;

/// Generated messages and service traits of `latentpick.v1`.
#[allow(missing_docs, clippy::all)]
pub mod pb {
    tonic::include_proto!("latentpick.v1");
}

use pb::latentpick_server::{Latentpick, LatentpickServer};

/// An [`OpError`] as a gRPC status; the message starts with the error's
/// code, as the HTTP API's body names it.
pub fn status_of(e: &OpError) -> Status {
    use tonic::Code;
    let code = match e.kind {
        ErrorKind::Unauthorized => Code::Unauthenticated,
        ErrorKind::Overloaded | ErrorKind::NotReady => Code::Unavailable,
        ErrorKind::DeadlineExceeded => Code::DeadlineExceeded,
        ErrorKind::TooLarge => Code::ResourceExhausted,
        ErrorKind::Malformed | ErrorKind::InvalidParams | ErrorKind::UnsupportedMedia => {
            Code::InvalidArgument
        }
        ErrorKind::NotFound => Code::Unimplemented,
        ErrorKind::Internal => Code::Internal,
    };
    Status::new(code, format!("{}: {}", e.code, e.message))
}

/// The service over the shared state.
#[derive(Debug, Clone)]
pub struct Service {
    state: Arc<AppState>,
}

impl Service {
    /// A tonic server for the state, with message limits from its request limits.
    pub fn server(state: Arc<AppState>) -> LatentpickServer<Service> {
        let limit = state.limits.max_body_bytes + (64 << 10);
        LatentpickServer::new(Service { state })
            .max_decoding_message_size(limit)
            .max_encoding_message_size(limit)
    }

    fn authorize<T>(&self, request: &Request<T>) -> Result<(), Status> {
        if !self.state.keys.enabled() {
            return Ok(());
        }
        let token = request
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::trim);
        match token.and_then(|t| self.state.keys.cell_of(t)) {
            Some(_) => Ok(()),
            None => Err(Status::unauthenticated("unauthorized: a valid bearer token is required")),
        }
    }

    /// Runs one call, recording it in the metrics under `route`: the
    /// request is read by `input` (its typed fields as the HTTP API's
    /// parameters), then handed to `work`.
    async fn call<R, T, F, Fut>(
        &self,
        route: &str,
        request: Request<R>,
        input: fn(R) -> Result<FrameInput, Status>,
        work: F,
    ) -> Result<Response<T>, Status>
    where
        F: FnOnce(Arc<AppState>, FrameInput) -> Fut,
        Fut: std::future::Future<Output = Result<T, OpError>>,
    {
        let started = std::time::Instant::now();
        let _in_flight = self.state.metrics.enter();
        let result = match self.authorize(&request) {
            Ok(()) => match input(request.into_inner()) {
                Ok(input) => work(Arc::clone(&self.state), input).await.map_err(|e| status_of(&e)),
                Err(status) => Err(status),
            },
            Err(status) => Err(status),
        };
        let code = match &result {
            Ok(_) => 200,
            Err(s) => 1000 + s.code() as u16,
        };
        self.state.metrics.record_request(route, code, "-", started.elapsed());
        result.map(Response::new)
    }
}

fn boxed(b: [f32; 4]) -> Vec<f32> {
    b.to_vec()
}

fn timings(t: &api::Timings) -> pb::Timings {
    pb::Timings {
        queue_ms: t.queue_ms,
        decode_image_ms: t.decode_image_ms,
        detect_ms: t.detect_ms,
        decode_ms: t.decode_ms,
        encode_ms: t.encode_ms,
        match_ms: t.match_ms,
        compute_ms: t.compute_ms,
        total_ms: t.total_ms,
    }
}

fn models(m: &api::ModelVersions) -> pb::ModelVersions {
    pb::ModelVersions {
        detector: m.detector.clone(),
        decoder: m.decoder.clone(),
        encoder: m.encoder.clone(),
        template_library: m.template_library.clone(),
    }
}

fn size(s: api::ImageSize) -> pb::ImageSize {
    pb::ImageSize { width: s.width, height: s.height }
}

fn peak(p: &api::MatchPeak) -> pb::MatchPeak {
    pb::MatchPeak {
        r#box: boxed(p.bbox),
        center: p.center.to_vec(),
        score: p.score,
        seal_score: p.seal_score,
    }
}

/// The `i`th PNG of an answer, empty when there is none.
fn png_at(pngs: &[Option<Vec<u8>>], i: usize) -> Vec<u8> {
    pngs.get(i).cloned().flatten().unwrap_or_default()
}

#[tonic::async_trait]
impl Latentpick for Service {
    async fn refine(
        &self,
        request: Request<pb::RefineRequest>,
    ) -> Result<Response<pb::RefineResponse>, Status> {
        self.call("grpc Refine", request, params::refine, |state, input| async move {
            let ops::WithPngs { response: r, pngs } = ops::refine(&state, input).await?;
            Ok(pb::RefineResponse {
                image: Some(size(r.image)),
                detections: r
                    .detections
                    .iter()
                    .enumerate()
                    .map(|(i, d)| pb::RefinedDetection {
                        r#box: boxed(d.bbox),
                        yolo_confidence: d.yolo_confidence,
                        match_score: d.match_score,
                        seal_score: d.seal_score,
                        template_symmetry: d.template_symmetry,
                        grasp_point: d.grasp_point.map(|p| p.to_vec()).unwrap_or_default(),
                        score: d.score,
                        accepted: d.accepted,
                        latent: d.latent.map(|z| z.to_vec()).unwrap_or_default(),
                        iterations: d.iterations,
                        template_png: png_at(&pngs, i),
                        source: d.source.clone().unwrap_or_default(),
                    })
                    .collect(),
                timings: Some(timings(&r.timings)),
                models: Some(models(&r.models)),
                partial: r.partial,
            })
        })
        .await
    }

    async fn update_template(
        &self,
        request: Request<pb::TemplateRequest>,
    ) -> Result<Response<pb::TemplateResponse>, Status> {
        self.call("grpc UpdateTemplate", request, params::template, |state, input| async move {
            let ops::WithPngs { response: t, pngs } = ops::template(&state, input).await?;
            Ok(pb::TemplateResponse {
                image: Some(size(t.image)),
                latent: t.latent.to_vec(),
                best_score: t.best_score,
                detections: t.detections.iter().map(peak).collect(),
                search: Some(pb::SearchSummary {
                    strategy: t.search.strategy.clone(),
                    iterations: t.search.iterations,
                    evaluations: t.search.evaluations,
                    stop: t.search.stop.clone().unwrap_or_default(),
                    library_index: t.search.library_index,
                    trace: t
                        .search
                        .trace
                        .iter()
                        .map(|s| pb::SearchStep {
                            iteration: s.iteration,
                            best_score: s.best_score,
                            mean_elite_score: s.mean_elite_score,
                            det: s.det,
                        })
                        .collect(),
                }),
                template_png: png_at(&pngs, 0),
                timings: Some(timings(&t.timings)),
                models: Some(models(&t.models)),
                partial: t.partial,
                template_symmetry: t.template_symmetry,
            })
        })
        .await
    }

    async fn r#match(
        &self,
        request: Request<pb::MatchRequest>,
    ) -> Result<Response<pb::MatchResponse>, Status> {
        self.call("grpc Match", request, params::matching, |state, input| async move {
            let m = ops::match_latent(&state, input).await?;
            Ok(pb::MatchResponse {
                image: Some(size(m.image)),
                detections: m.detections.iter().map(peak).collect(),
                best_score: m.best_score,
                timings: Some(timings(&m.timings)),
                models: Some(models(&m.models)),
                template_symmetry: m.template_symmetry,
            })
        })
        .await
    }

    async fn detect(
        &self,
        request: Request<pb::DetectRequest>,
    ) -> Result<Response<pb::DetectResponse>, Status> {
        self.call("grpc Detect", request, params::detect, |state, input| async move {
            let d = ops::detect(&state, input).await?;
            Ok(pb::DetectResponse {
                image: Some(size(d.image)),
                detections: d
                    .detections
                    .iter()
                    .map(|b| pb::DetectedBox { r#box: boxed(b.bbox), confidence: b.confidence })
                    .collect(),
                timings: Some(timings(&d.timings)),
                models: Some(models(&d.models)),
            })
        })
        .await
    }

    async fn render_template(
        &self,
        request: Request<pb::RenderTemplateRequest>,
    ) -> Result<Response<pb::RenderTemplateResponse>, Status> {
        self.authorize(&request)?;
        let latent = request.into_inner().latent;
        let latent: [f32; 4] = latent.try_into().map_err(|v: Vec<f32>| {
            Status::invalid_argument(format!("invalid_params: a latent has 4 values, got {}", v.len()))
        })?;
        if latent.iter().any(|v| !v.is_finite()) {
            return Err(Status::invalid_argument("invalid_params: the latent must be finite"));
        }
        let png = ops::render(&self.state, latent).await.map_err(|e| status_of(&e))?;
        Ok(Response::new(pb::RenderTemplateResponse { png }))
    }
}
