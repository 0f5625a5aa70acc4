//! Prometheus metrics, rendered in the text exposition format.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

/// Upper bounds of the latency buckets, seconds.
const BUCKETS: [f64; 14] =
    [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0];

#[derive(Debug, Clone, Default)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (bound, count) in BUCKETS.iter().zip(self.counts.iter_mut()) {
            if seconds <= *bound {
                *count += 1;
            }
        }
        self.count += 1;
        self.sum += seconds;
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (bound, count) in BUCKETS.iter().zip(self.counts) {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{bound}\"}} {count}");
        }
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}", self.count);
        let _ = writeln!(out, "{name}_sum{{{labels}}} {}", self.sum);
        let _ = writeln!(out, "{name}_count{{{labels}}} {}", self.count);
    }
}

#[derive(Debug, Default)]
struct Series {
    /// (route, status, cell) → count.
    requests: BTreeMap<(String, u16, String), u64>,
    /// route → request latency.
    latency: BTreeMap<String, Histogram>,
    /// route → time waiting for a worker.
    queue_wait: BTreeMap<String, Histogram>,
    /// route → time a worker spent.
    compute: BTreeMap<String, Histogram>,
}

/// The server's metrics.
#[derive(Debug, Default)]
pub struct Metrics {
    series: Mutex<Series>,
    in_flight: AtomicI64,
}

impl Metrics {
    /// Counts a finished request and its latency.
    pub fn record_request(&self, route: &str, status: u16, cell: &str, latency: Duration) {
        let mut s = self.series.lock().unwrap_or_else(PoisonError::into_inner);
        *s.requests.entry((route.to_string(), status, cell.to_string())).or_default() += 1;
        s.latency.entry(route.to_string()).or_default().observe(latency.as_secs_f64());
    }

    /// Records how a job split between waiting for a worker and computing.
    pub fn record_job(&self, route: &str, queued: Duration, compute: Duration) {
        let mut s = self.series.lock().unwrap_or_else(PoisonError::into_inner);
        s.queue_wait.entry(route.to_string()).or_default().observe(queued.as_secs_f64());
        s.compute.entry(route.to_string()).or_default().observe(compute.as_secs_f64());
    }

    /// One more request in flight; the guard takes it back.
    pub fn enter(&self) -> InFlight<'_> {
        self.in_flight.fetch_add(1, Ordering::SeqCst);
        InFlight(self)
    }

    /// The text exposition, with the worker pool's live gauges.
    pub fn render(&self, workers: usize, busy: usize, queued: usize, queue_capacity: usize) -> String {
        let s = self.series.lock().unwrap_or_else(PoisonError::into_inner);
        let mut out = String::new();
        out.push_str("# HELP latentpick_requests_total Requests by route, status and cell.\n");
        out.push_str("# TYPE latentpick_requests_total counter\n");
        for ((route, status, cell), n) in &s.requests {
            let _ = writeln!(
                out,
                "latentpick_requests_total{{route=\"{route}\",status=\"{status}\",cell=\"{cell}\"}} {n}"
            );
        }
        for (name, help, map) in [
            ("latentpick_request_seconds", "Request latency by route.", &s.latency),
            ("latentpick_queue_wait_seconds", "Time waiting for a worker, by route.", &s.queue_wait),
            ("latentpick_compute_seconds", "Time a worker spent, by route.", &s.compute),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
            for (route, h) in map {
                h.render(&mut out, name, &format!("route=\"{route}\""));
            }
        }
        for (name, help, value) in [
            (
                "latentpick_in_flight_requests",
                "Requests being served.",
                self.in_flight.load(Ordering::SeqCst),
            ),
            ("latentpick_workers", "Worker threads.", workers as i64),
            ("latentpick_workers_busy", "Workers running a job.", busy as i64),
            ("latentpick_queue_depth", "Jobs waiting for a worker.", queued as i64),
            ("latentpick_queue_capacity", "Room in the queue.", queue_capacity as i64),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {value}");
        }
        out
    }
}

/// A request in flight; dropping it counts it out.
pub struct InFlight<'a>(&'a Metrics);

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_and_histograms_render_in_prometheus_text() {
        let m = Metrics::default();
        m.record_request("/v1/refine", 200, "cell-a", Duration::from_millis(30));
        m.record_request("/v1/refine", 200, "cell-a", Duration::from_millis(300));
        m.record_job("/v1/refine", Duration::from_millis(2), Duration::from_millis(25));
        let _guard = m.enter();
        let text = m.render(2, 1, 0, 8);
        assert!(
            text.contains("latentpick_requests_total{route=\"/v1/refine\",status=\"200\",cell=\"cell-a\"} 2")
        );
        assert!(text.contains("latentpick_request_seconds_bucket{route=\"/v1/refine\",le=\"0.05\"} 1"));
        assert!(text.contains("latentpick_request_seconds_count{route=\"/v1/refine\"} 2"));
        assert!(text.contains("latentpick_queue_wait_seconds_count{route=\"/v1/refine\"} 1"));
        assert!(text.contains("latentpick_in_flight_requests 1"));
        assert!(text.contains("latentpick_workers_busy 1"));
    }
}
