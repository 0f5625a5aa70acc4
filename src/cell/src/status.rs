//! The cell's own small HTTP endpoint for dashboards: `/status` (JSON) and
//! `/metrics` (Prometheus text).

use std::sync::{Arc, Mutex};

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;

/// What the cell is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CellState {
    /// Starting: arm and camera being prepared.
    #[default]
    Starting,
    /// Picking.
    Running,
    /// The server is down or busy; retrying with backoff.
    WaitingForServer,
    /// Stopped by the halt rule or the attempt limit.
    Halted,
    /// Stopped by an error (arm, camera, a rejected request).
    Failed,
}

/// The cell's counters and state, as `/status` shows them.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CellStatus {
    /// What it is doing.
    pub state: CellState,
    /// `template` or `hybrid`.
    pub mode: String,
    /// The trial's id.
    pub trial: String,
    /// Frames captured.
    pub frames: u64,
    /// Pick attempts.
    pub attempts: u64,
    /// Successful picks.
    pub successes: u64,
    /// Template updates asked for.
    pub template_updates: u64,
    /// Frames in a row with nothing above threshold.
    pub consecutive_below: u32,
    /// Requests retried after a server failure.
    pub server_retries: u64,
    /// Answers thrown away because their frame was too old or the arm had moved.
    pub stale_discarded: u64,
    /// Targets refused by the calibration (outside the workspace or Z limits).
    pub refused_targets: u64,
    /// Camera errors retried.
    pub camera_errors: u64,
    /// Whether the last request reached the server.
    pub server_up: bool,
    /// The template in use (template mode).
    pub latent: Option<api::Latent>,
    /// Best score of the last frame.
    pub last_best_score: Option<f32>,
    /// Last error, in words.
    pub last_error: Option<String>,
}

/// Shared status, written by the loop and read by the endpoint.
pub type StatusBoard = Arc<Mutex<CellStatus>>;

/// The status router.
pub fn router(board: StatusBoard) -> Router {
    Router::new().route("/status", get(status)).route("/metrics", get(metrics)).with_state(board)
}

async fn status(State(board): State<StatusBoard>) -> Json<CellStatus> {
    Json(board.lock().map(|s| s.clone()).unwrap_or_default())
}

/// The status as Prometheus text.
pub fn prometheus(s: &CellStatus) -> String {
    let mut out = String::new();
    let mut counter = |name: &str, help: &str, kind: &str, value: f64| {
        out.push_str(&format!(
            "# HELP latentpick_cell_{name} {help}\n# TYPE latentpick_cell_{name} {kind}\n"
        ));
        out.push_str(&format!("latentpick_cell_{name} {value}\n"));
    };
    counter("frames_total", "Frames captured.", "counter", s.frames as f64);
    counter("pick_attempts_total", "Pick attempts.", "counter", s.attempts as f64);
    counter("pick_successes_total", "Successful picks.", "counter", s.successes as f64);
    counter(
        "template_updates_total",
        "Template updates asked of the server.",
        "counter",
        s.template_updates as f64,
    );
    counter(
        "server_retries_total",
        "Requests retried after a server failure.",
        "counter",
        s.server_retries as f64,
    );
    counter("stale_discarded_total", "Answers discarded as stale.", "counter", s.stale_discarded as f64);
    counter(
        "refused_targets_total",
        "Targets refused by the calibration.",
        "counter",
        s.refused_targets as f64,
    );
    counter("camera_errors_total", "Camera errors retried.", "counter", s.camera_errors as f64);
    counter(
        "consecutive_below_threshold",
        "Frames in a row below threshold.",
        "gauge",
        f64::from(s.consecutive_below),
    );
    counter(
        "server_up",
        "1 when the last request reached the server.",
        "gauge",
        f64::from(u8::from(s.server_up)),
    );
    let state =
        serde_json::to_value(s.state).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
    out.push_str("# HELP latentpick_cell_state The cell's state (1 on the current one).\n# TYPE latentpick_cell_state gauge\n");
    out.push_str(&format!("latentpick_cell_state{{state=\"{state}\"}} 1\n"));
    out
}

async fn metrics(State(board): State<StatusBoard>) -> impl IntoResponse {
    let text = board.lock().map(|s| prometheus(&s)).unwrap_or_default();
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tower::ServiceExt;

    #[tokio::test]
    async fn status_and_metrics_show_the_board() {
        let board: StatusBoard = Arc::default();
        if let Ok(mut s) = board.lock() {
            s.attempts = 7;
            s.successes = 6;
            s.state = CellState::WaitingForServer;
        }
        let app = router(Arc::clone(&board));
        let req = |uri: &str| axum::http::Request::get(uri).body(axum::body::Body::empty()).expect("request");
        let r = app.clone().oneshot(req("/status")).await.expect("infallible");
        let body = axum::body::to_bytes(r.into_body(), 1 << 20).await.expect("body");
        let v: serde_json::Value = serde_json::from_slice(&body).expect("json");
        assert_eq!((v["attempts"].as_u64(), v["state"].as_str()), (Some(7), Some("waiting_for_server")));
        let r = app.oneshot(req("/metrics")).await.expect("infallible");
        let text =
            String::from_utf8(axum::body::to_bytes(r.into_body(), 1 << 20).await.expect("body").to_vec())
                .expect("utf8");
        assert!(text.contains("latentpick_cell_pick_successes_total 6"), "{text}");
        assert!(text.contains("latentpick_cell_state{state=\"waiting_for_server\"} 1"));
    }
}
