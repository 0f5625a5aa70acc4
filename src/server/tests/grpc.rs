//! The gRPC front over a real socket, with the committed models.

use std::sync::{Arc, LazyLock};

use server::grpc::pb::latentpick_client::LatentpickClient;
use server::grpc::pb::{
    DetectRequest, Frame, MatchRequest, RefineRequest, RefineStrategy, RenderTemplateRequest,
    TemplateRequest, UpdateStrategy,
};
use server::input::Limits;
use server::state::{model_versions, ApiKeys, AppState};
use server::workers::WorkerPool;
use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use vision::models::default_models_dir;
use vision::{Models, SessionOptions};

fn encoded(format: image::ImageFormat) -> Vec<u8> {
    let r = render(&Scene::generate(SceneConfig::new(Preset::Poses, 3)));
    let rgb = image::RgbImage::from_raw(r.width as u32, r.height as u32, r.rgb).expect("frame");
    let mut bytes = Vec::new();
    rgb.write_to(&mut std::io::Cursor::new(&mut bytes), format).expect("encode");
    bytes
}

static PNG: LazyLock<Vec<u8>> = LazyLock::new(|| encoded(image::ImageFormat::Png));

#[tokio::test]
async fn every_operation_answers_over_grpc_and_errors_map_to_codes() {
    let state = AppState::new(WorkerPool::new(2, 8), Limits::default(), ApiKeys::default());
    let models = Models::load(
        &default_models_dir(),
        SessionOptions { sessions: 2, intra_threads: 1, device: vision::Device::Cpu, cpu_arena: true },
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
    let frame = || Some(Frame { image: PNG.clone(), media_type: "image/png".into(), ..Frame::default() });

    let detect = client
        .detect(DetectRequest { frame: frame(), confidence: Some(0.25), ..DetectRequest::default() })
        .await
        .expect("detect")
        .into_inner();
    assert!(detect.detections.len() >= 5 && detect.detections[0].r#box.len() == 4);
    assert_eq!(detect.image.expect("size").width, 640);

    let update = client
        .update_template(TemplateRequest {
            frame: frame(),
            strategy: UpdateStrategy::Cem as i32,
            return_template: Some(true),
            ..TemplateRequest::default()
        })
        .await
        .expect("update")
        .into_inner();
    assert_eq!(update.latent.len(), 4);
    assert!(update.best_score >= 0.68 && !update.template_png.is_empty());
    assert_eq!(update.search.expect("search").strategy, "cem");

    let matched = client
        .r#match(MatchRequest { frame: frame(), latent: update.latent.clone(), ..MatchRequest::default() })
        .await
        .expect("match")
        .into_inner();
    assert!((matched.best_score - update.best_score).abs() < 1e-3);
    let symmetry = update.template_symmetry.expect("template_symmetry");
    assert!(symmetry > 0.8 && matched.template_symmetry == Some(symmetry), "{symmetry} {matched:?}");

    // A region: every box lies inside it, in frame pixels.
    let roi = Some(Frame { roi: vec![320.0, 0.0, 640.0, 480.0], ..frame().expect("frame") });
    let right = client
        .refine(RefineRequest {
            frame: roi,
            strategy: RefineStrategy::Reconstruction as i32,
            ..RefineRequest::default()
        })
        .await
        .expect("refine")
        .into_inner();
    assert!(!right.detections.is_empty());
    assert!(right.detections.iter().all(|d| d.match_score.is_some() && d.r#box[0] >= 320.0));
    assert!(right.detections.iter().all(|d| d.template_symmetry.is_some_and(|s| (-1.0..=1.0).contains(&s))));
    // The default rank is the match times YOLO's confidence; RANK_MATCH the match alone.
    let product = |d: &server::grpc::pb::RefinedDetection| d.match_score.expect("match") * d.yolo_confidence;
    assert!(right.detections.iter().all(|d| (d.score - product(d)).abs() < 1e-6));
    let by_match = client
        .refine(RefineRequest {
            frame: Some(Frame { roi: vec![320.0, 0.0, 640.0, 480.0], ..frame().expect("frame") }),
            strategy: RefineStrategy::Reconstruction as i32,
            rank: server::grpc::pb::Rank::Match as i32,
            ..RefineRequest::default()
        })
        .await
        .expect("refine")
        .into_inner();
    assert!(by_match.detections.iter().all(|d| Some(d.score) == d.match_score));
    assert!(right.models.expect("models").decoder.len() == 12);

    let png = client
        .render_template(RenderTemplateRequest { latent: vec![0.0, 0.5, -0.5, 1.0] })
        .await
        .expect("png")
        .into_inner();
    assert_eq!(image::load_from_memory(&png.png).expect("png").width(), 64);

    let refine = |r: RefineRequest| RefineRequest { frame: r.frame.or_else(frame), ..r };
    // PNG and JPEG bodies cut in half are refused, not decoded half grey.
    let jpeg = encoded(image::ImageFormat::Jpeg);
    for (request, code, needle) in [
        (
            refine(RefineRequest { strategy: 17, ..RefineRequest::default() }),
            tonic::Code::InvalidArgument,
            "invalid_params: strategy 17",
        ),
        (
            refine(RefineRequest { rank: 9, ..RefineRequest::default() }),
            tonic::Code::InvalidArgument,
            "invalid_params: rank 9",
        ),
        (
            refine(RefineRequest { accept_threshold: Some(3.0), ..RefineRequest::default() }),
            tonic::Code::InvalidArgument,
            "invalid_params: accept_threshold",
        ),
        (
            refine(RefineRequest { proposal_threshold: Some(f32::NAN), ..RefineRequest::default() }),
            tonic::Code::InvalidArgument,
            "invalid_params: proposal_threshold",
        ),
        (
            refine(RefineRequest {
                frame: Some(Frame { roi: vec![1.0, 2.0], ..frame().expect("frame") }),
                ..RefineRequest::default()
            }),
            tonic::Code::InvalidArgument,
            "invalid_params",
        ),
        (
            refine(RefineRequest {
                frame: Some(Frame { media_type: "image/gif".into(), ..frame().expect("frame") }),
                ..RefineRequest::default()
            }),
            tonic::Code::InvalidArgument,
            "unsupported_media_type",
        ),
        (
            refine(RefineRequest {
                frame: Some(Frame { image: b"junk".to_vec(), ..frame().expect("frame") }),
                ..RefineRequest::default()
            }),
            tonic::Code::InvalidArgument,
            "invalid_image",
        ),
        (
            refine(RefineRequest {
                frame: Some(Frame { image: PNG[..PNG.len() / 2].to_vec(), ..frame().expect("frame") }),
                ..RefineRequest::default()
            }),
            tonic::Code::InvalidArgument,
            "invalid_image",
        ),
        (
            refine(RefineRequest {
                frame: Some(Frame {
                    image: jpeg[..jpeg.len() / 2].to_vec(),
                    media_type: "image/jpeg".into(),
                    ..frame().expect("frame")
                }),
                ..RefineRequest::default()
            }),
            tonic::Code::InvalidArgument,
            "invalid_image",
        ),
    ] {
        let status = client.refine(request).await.expect_err("bad request");
        assert_eq!(status.code(), code, "{status:?}");
        assert!(status.message().starts_with(needle), "{status:?}");
    }
    let no_latent = client
        .r#match(MatchRequest { frame: frame(), ..MatchRequest::default() })
        .await
        .expect_err("no latent");
    assert_eq!(no_latent.code(), tonic::Code::InvalidArgument);
    assert!(no_latent.message().contains("give latent"), "{no_latent:?}");
    let bad_latent =
        client.render_template(RenderTemplateRequest { latent: vec![1.0, 2.0] }).await.expect_err("short");
    assert_eq!(bad_latent.code(), tonic::Code::InvalidArgument);

    stop.send(()).expect("stop");
    serving.await.expect("join").expect("serve");
}
