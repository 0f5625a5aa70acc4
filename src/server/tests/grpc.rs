//! The gRPC front over a real socket, with the committed models.

use std::sync::{Arc, LazyLock};

use server::grpc::pb::latentpick_client::LatentpickClient;
use server::grpc::pb::{FrameRequest, RenderTemplateRequest};
use server::input::Limits;
use server::state::{model_versions, ApiKeys, AppState};
use server::workers::WorkerPool;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

static PNG: LazyLock<Vec<u8>> = LazyLock::new(|| {
    let r = render(&Scene::generate(SceneConfig::new(Preset::Poses, 3)));
    let rgb = image::RgbImage::from_raw(r.width as u32, r.height as u32, r.rgb).expect("frame");
    let mut png = Vec::new();
    rgb.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).expect("png");
    png
});

#[tokio::test]
async fn every_operation_answers_over_grpc_and_errors_map_to_codes() {
    let state = AppState::new(WorkerPool::new(2, 8), Limits::default(), ApiKeys::default());
    let models = Models::load(
        &default_models_dir(),
        SessionOptions { sessions: 2, intra_threads: 1, device: vision::Device::Cpu },
    )
    .expect("models");
    state.install(
        Arc::new(engine::Engine::new(models)),
        model_versions(&default_models_dir()).expect("versions"),
    );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let http = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let serving = tokio::spawn(server::run(http, Some(listener), Arc::clone(&state), async {
        let _ = stopped.await;
    }));
    let mut client = LatentpickClient::connect(format!("http://{addr}")).await.expect("connect");
    let frame = |params: &str| FrameRequest {
        image: PNG.clone(),
        media_type: "image/png".into(),
        params_json: params.into(),
    };

    let detect = client.detect(frame("")).await.expect("detect").into_inner();
    assert!(detect.detections.len() >= 5 && detect.detections[0].r#box.len() == 4);
    assert_eq!(detect.image.expect("size").width, 640);

    let update = client
        .update_template(frame(r#"{"strategy": "cem", "return_template": true}"#))
        .await
        .expect("update")
        .into_inner();
    assert_eq!(update.latent.len(), 4);
    assert!(update.best_score >= 0.68 && !update.template_png.is_empty());
    assert_eq!(update.search.expect("search").strategy, "cem");

    let z = update.latent.iter().map(f32::to_string).collect::<Vec<_>>().join(",");
    let matched =
        client.r#match(frame(&format!(r#"{{"latent": "{z}"}}"#))).await.expect("match").into_inner();
    assert!((matched.best_score - update.best_score).abs() < 1e-3);

    let refine =
        client.refine(frame(r#"{"strategy": "reconstruction"}"#)).await.expect("refine").into_inner();
    assert!(refine.detections.iter().all(|d| d.match_score.is_some()));
    assert!(refine.models.expect("models").decoder.len() == 12);

    let png = client
        .render_template(RenderTemplateRequest { latent: vec![0.0, 0.5, -0.5, 1.0] })
        .await
        .expect("png")
        .into_inner();
    assert_eq!(image::load_from_memory(&png.png).expect("png").width(), 64);

    for (request, code, needle) in [
        (frame(r#"{"strategy": "magic"}"#), tonic::Code::InvalidArgument, "invalid_params"),
        (frame("not json"), tonic::Code::InvalidArgument, "invalid_json"),
        (
            FrameRequest { media_type: "image/gif".into(), ..frame("") },
            tonic::Code::InvalidArgument,
            "unsupported_media_type",
        ),
        (
            FrameRequest { image: b"junk".to_vec(), ..frame("") },
            tonic::Code::InvalidArgument,
            "invalid_image",
        ),
    ] {
        let status = client.refine(request).await.expect_err("bad request");
        assert_eq!(status.code(), code, "{status:?}");
        assert!(status.message().starts_with(needle), "{status:?}");
    }
    let bad_latent =
        client.render_template(RenderTemplateRequest { latent: vec![1.0, 2.0] }).await.expect_err("short");
    assert_eq!(bad_latent.code(), tonic::Code::InvalidArgument);

    stop.send(()).expect("stop");
    serving.await.expect("join").expect("serve");
}
