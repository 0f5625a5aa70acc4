//! Load benchmark: 1, 4 and 16 concurrent clients posting simulator frames
//! to `/v1/refine` over loopback sockets, against the real server started in
//! this process.
//!
//! `cargo bench -p server --bench load` — prints, per level: throughput,
//! p50/p99 latency, the share of 503s, the share of time spent outside the
//! engine (HTTP, body and image decoding), and the process RSS before and
//! after. Settings from the environment: `LOAD_SECONDS` per level (10),
//! `LOAD_STRATEGY` (cem_warm), `LOAD_WORKERS` (cores), `LOAD_QUEUE` (16).

use std::sync::Arc;
use std::time::{Duration, Instant};

mod common;

use common::{env, one_request, percentile, ready_state, rss_mib, sim_frames, Sample};

fn main() -> anyhow::Result<()> {
    let seconds: u64 = env("LOAD_SECONDS", 10);
    let strategy: String = env("LOAD_STRATEGY", "cem_warm".to_string());
    let workers: usize = env("LOAD_WORKERS", std::thread::available_parallelism().map_or(1, usize::from));
    let queue: usize = env("LOAD_QUEUE", 16);
    let frames = sim_frames(8);
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let rss_start = rss_mib();
    let (state, _) =
        ready_state(&["--workers".into(), workers.to_string(), "--queue".into(), queue.to_string()])?;
    println!(
        "server: {workers} workers, queue {queue}, 1 ONNX Runtime thread per session; /v1/refine?strategy={strategy}; \
         {} frames of 640x480 PNG ({} KiB each); {seconds} s per level",
        frames.len(),
        frames[0].len() / 1024
    );
    println!("RSS: {rss_start:.0} MiB before loading, {:.0} MiB loaded and warmed", rss_mib());
    println!(
        "\n| clients | requests | throughput | p50 | p99 | 503 share | outside the engine | RSS after |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        tokio::spawn(server::run(listener, None, state, std::future::pending()));
        let path = format!("/v1/refine?strategy={strategy}");
        let frames = Arc::new(frames);
        for clients in [1usize, 4, 16] {
            let until = Instant::now() + Duration::from_secs(seconds);
            let tasks: Vec<_> = (0..clients)
                .map(|c| {
                    let (frames, path) = (Arc::clone(&frames), path.clone());
                    tokio::spawn(async move {
                        let mut samples = Vec::new();
                        let mut k = c;
                        while Instant::now() < until {
                            let s = one_request(addr, &path, &frames[k % frames.len()]).await;
                            if s.status == 503 {
                                tokio::time::sleep(Duration::from_millis(50)).await;
                            }
                            samples.push(s);
                            k += 1;
                        }
                        samples
                    })
                })
                .collect();
            let mut samples = Vec::new();
            for t in tasks {
                samples.extend(t.await.unwrap_or_default());
            }
            let ok: Vec<&Sample> = samples.iter().filter(|s| s.status == 200).collect();
            let shed = samples.iter().filter(|s| s.status == 503).count();
            let mut latencies: Vec<Duration> = ok.iter().map(|s| s.latency).collect();
            latencies.sort();
            let total_ms: f64 = ok.iter().map(|s| s.latency.as_secs_f64() * 1e3).sum();
            let engine_ms: f64 = ok.iter().map(|s| s.engine_ms).sum();
            println!(
                "| {clients} | {} | {:.2} req/s | {:.0} ms | {:.0} ms | {:.1} % | {:.1} % | {:.0} MiB |",
                samples.len(),
                ok.len() as f64 / seconds as f64,
                percentile(&latencies, 0.5),
                percentile(&latencies, 0.99),
                100.0 * shed as f64 / samples.len().max(1) as f64,
                100.0 * (total_ms - engine_ms).max(0.0) / total_ms.max(1e-9),
                rss_mib()
            );
        }
        anyhow::Ok(())
    })?;
    Ok(())
}
