//! The cell's HTTP client of the latentpick server: sends a gray frame as
//! raw bytes with its parameters in the query, and sorts failures into
//! those worth retrying (the server is down, slow or overloaded) and those
//! that are not (the request itself is wrong).

use std::time::Duration;

use image::GrayImage;
use rand::Rng;
use serde::de::DeserializeOwned;
use thiserror::Error;

/// Why a request to the server failed.
#[derive(Debug, Error)]
pub enum ClientError {
    /// No connection, a reset, or no answer in time: retry.
    #[error("server unreachable: {0}")]
    Unreachable(String),
    /// 503 (overloaded or not ready) or 504 (deadline): retry.
    #[error("server busy ({status}): {message}")]
    Busy {
        /// HTTP status.
        status: u16,
        /// The server's message.
        message: String,
    },
    /// Another 5xx: retry, it may pass.
    #[error("server error ({status}): {message}")]
    Server {
        /// HTTP status.
        status: u16,
        /// The server's message.
        message: String,
    },
    /// A 4xx: the request is wrong; retrying will not help.
    #[error("request rejected ({status}): {message}")]
    Rejected {
        /// HTTP status.
        status: u16,
        /// The server's message.
        message: String,
    },
    /// A 2xx whose body is not the expected JSON.
    #[error("unexpected answer: {0}")]
    BadAnswer(String),
}

impl ClientError {
    /// Whether trying again later may succeed.
    pub fn retryable(&self) -> bool {
        !matches!(self, ClientError::Rejected { .. } | ClientError::BadAnswer(_))
    }
}

/// Exponential backoff with full jitter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// First delay.
    pub initial: Duration,
    /// Longest delay.
    pub max: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self { initial: Duration::from_millis(100), max: Duration::from_secs(5) }
    }
}

impl Backoff {
    /// The delay before retry number `attempt` (0-based): uniform in
    /// `[d/2, d]` where `d = min(max, initial·2^attempt)`.
    pub fn delay(&self, attempt: u32, rng: &mut impl Rng) -> Duration {
        let factor = 2f64.powi(attempt.min(30) as i32);
        let d = (self.initial.as_secs_f64() * factor).min(self.max.as_secs_f64());
        Duration::from_secs_f64(rng.random_range(d / 2.0..=d.max(1e-6)))
    }
}

/// A client of one server.
#[derive(Debug, Clone)]
pub struct ServerClient {
    http: reqwest::Client,
    base: String,
    api_key: Option<String>,
}

impl ServerClient {
    /// A client of the server at `base` (`http://host:port`), with a per-request timeout.
    pub fn new(base: &str, api_key: Option<String>, timeout: Duration) -> Result<Self, ClientError> {
        let http = reqwest::Client::builder()
            .timeout(timeout)
            .connect_timeout(timeout.min(Duration::from_secs(2)))
            .build()
            .map_err(|e| ClientError::Unreachable(e.to_string()))?;
        Ok(Self { http, base: base.trim_end_matches('/').to_string(), api_key })
    }

    /// The server's base URL.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Whether the server says it is ready (`/readyz`).
    pub async fn ready(&self) -> bool {
        match self.http.get(format!("{}/readyz", self.base)).send().await {
            Ok(r) => r.status().is_success(),
            Err(_) => false,
        }
    }

    /// POSTs `frame` as raw gray bytes to `path` with `query`, and parses the JSON answer.
    pub async fn post_frame<T: DeserializeOwned>(
        &self,
        path: &str,
        frame: &GrayImage,
        query: &[(impl AsRef<str>, String)],
    ) -> Result<T, ClientError> {
        let (width, height) = (frame.width().to_string(), frame.height().to_string());
        let mut params: Vec<(&str, &str)> = vec![("width", &width), ("height", &height)];
        params.extend(query.iter().map(|(k, v)| (k.as_ref(), v.as_str())));
        let mut request = self
            .http
            .post(format!("{}{path}", self.base))
            .query(&params)
            .header(reqwest::header::CONTENT_TYPE, "application/octet-stream")
            .body(frame.as_raw().clone());
        if let Some(key) = &self.api_key {
            request = request.bearer_auth(key);
        }
        let response = request.send().await.map_err(|e| ClientError::Unreachable(e.to_string()))?;
        let status = response.status().as_u16();
        let body = response.bytes().await.map_err(|e| ClientError::Unreachable(e.to_string()))?;
        if (200..300).contains(&status) {
            return serde_json::from_slice(&body).map_err(|e| ClientError::BadAnswer(e.to_string()));
        }
        let message = serde_json::from_slice::<api::ErrorBody>(&body)
            .map(|e| format!("{}: {}", e.error.code, e.error.message))
            .unwrap_or_else(|_| String::from_utf8_lossy(&body).chars().take(200).collect());
        Err(match status {
            503 | 504 => ClientError::Busy { status, message },
            500..=599 => ClientError::Server { status, message },
            _ => ClientError::Rejected { status, message },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn backoff_grows_is_capped_and_jittered() {
        let b = Backoff { initial: Duration::from_millis(100), max: Duration::from_secs(2) };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let first: Vec<Duration> = (0..50).map(|_| b.delay(0, &mut rng)).collect();
        assert!(first.iter().all(|d| *d >= Duration::from_millis(50) && *d <= Duration::from_millis(100)));
        assert!(first.iter().any(|d| *d != first[0]), "jittered");
        let late = b.delay(20, &mut rng);
        assert!(late >= Duration::from_secs(1) && late <= Duration::from_secs(2), "{late:?}");
    }

    #[tokio::test]
    async fn a_closed_port_is_unreachable_and_retryable() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        drop(listener);
        let client = ServerClient::new(&format!("http://127.0.0.1:{port}"), None, Duration::from_millis(500))
            .expect("client");
        let frame = GrayImage::new(8, 8);
        let e = client
            .post_frame::<api::MatchResponse>("/v1/match", &frame, &[] as &[(&str, String)])
            .await
            .expect_err("closed");
        assert!(matches!(e, ClientError::Unreachable(_)) && e.retryable(), "{e}");
        assert!(!client.ready().await);
    }
}
