//! Observability: a request id on every response, a request timeout, and Prometheus metrics
//! (`GET /metrics`, text format 0.0.4) — request duration by route and status, the inference
//! queue's depth, inference and ground-truth job times, models loaded.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::{AppError, AppState};

/// Histogram bucket bounds in seconds.
const BUCKETS: [f64; 12] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0];

/// A Prometheus histogram.
#[derive(Debug, Clone, Default)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (c, &b) in self.counts.iter_mut().zip(&BUCKETS) {
            if seconds <= b {
                *c += 1;
            }
        }
        self.count += 1;
        self.sum += seconds;
    }

    fn write(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (c, b) in self.counts.iter().zip(&BUCKETS) {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {c}");
        }
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}", self.count);
        let braces = if labels.is_empty() { String::new() } else { format!("{{{labels}}}") };
        let _ = writeln!(out, "{name}_sum{braces} {}", self.sum);
        let _ = writeln!(out, "{name}_count{braces} {}", self.count);
    }
}

/// The server's metrics.
#[derive(Debug, Default)]
pub struct Metrics {
    requests: Mutex<BTreeMap<(String, String, u16), Histogram>>,
    inference: Mutex<Histogram>,
    ground_truth: Mutex<Histogram>,
    rejected: AtomicU64,
    next_id: AtomicU64,
    id_prefix: String,
}

impl Metrics {
    /// Empty metrics; request ids start with a per-process prefix.
    pub fn new() -> Self {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        Self {
            id_prefix: format!("{:08x}", (nanos as u64 ^ std::process::id() as u64) & 0xffff_ffff),
            ..Self::default()
        }
    }

    fn request_id(&self) -> String {
        format!("{}-{:06}", self.id_prefix, self.next_id.fetch_add(1, Ordering::Relaxed))
    }

    /// Records one inference job's time.
    pub fn observe_inference(&self, d: Duration) {
        if let Ok(mut h) = self.inference.lock() {
            h.observe(d.as_secs_f64());
        }
    }

    /// Records one ground-truth job's time.
    pub fn observe_ground_truth(&self, d: Duration) {
        if let Ok(mut h) = self.ground_truth.lock() {
            h.observe(d.as_secs_f64());
        }
    }

    /// Counts a request turned away by the full queue.
    pub fn count_rejected(&self) {
        self.rejected.fetch_add(1, Ordering::Relaxed);
    }

    fn observe_request(&self, method: &str, route: &str, status: u16, d: Duration) {
        if let Ok(mut m) = self.requests.lock() {
            m.entry((method.to_string(), route.to_string(), status)).or_default().observe(d.as_secs_f64());
        }
    }

    /// The text exposition.
    pub fn render(&self, queue_depth: usize, models_loaded: usize) -> String {
        let mut out = String::new();
        out.push_str("# HELP grasplab_http_request_duration_seconds HTTP request duration by route and status.\n");
        out.push_str("# TYPE grasplab_http_request_duration_seconds histogram\n");
        if let Ok(m) = self.requests.lock() {
            for ((method, route, status), h) in m.iter() {
                let labels = format!("method=\"{method}\",route=\"{route}\",status=\"{status}\"");
                h.write(&mut out, "grasplab_http_request_duration_seconds", &labels);
            }
        }
        out.push_str("# HELP grasplab_inference_seconds Time of one inference job (decode included).\n");
        out.push_str("# TYPE grasplab_inference_seconds histogram\n");
        if let Ok(h) = self.inference.lock() {
            h.write(&mut out, "grasplab_inference_seconds", "");
        }
        out.push_str("# HELP grasplab_ground_truth_seconds Time of one ground-truth job.\n");
        out.push_str("# TYPE grasplab_ground_truth_seconds histogram\n");
        if let Ok(h) = self.ground_truth.lock() {
            h.write(&mut out, "grasplab_ground_truth_seconds", "");
        }
        let _ = writeln!(out, "# HELP grasplab_inference_queue_depth Inference jobs running or waiting.");
        let _ =
            writeln!(out, "# TYPE grasplab_inference_queue_depth gauge\ngrasplab_inference_queue_depth {queue_depth}");
        let _ = writeln!(out, "# HELP grasplab_inference_rejected_total Requests answered 503 by the full queue.");
        let _ = writeln!(
            out,
            "# TYPE grasplab_inference_rejected_total counter\ngrasplab_inference_rejected_total {}",
            self.rejected.load(Ordering::Relaxed)
        );
        let _ = writeln!(out, "# HELP grasplab_models_loaded Models loaded and serving.");
        let _ = writeln!(out, "# TYPE grasplab_models_loaded gauge\ngrasplab_models_loaded {models_loaded}");
        out
    }
}

