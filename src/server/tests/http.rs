//! The HTTP API in process (`oneshot`) and over real sockets, with the committed models.
//!
//! Needs the ONNX Runtime library (`bash deploy/install-onnxruntime.sh`).

use std::sync::{Arc, LazyLock};
use std::time::Duration;

use axum::body::Body;
use axum::http::{header, Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::Value;
use server::input::Limits;
use server::state::{model_versions, ApiKeys, AppState};
use server::workers::WorkerPool;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tower::ServiceExt;
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

static ENGINE: LazyLock<Arc<engine::Engine>> = LazyLock::new(|| {
    let options =
        SessionOptions { sessions: 2, intra_threads: 1, device: vision::Device::Cpu, cpu_arena: true };
    let models = Models::load(&default_models_dir(), options).unwrap_or_else(|e| panic!("models: {e}"));
    Arc::new(engine::Engine::new(models))
});

/// A 640x480 coin scene as PNG, and its raw gray pixels.
static FRAME: LazyLock<(Vec<u8>, Vec<u8>)> = LazyLock::new(|| {
    let r = render(&Scene::generate(SceneConfig::new(Preset::Coins, 2)));
    let rgb = image::RgbImage::from_raw(r.width as u32, r.height as u32, r.rgb).expect("frame");
    let mut png = Vec::new();
    rgb.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).expect("png");
    let gray = image::DynamicImage::ImageRgb8(rgb).into_luma8().into_raw();
    (png, gray)
});

fn state_with(workers: usize, queue: usize, limits: Limits, keys: ApiKeys) -> Arc<AppState> {
    let state = AppState::new(WorkerPool::new(workers, queue), limits, keys);
    state.install(Arc::clone(&ENGINE), model_versions(&default_models_dir()).expect("versions"));
    state
}

fn ready_state() -> Arc<AppState> {
    state_with(2, 8, Limits::default(), ApiKeys::default())
}

fn post(uri: &str, content_type: &str, body: Vec<u8>) -> Request<Body> {
    Request::post(uri).header(header::CONTENT_TYPE, content_type).body(Body::from(body)).expect("request")
}

async fn send(state: &Arc<AppState>, request: Request<Body>) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let response = server::router(Arc::clone(state)).oneshot(request).await.expect("infallible");
    let (parts, body) = response.into_parts();
    let bytes = body.collect().await.expect("body").to_bytes().to_vec();
    (parts.status, parts.headers, bytes)
}

async fn json(state: &Arc<AppState>, request: Request<Body>) -> (StatusCode, Value) {
    let (status, _, body) = send(state, request).await;
    let value = serde_json::from_slice(&body)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&body)));
    (status, value)
}

fn png() -> Vec<u8> {
    FRAME.0.clone()
}

