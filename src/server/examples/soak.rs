//! Soak run: many clients of mixed `/v1/refine`, `/v1/template` and
//! `/v1/match` against the real server in this process, for minutes, with
//! the process RSS sampled every 10 s.
//!
//! `MALLOC_ARENA_MAX=2 cargo run --release -p server --example soak` (CI
//! runs the built `target/release/examples/soak` with `SOAK_SECONDS=60
//! SOAK_CHECK=1`).
//! Prints the RSS table, then per operation: requests, p50/p99, answers by
//! status; and throughput, the peak RSS against the loaded-and-warm RSS, and
//! the growth over the run's last part. Settings from the environment:
//! `SOAK_SECONDS` (600), `SOAK_CLIENTS` (16), `SOAK_CPU_ARENA` (true or
//! false; unset: the server's default, `--cpu-arena`), `SOAK_WORKERS` (cores), `SOAK_QUEUE`
//! (16). Run it as the server image runs, with `MALLOC_ARENA_MAX=2`
//! ([`server::MALLOC_ARENAS`]). With `SOAK_CHECK=1` it exits 1 on any 5xx other than 503/504, or
//! on RSS growth above `SOAK_MAX_GROWTH` (0.10) from 20 s in to the end
//! (the rise of the least-squares line through the readings, over their
//! mean: one reading's swing with the requests in flight is not growth).

#[path = "../benches/common/mod.rs"]
mod common;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{env, one_request, percentile, ready_state, rss_mib, sim_frames, Sample};

/// The operations a client cycles through, by its index.
const OPS: [&str; 3] = ["refine", "template", "match"];

/// One RSS reading: seconds into the run, MiB, requests answered by then.
#[derive(Debug, Clone, Copy)]
struct Reading {
    at_s: f64,
    rss_mib: f64,
    answered: usize,
}

fn path_of(op: &str, latent: &str) -> String {
    match op {
        "refine" => "/v1/refine?strategy=cem_warm".to_string(),
        "template" => "/v1/template?strategy=cem".to_string(),
        _ => format!("/v1/match?latent={latent}"),
    }
}

/// RSS growth over the readings from `from_s` seconds in to the end: the
/// least-squares line's rise over that span, as a share of its mean (one
/// reading's swing with the requests in flight is not growth). `None` with
/// fewer than three readings there.
fn growth_from(readings: &[Reading], from_s: f64) -> Option<f64> {
    let span: Vec<&Reading> = readings.iter().filter(|r| r.at_s >= from_s).collect();
    if span.len() < 3 {
        return None;
    }
    let n = span.len() as f64;
    let (mean_t, mean_r) =
        (span.iter().map(|r| r.at_s).sum::<f64>() / n, span.iter().map(|r| r.rss_mib).sum::<f64>() / n);
    let cov: f64 = span.iter().map(|r| (r.at_s - mean_t) * (r.rss_mib - mean_r)).sum();
    let var: f64 = span.iter().map(|r| (r.at_s - mean_t).powi(2)).sum();
    let slope = cov / var.max(1e-9);
    let length = span[span.len() - 1].at_s - span[0].at_s;
    Some(slope * length / mean_r)
}

