//! A gRPC client of `latentpick serve`: update the template on a frame, then refine.
//!
//! `cargo run --release -p server --example grpc_client -- frame.png [http://127.0.0.1:50051]`

use server::grpc::pb::latentpick_client::LatentpickClient;
use server::grpc::pb::{Frame, RefineRequest, RefineStrategy, TemplateRequest, UpdateStrategy};

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let frame = args.next().ok_or_else(|| anyhow::anyhow!("usage: grpc_client FRAME.png [URL]"))?;
    let url = args.next().unwrap_or_else(|| "http://127.0.0.1:50051".to_string());
    let image = std::fs::read(&frame)?;
    let mut client = LatentpickClient::connect(url).await?.max_decoding_message_size(64 << 20);
    let frame = || Some(Frame { image: image.clone(), media_type: "image/png".into(), ..Frame::default() });
    let update = client
        .update_template(TemplateRequest {
            frame: frame(),
            strategy: UpdateStrategy::Cem as i32,
            ..TemplateRequest::default()
        })
        .await?
        .into_inner();
    println!(
        "template: latent {:?}, best score {:.3}, {} peaks",
        update.latent,
        update.best_score,
        update.detections.len()
    );
    let refine = client
        .refine(RefineRequest {
            frame: frame(),
            strategy: RefineStrategy::CemWarm as i32,
            ..RefineRequest::default()
        })
        .await?
        .into_inner();
    let accepted = refine.detections.iter().filter(|d| d.accepted).count();
    println!("refine: {} proposals, {accepted} accepted", refine.detections.len());
    Ok(())
}