#[tokio::test]
async fn refine_answers_with_scored_detections_timings_and_model_versions() {
    let state = ready_state();
    let (status, headers, body) =
        send(&state, post("/v1/refine?strategy=cem_warm&return_templates=true", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{}", String::from_utf8_lossy(&body));
    let v: Value = serde_json::from_slice(&body).expect("json");
    assert_eq!(v["image"], serde_json::json!({"width": 640, "height": 480}));
    let detections = v["detections"].as_array().expect("detections");
    assert!(detections.len() >= 5);
    let d = &detections[0];
    assert_eq!(d["box"].as_array().expect("box").len(), 4);
    assert!(d["match_score"].as_f64().is_some() && d["latent"].as_array().is_some_and(|l| l.len() == 4));
    assert!(d["template_png"].as_str().is_some_and(|s| s.starts_with("iVBOR")), "base64 PNG");
    // Each box reports its own template's symmetry; a nut's is high.
    let symmetry = |d: &Value| d["template_symmetry"].as_f64().unwrap_or_else(|| panic!("symmetry in {d}"));
    assert!(detections.iter().all(|d| (-1.0..=1.0).contains(&symmetry(d))));
    assert!(detections.iter().filter(|d| d["accepted"] == true).any(|d| symmetry(d) > 0.8), "{v}");
    assert!(v["timings"]["detect_ms"].as_f64().expect("detect") > 0.0);
    assert!(
        v["timings"]["total_ms"].as_f64().expect("total")
            >= v["timings"]["compute_ms"].as_f64().expect("compute")
    );
    assert_eq!(v["models"]["detector"].as_str().expect("version").len(), 12);
    let timing = headers.get("server-timing").and_then(|h| h.to_str().ok()).expect("Server-Timing");
    assert!(timing.contains("detect;dur=") && timing.contains("total;dur="));
    assert!(headers.get("x-request-id").is_some());
}

#[tokio::test]
async fn refine_ranks_by_match_times_confidence_unless_asked_for_the_match_alone() {
    let state = ready_state();
    let score_of = |v: &Value| -> Vec<(f64, f64, f64)> {
        v["detections"]
            .as_array()
            .expect("detections")
            .iter()
            .map(|d| {
                let num = |k: &str| d[k].as_f64().unwrap_or_else(|| panic!("{k} in {d}"));
                (num("score"), num("match_score"), num("yolo_confidence"))
            })
            .collect()
    };
    let (status, v) = json(&state, post("/v1/refine?seed=2", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    for (score, matched, confidence) in score_of(&v) {
        assert!((score - matched * confidence).abs() < 1e-5, "default: {score} vs {matched} x {confidence}");
    }
    let (status, v) = json(&state, post("/v1/refine?seed=2&rank=match", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert!(score_of(&v).iter().all(|(score, matched, _)| score == matched));
    let (status, v) = json(&state, post("/v1/refine?rank=confidence", "image/png", png())).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(v.to_string().contains("match_times_confidence"), "{v}");
}

#[tokio::test]
async fn a_frame_beyond_what_the_server_may_hold_is_refused_at_once_and_the_next_one_served() {
    let state = state_with(1, 1, Limits::default(), ApiKeys::default());
    // 1 worker and 1 queue place: 4 frames may be held at once.
    let permits = AppState::frame_permits(&state.pool);
    assert_eq!(permits, 4);
    let held = Arc::clone(&state.frames).try_acquire_many_owned(permits as u32).expect("every permit");
    let (status, v) = json(&state, post("/v1/detect", "image/png", png())).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{v}");
    assert!(v.to_string().contains("overloaded"), "{v}");
    drop(held);
    let (status, v) = json(&state, post("/v1/detect", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(state.frames.available_permits(), permits, "each request gives its permit back");
}

#[tokio::test]
async fn raw_gray_and_multipart_bodies_give_the_same_answer_as_png_of_the_same_pixels() {
    let state = ready_state();
    let gray = FRAME.1.clone();
    let (s1, raw) =
        json(&state, post("/v1/detect?width=640&height=480", "application/octet-stream", gray.clone())).await;
    assert_eq!(s1, StatusCode::OK, "{raw}");
    let mut body = b"--B\r\nContent-Disposition: form-data; name=\"params\"\r\n\r\n{\"width\": 640, \"height\": 480}\r\n--B\r\nContent-Disposition: form-data; name=\"image\"\r\nContent-Type: application/octet-stream\r\n\r\n".to_vec();
    body.extend_from_slice(&gray);
    body.extend_from_slice(b"\r\n--B--\r\n");
    let (s2, multi) = json(&state, post("/v1/detect", "multipart/form-data; boundary=B", body)).await;
    assert_eq!(s2, StatusCode::OK, "{multi}");
    assert_eq!(raw["detections"], multi["detections"]);
    assert!(!raw["detections"].as_array().expect("boxes").is_empty());
}

#[tokio::test]
async fn template_update_returns_a_latent_that_match_then_finds_again() {
    let state = ready_state();
    let (status, v) =
        json(&state, post("/v1/template?return_template=true&seed=4", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let latent: Vec<f64> =
        v["latent"].as_array().expect("latent").iter().map(|x| x.as_f64().expect("num")).collect();
    assert_eq!(latent.len(), 4);
    assert!(v["best_score"].as_f64().expect("score") >= 0.68);
    assert_eq!(v["search"]["strategy"], "cem");
    assert!(v["search"]["iterations"].as_u64().expect("iterations") >= 1);
    assert!(v["template_png"].as_str().is_some());
    let peaks = v["detections"].as_array().expect("peaks");
    assert!(!peaks.is_empty() && peaks[0]["center"].as_array().is_some());
    let z = latent.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
    let (status, m) = json(&state, post(&format!("/v1/match?latent={z}"), "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{m}");
    assert!((m["best_score"].as_f64().expect("best") - v["best_score"].as_f64().expect("best")).abs() < 1e-3);
    // A nut's template is point symmetric, and the match reports the same template's.
    let symmetry = v["template_symmetry"].as_f64().expect("template_symmetry");
    assert!(symmetry > 0.8, "{v}");
    assert!((m["template_symmetry"].as_f64().expect("template_symmetry") - symmetry).abs() < 1e-4, "{m}");
    // Windows reaching past the frame's edges score the inside ones as before, and more.
    let (status, past) =
        json(&state, post(&format!("/v1/match?latent={z}&past_edge_px=24"), "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{past}");
    assert!(past["best_score"].as_f64().expect("best") >= m["best_score"].as_f64().expect("best") - 1e-6);
    let count = |r: &serde_json::Value| r["detections"].as_array().expect("peaks").len();
    assert!(count(&past) >= count(&m), "{past}");
    let (status, warm) =
        json(&state, post(&format!("/v1/template?strategy=cem_warm&latent={z}"), "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{warm}");
    let (status, linear) = json(&state, post("/v1/template?strategy=linear:150", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{linear}");
    assert!(linear["search"]["library_index"].as_u64().is_some());
    assert_eq!(linear["search"]["evaluations"], 150);
}

#[tokio::test]
async fn a_region_of_interest_reports_boxes_in_frame_pixels() {
    let state = ready_state();
    let (status, whole) = json(&state, post("/v1/detect", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK);
    let (status, part) = json(&state, post("/v1/detect?roi=320,0,640,480", "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{part}");
    assert_eq!(part["image"]["width"], 320);
    for b in part["detections"].as_array().expect("boxes") {
        assert!(b["box"][0].as_f64().expect("x1") >= 320.0 - 1.0);
    }
    let right_half = whole["detections"]
        .as_array()
        .expect("boxes")
        .iter()
        .filter(|b| b["box"][0].as_f64().unwrap_or(0.0) > 340.0)
        .count();
    assert!(part["detections"].as_array().expect("boxes").len() >= right_half.saturating_sub(1));
}

#[tokio::test]
async fn template_png_health_readiness_metrics_and_openapi_answer() {
    let state = ready_state();
    let (status, headers, body) =
        send(&state, Request::get("/v1/template.png?z=0,0.5,-0.5,1").body(Body::empty()).expect("req")).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(headers[header::CONTENT_TYPE], "image/png");
    let img = image::load_from_memory(&body).expect("png");
    assert_eq!((img.width(), img.height()), (64, 64));
    for path in ["/healthz", "/readyz"] {
        assert_eq!(
            send(&state, Request::get(path).body(Body::empty()).expect("req")).await.0,
            StatusCode::OK
        );
    }
    let (_, _, metrics) = send(&state, Request::get("/metrics").body(Body::empty()).expect("req")).await;
    let text = String::from_utf8(metrics).expect("text");
    assert!(text.contains("latentpick_requests_total{route=\"/v1/template.png\",status=\"200\""), "{text}");
    assert!(text.contains("latentpick_queue_wait_seconds_count{route=\"/v1/template.png\"} 1"));
    assert!(text.contains("latentpick_workers 2"));
    let (status, doc) = json(&state, Request::get("/openapi.json").body(Body::empty()).expect("req")).await;
    assert_eq!(status, StatusCode::OK);
    assert!(doc["paths"]["/v1/refine"]["post"].is_object());
}

#[tokio::test]
async fn every_bad_input_gets_its_status_and_a_json_error() {
    let small = Limits { max_body_bytes: 4 << 20, max_side: 1024, max_pixels: 400_000 };
    let state = state_with(2, 8, small, ApiKeys::default());
    let mut big_png = Vec::new();
    image::GrayImage::new(700, 700)
        .write_to(&mut std::io::Cursor::new(&mut big_png), image::ImageFormat::Png)
        .expect("png");
    let nan_z = "/v1/match?latent=0,NaN,0,0";
    let cases: Vec<(Request<Body>, StatusCode, &str)> = vec![
        (
            post("/v1/refine", "image/png", vec![0u8; 5 << 20]),
            StatusCode::PAYLOAD_TOO_LARGE,
            "payload_too_large",
        ),
        (post("/v1/refine", "image/png", big_png), StatusCode::PAYLOAD_TOO_LARGE, "image_too_large"),
        (
            post("/v1/refine", "image/gif", png()),
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
        ),
        (
            post("/v1/refine", "image/png", b"\x89PNG\r\n\x1a\ngarbage".to_vec()),
            StatusCode::BAD_REQUEST,
            "invalid_image",
        ),
        (post("/v1/refine", "image/jpeg", png()), StatusCode::BAD_REQUEST, "invalid_image"),
        (
            post("/v1/refine", "multipart/form-data; boundary=Z", b"--Z\r\nbroken".to_vec()),
            StatusCode::BAD_REQUEST,
            "invalid_multipart",
        ),
        (
            post(
                "/v1/refine",
                "multipart/form-data; boundary=Z",
                b"--Z\r\nContent-Disposition: form-data; name=\"params\"\r\n\r\n{not json\r\n--Z--\r\n"
                    .to_vec(),
            ),
            StatusCode::BAD_REQUEST,
            "invalid_json",
        ),
        (
            post("/v1/refine?stratgy=cem", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/refine?strategy=magic", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/refine?proposal_threshold=2", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (post(nan_z, "image/png", png()), StatusCode::UNPROCESSABLE_ENTITY, "invalid_params"),
        (
            post("/v1/match?latent=0,0,0", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (post("/v1/match", "image/png", png()), StatusCode::UNPROCESSABLE_ENTITY, "invalid_params"),
        (
            post("/v1/match?latent=0,0,0,0&past_edge_px=33", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/template?past_edge_px=-1", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/template?strategy=cem_warm", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/template?strategy=linear:999999", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/detect?roi=0,0,900,100", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/refine?roi=0,0,30,30", "image/png", png()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (
            post("/v1/detect?width=10&height=10", "application/octet-stream", vec![0u8; 99]),
            StatusCode::BAD_REQUEST,
            "invalid_image",
        ),
        (
            Request::get("/v1/template.png?z=1,2").body(Body::empty()).expect("req"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_params",
        ),
        (Request::get("/nowhere").body(Body::empty()).expect("req"), StatusCode::NOT_FOUND, "not_found"),
    ];
    for (request, status, code) in cases {
        let what = format!("{} {}", request.method(), request.uri());
        let (got, body) = json(&state, request).await;
        assert_eq!(got, status, "{what}: {body}");
        assert_eq!(body["error"]["code"], code, "{what}: {body}");
        assert!(body["error"]["message"].as_str().is_some_and(|m| !m.is_empty()));
    }
}

#[tokio::test]
async fn api_keys_gate_the_v1_routes_and_name_the_cell_in_metrics() {
    let keys = ApiKeys::parse("cell-7:0123456789abcdef0123").expect("keys");
    let state = state_with(2, 8, Limits::default(), keys);
    let (status, body) = json(&state, post("/v1/detect", "image/png", png())).await;
    assert_eq!((status, body["error"]["code"].as_str()), (StatusCode::UNAUTHORIZED, Some("unauthorized")));
    let wrong = Request::post("/v1/detect")
        .header(header::AUTHORIZATION, "Bearer nope")
        .header(header::CONTENT_TYPE, "image/png")
        .body(Body::from(png()))
        .expect("req");
    assert_eq!(send(&state, wrong).await.0, StatusCode::UNAUTHORIZED);
    let right = Request::post("/v1/detect")
        .header(header::AUTHORIZATION, "Bearer 0123456789abcdef0123")
        .header(header::CONTENT_TYPE, "image/png")
        .body(Body::from(png()))
        .expect("req");
    assert_eq!(send(&state, right).await.0, StatusCode::OK);
    assert_eq!(
        send(&state, Request::get("/healthz").body(Body::empty()).expect("req")).await.0,
        StatusCode::OK,
        "health stays open"
    );
    let (_, _, metrics) = send(&state, Request::get("/metrics").body(Body::empty()).expect("req")).await;
    assert!(String::from_utf8_lossy(&metrics).contains("cell=\"cell-7\""));
}

#[tokio::test]
async fn readiness_turns_on_only_once_the_models_are_installed() {
    let state = AppState::new(WorkerPool::new(1, 4), Limits::default(), ApiKeys::default());
    let (status, body) = json(&state, Request::get("/readyz").body(Body::empty()).expect("req")).await;
    assert_eq!(
        (status, body["error"]["code"].as_str()),
        (StatusCode::SERVICE_UNAVAILABLE, Some("not_ready"))
    );
    let (status, _) = json(&state, post("/v1/refine", "image/png", png())).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(
        send(&state, Request::get("/healthz").body(Body::empty()).expect("req")).await.0,
        StatusCode::OK
    );
    server::warm_up(&ENGINE).expect("warm-up");
    state.install(Arc::clone(&ENGINE), model_versions(&default_models_dir()).expect("versions"));
    assert_eq!(
        send(&state, Request::get("/readyz").body(Body::empty()).expect("req")).await.0,
        StatusCode::OK
    );
}

/// Holds the only worker with a slow request; returns when it is running.
async fn occupy(state: &Arc<AppState>) -> tokio::task::JoinHandle<StatusCode> {
    let slow = {
        let state = Arc::clone(state);
        tokio::spawn(async move {
            send(&state, post("/v1/refine?strategy=cem&samples=600", "image/png", png())).await.0
        })
    };
    while state.pool.gauges.busy.load(std::sync::atomic::Ordering::SeqCst) == 0 {
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    slow
}

#[tokio::test]
async fn a_full_queue_sheds_with_503_and_retry_after_instead_of_hanging() {
    let state = state_with(1, 0, Limits::default(), ApiKeys::default());
    let slow = occupy(&state).await;
    let started = std::time::Instant::now();
    let (status, headers, body) = send(&state, post("/v1/detect", "image/png", png())).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{}", String::from_utf8_lossy(&body));
    assert!(headers.get(header::RETRY_AFTER).is_some());
    assert!(started.elapsed() < Duration::from_millis(500), "shedding must answer at once");
    assert_eq!(slow.await.expect("join"), StatusCode::OK);
}

#[tokio::test]
async fn a_request_that_cannot_start_before_its_deadline_gets_504() {
    let state = state_with(1, 4, Limits::default(), ApiKeys::default());
    let slow = occupy(&state).await;
    let (status, body) = json(&state, post("/v1/detect?deadline_ms=5", "image/png", png())).await;
    assert_eq!(
        (status, body["error"]["code"].as_str()),
        (StatusCode::GATEWAY_TIMEOUT, Some("deadline_exceeded"))
    );
    assert_eq!(slow.await.expect("join"), StatusCode::OK);
}

#[tokio::test]
async fn best_so_far_answers_200_with_partial_results_when_the_deadline_passes_mid_search() {
    // Searches that cannot end by themselves (200 steps, a determinant
    // ratio no search reaches) and a deadline a loaded machine's worker
    // still picks the job up within (with 1 ms the job sometimes started
    // late and was refused with 504).
    let endless = "deadline_ms=300&best_so_far=true&det_ratio=1e-300&max_iterations=200";
    let state = ready_state();
    let (status, v) =
        json(&state, post(&format!("/v1/refine?strategy=cem&{endless}"), "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["partial"], true);
    let (status, v) = json(&state, post(&format!("/v1/template?{endless}"), "image/png", png())).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["partial"], true);
    let (status, v) = json(&state, post("/v1/refine?strategy=reconstruction", "image/png", png())).await;
    assert_eq!((status, &v["partial"]), (StatusCode::OK, &Value::Bool(false)));
}

/// Sends one HTTP/1.1 request over a socket and returns the status code and body.
async fn over_socket(addr: std::net::SocketAddr, path: &str, body: &[u8]) -> (u16, String) {
    let mut stream = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST {path} HTTP/1.1\r\nHost: test\r\nContent-Type: image/png\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await.expect("head");
    stream.write_all(body).await.expect("body");
    let mut reply = Vec::new();
    stream.read_to_end(&mut reply).await.expect("reply");
    let text = String::from_utf8_lossy(&reply).to_string();
    let status = text.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    (status, text)
}

#[tokio::test]
async fn a_real_socket_serves_and_graceful_shutdown_finishes_the_request_in_flight() {
    let state = ready_state();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(server::run(listener, None, state, async move {
        let _ = stopped.await;
    }));
    let (status, text) = over_socket(addr, "/v1/detect", &png()).await;
    assert_eq!(status, 200, "{text}");
    assert!(text.contains("\"detections\""));
    // A slow request is in flight when shutdown begins; it still completes.
    let in_flight = tokio::spawn(async move { over_socket(addr, "/v1/refine?strategy=cem", &png()).await });
    tokio::time::sleep(Duration::from_millis(150)).await;
    stop.send(()).expect("stop");
    let (status, text) = in_flight.await.expect("join");
    assert_eq!(status, 200, "{text}");
    tokio::time::timeout(Duration::from_secs(30), server)
        .await
        .expect("server stops")
        .expect("join")
        .expect("serve");
    assert!(tokio::net::TcpStream::connect(addr).await.is_err(), "no longer listening");
}

#[test]
fn the_checked_in_openapi_document_is_current() {
    use utoipa::OpenApi;
    let current = server::http::ApiDoc::openapi().to_pretty_json().expect("json") + "\n";
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../api/openapi.json");
    if std::env::var_os("LATENTPICK_UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, &current).expect("write api/openapi.json");
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == current,
        "api/openapi.json is stale: run LATENTPICK_UPDATE_OPENAPI=1 cargo test -p server --test http the_checked_in_openapi_document_is_current"
    );
}
