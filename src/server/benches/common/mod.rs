//! What the load benchmark and the soak run share: a ready server state
//! built as `latentpick serve` builds it, settings from the environment,
//! process RSS, simulator frames, one raw HTTP request over loopback,
//! percentiles.

#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use server::state::{ApiKeys, AppState};
use server::workers::WorkerPool;
use server::ServeArgs;

use sim::render::render;
use sim::scene::{Preset, Scene, SceneConfig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// `latentpick serve`'s flags alone, for [`ready_state`].
#[derive(Debug, Parser)]
struct Flags {
    #[command(flatten)]
    serve: ServeArgs,
}

/// A server state with its models loaded and every session warmed, by
/// `server::load` as `latentpick serve` does, from `flags` (e.g.
/// `["--workers", "2"]`) over the defaults and any `LATENTPICK_*`
/// variables; with the flags as parsed. The API is open (no keys).
pub fn ready_state(flags: &[String]) -> anyhow::Result<(Arc<AppState>, ServeArgs)> {
    let args =
        Flags::try_parse_from(std::iter::once("bench".to_string()).chain(flags.iter().cloned()))?.serve;
    let state =
        AppState::new(WorkerPool::new(args.worker_count(), args.queue), args.limits(), ApiKeys::default());
    server::load(&state, &args)?;
    Ok((state, args))
}

/// `key` from the environment, parsed, or `default`.
pub fn env<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// This process's resident set, MiB.
pub fn rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(0.0);
    kib / 1024.0
}

/// One request's answer.
pub struct Sample {
    /// HTTP status (0: no answer).
    pub status: u16,
    /// Wall time of the request.
    pub latency: Duration,
    /// Server-side engine time (compute) plus queue wait, from the JSON timings.
    pub engine_ms: f64,
}

/// POSTs `body` as a PNG to `path` on a fresh connection.
pub async fn one_request(addr: SocketAddr, path: &str, body: &[u8]) -> Sample {
    let started = Instant::now();
    let mut reply = Vec::new();
    if let Ok(mut stream) = tokio::net::TcpStream::connect(addr).await {
        let head = format!(
            "POST {path} HTTP/1.1\r\nHost: bench\r\nContent-Type: image/png\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            body.len()
        );
        let _ = stream.write_all(head.as_bytes()).await;
        let _ = stream.write_all(body).await;
        let _ = stream.read_to_end(&mut reply).await;
    }
    let latency = started.elapsed();
    let text = String::from_utf8_lossy(&reply);
    let status = text.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let engine_ms = text
        .split("\r\n\r\n")
        .nth(1)
        .and_then(|b| serde_json::from_str::<serde_json::Value>(b).ok())
        .map_or(0.0, |v| {
            v["timings"]["compute_ms"].as_f64().unwrap_or(0.0)
                + v["timings"]["queue_ms"].as_f64().unwrap_or(0.0)
        });
    Sample { status, latency, engine_ms }
}

/// The `p` quantile of sorted latencies, ms (NaN for none).
pub fn percentile(sorted: &[Duration], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i].as_secs_f64() * 1e3
}

/// `n` 640x480 PNG frames of the poses preset (seeds 500 on).
pub fn sim_frames(n: u64) -> Vec<Vec<u8>> {
    (0..n)
        .map(|seed| {
            let r = render(&Scene::generate(SceneConfig::new(Preset::Poses, 500 + seed)));
            let rgb = image::RgbImage::from_raw(r.width as u32, r.height as u32, r.rgb).expect("frame");
            let mut png = Vec::new();
            rgb.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).expect("png");
            png
        })
        .collect()
}