fn main() -> anyhow::Result<()> {
    let seconds: u64 = env("SOAK_SECONDS", 600);
    let clients: usize = env("SOAK_CLIENTS", 16);
    let workers: usize = env("SOAK_WORKERS", std::thread::available_parallelism().map_or(1, usize::from));
    let queue: usize = env("SOAK_QUEUE", 16);
    let check = std::env::var("SOAK_CHECK").is_ok_and(|v| v == "1");
    let max_growth: f64 = env("SOAK_MAX_GROWTH", 0.10);
    let frames = Arc::new(sim_frames(8));
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let mut flags = vec!["--workers".to_string(), workers.to_string(), "--queue".into(), queue.to_string()];
    if let Ok(arena) = std::env::var("SOAK_CPU_ARENA") {
        flags.extend(["--cpu-arena".to_string(), arena]);
    }
    let (state, args) = ready_state(&flags)?;
    let warm = rss_mib();
    println!(
        "soak: {clients} clients of refine (cem_warm), template (cem) and match for {seconds} s; {workers} workers, \
         queue {queue}, CPU arena {}, MALLOC_ARENA_MAX {}; RSS loaded and warm {warm:.0} MiB",
        if args.cpu_arena { "on" } else { "off" },
        std::env::var("MALLOC_ARENA_MAX").unwrap_or_else(|_| "unset (glibc's default)".into())
    );
    let samples: Arc<Mutex<Vec<(&'static str, Sample)>>> = Arc::default();
    let readings = runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        tokio::spawn(server::run(listener, None, state, std::future::pending()));
        let latent = "0.28,-0.12,-0.64,-0.26";
        let started = Instant::now();
        let until = started + Duration::from_secs(seconds);
        let tasks: Vec<_> = (0..clients)
            .map(|c| {
                let (frames, samples) = (Arc::clone(&frames), Arc::clone(&samples));
                tokio::spawn(async move {
                    let op = OPS[c % OPS.len()];
                    let path = path_of(op, latent);
                    let mut k = c;
                    while Instant::now() < until {
                        let s = one_request(addr, &path, &frames[k % frames.len()]).await;
                        let busy = s.status == 503;
                        samples.lock().map(|mut v| v.push((op, s))).ok();
                        if busy {
                            tokio::time::sleep(Duration::from_millis(50)).await;
                        }
                        k += 1;
                    }
                })
            })
            .collect();
        let mut readings = vec![Reading { at_s: 0.0, rss_mib: rss_mib(), answered: 0 }];
        println!("\n| t | RSS | answered in the last 10 s |\n|---|---|---|");
        while Instant::now() < until {
            tokio::time::sleep(Duration::from_secs(10).min(until.saturating_duration_since(Instant::now())))
                .await;
            let answered = samples.lock().map(|v| v.len()).unwrap_or(0);
            let r = Reading { at_s: started.elapsed().as_secs_f64(), rss_mib: rss_mib(), answered };
            let last = readings.last().map_or(0, |p| p.answered);
            println!("| {:.0} s | {:.0} MiB | {} |", r.at_s, r.rss_mib, r.answered - last);
            readings.push(r);
        }
        for t in tasks {
            t.await.ok();
        }
        anyhow::Ok(readings)
    })?;
    let samples = std::mem::take(&mut *samples.lock().map_err(|_| anyhow::anyhow!("samples lock"))?);
    println!("\n| operation | requests | p50 | p99 | answers by status |\n|---|---|---|---|---|");
    let mut bad = 0usize;
    for op in OPS {
        let mine: Vec<&Sample> = samples.iter().filter(|(o, _)| *o == op).map(|(_, s)| s).collect();
        let mut by_status: BTreeMap<u16, usize> = BTreeMap::new();
        for s in &mine {
            *by_status.entry(s.status).or_default() += 1;
        }
        bad +=
            by_status.iter().filter(|(s, _)| !matches!(**s, 200 | 503 | 504)).map(|(_, n)| n).sum::<usize>();
        let mut ok: Vec<Duration> = mine.iter().filter(|s| s.status == 200).map(|s| s.latency).collect();
        ok.sort();
        let statuses: Vec<String> = by_status.iter().map(|(s, n)| format!("{s}: {n}")).collect();
        println!(
            "| {op} | {} | {:.0} ms | {:.0} ms | {} |",
            mine.len(),
            percentile(&ok, 0.5),
            percentile(&ok, 0.99),
            statuses.join(", ")
        );
    }
    let answered_ok = samples.iter().filter(|(_, s)| s.status == 200).count();
    let peak = readings.iter().map(|r| r.rss_mib).fold(warm, f64::max);
    let last_from = (seconds as f64 - 480.0).max(seconds as f64 * 0.2);
    let percent = |g: Option<f64>| g.map_or("n/a".to_string(), |g| format!("{:+.1} %", 100.0 * g));
    let growth_20s = growth_from(&readings, 20.0);
    println!(
        "\nthroughput {:.2} req/s (200s); peak RSS {peak:.0} MiB = {:.2}x the loaded-and-warm {warm:.0} MiB; \
         growth (fitted line) {} from {last_from:.0} s in to the end, {} from 20 s in; \
         answers other than 200/503/504: {bad}",
        answered_ok as f64 / seconds as f64,
        peak / warm,
        percent(growth_from(&readings, last_from)),
        percent(growth_20s),
    );
    if check {
        let mut failures = Vec::new();
        if bad > 0 {
            failures.push(format!("{bad} answers other than 200, 503 and 504"));
        }
        match growth_20s {
            Some(g) if g > max_growth => failures.push(format!(
                "RSS grew {:.1} % after 20 s (limit {:.0} %)",
                100.0 * g,
                100.0 * max_growth
            )),
            Some(_) => {}
            None => failures.push("too short to measure growth: run at least 50 s".into()),
        }
        if answered_ok == 0 {
            failures.push("no request answered 200".into());
        }
        if !failures.is_empty() {
            anyhow::bail!("soak check failed: {}", failures.join("; "));
        }
        println!("soak check: passed");
    }
    Ok(())
}