/// The incoming request id if it is short and printable, else a fresh one.
fn request_id(req: &Request, metrics: &Metrics) -> String {
    req.headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| !v.is_empty() && v.len() <= 64 && v.chars().all(|c| c.is_ascii_graphic()))
        .map(String::from)
        .unwrap_or_else(|| metrics.request_id())
}

/// The route label of requests the router does not serve (the fallback's 404s).
pub const UNMATCHED: &str = "unmatched";

/// A request's route label: the path template the router matched (`/api/scenes/{id}`), or
/// [`UNMATCHED`]; the labels are bounded by the route table whatever clients send.
fn route_label(matched: Option<&MatchedPath>) -> String {
    matched.map_or(UNMATCHED, MatchedPath::as_str).to_string()
}

/// The middleware: request id, timeout, duration by route and status. Layered on the router
/// (`Router::layer` runs after routing), so it sees the [`MatchedPath`] of the request.
pub async fn track(State(state): State<AppState>, matched: Option<MatchedPath>, req: Request, next: Next) -> Response {
    let started = Instant::now();
    let metrics = state.metrics();
    let id = request_id(&req, metrics);
    let method = req.method().as_str().to_string();
    let route = route_label(matched.as_ref());
    let timeout = state.config().request_timeout;
    let span = tracing::info_span!("request", request_id = %id, %method, %route);
    let mut res = match tokio::time::timeout(timeout, tracing::Instrument::instrument(next.run(req), span)).await {
        Ok(res) => res,
        Err(_) => {
            AppError::overloaded(format!("the request took longer than {} s and was dropped", timeout.as_secs()), 1)
                .into_response()
        }
    };
    let status = res.status().as_u16();
    metrics.observe_request(&method, &route, status, started.elapsed());
    if let Ok(v) = HeaderValue::from_str(&id) {
        res.headers_mut().insert("x-request-id", v);
    }
    res
}

/// `GET /metrics`.
pub async fn render(State(state): State<AppState>) -> Response {
    let models = state.models().map(|r| r.models.values().filter(|m| m.is_ok()).count()).unwrap_or(0);
    let body = state.metrics().render(state.queue_depth(), models);
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histograms_render_cumulative_buckets() {
        let m = Metrics::new();
        m.observe_request("GET", "/x", 200, Duration::from_millis(3));
        m.observe_request("GET", "/x", 200, Duration::from_millis(30));
        m.observe_inference(Duration::from_millis(200));
        let text = m.render(2, 1);
        assert!(text.contains(
            "grasplab_http_request_duration_seconds_bucket{method=\"GET\",route=\"/x\",status=\"200\",le=\"0.005\"} 1"
        ));
        assert!(
            text.contains("grasplab_http_request_duration_seconds_count{method=\"GET\",route=\"/x\",status=\"200\"} 2")
        );
        assert!(text.contains("grasplab_inference_seconds_bucket{le=\"0.25\"} 1"));
        assert!(text.contains("grasplab_inference_queue_depth 2") && text.contains("grasplab_models_loaded 1"));
        assert_ne!(m.request_id(), m.request_id());
        assert_eq!(route_label(None), "unmatched");
    }
}
