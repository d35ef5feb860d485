//! Prometheus metrics, hand-rolled: request counts and latency histograms per method, route
//! template and status, samples computed, heavy (analysis) requests in flight and refused.
//!
//! The route label is the matched path template (axum `MatchedPath`, e.g. `/v1/kinematics`),
//! never the raw URI, so the number of series is bounded by the number of routes; requests
//! that match no route share the label `unmatched`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::state::AppState;

/// Upper bounds of the latency histogram buckets (s): 1 ms to 30 s (the default timeout).
pub const LATENCY_BUCKETS_S: [f64; 14] =
    [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0];

/// Label of requests that match no route.
pub const UNMATCHED_ROUTE: &str = "unmatched";

/// Media type of the Prometheus text exposition format.
pub const PROMETHEUS_TEXT: &str = "text/plain; version=0.0.4; charset=utf-8";

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct SeriesKey {
    method: String,
    route: String,
    status: u16,
}

#[derive(Debug, Clone, Default)]
struct Histogram {
    /// Per-bucket (non-cumulative) counts; one more than the bounds for `+Inf`.
    buckets: [u64; LATENCY_BUCKETS_S.len() + 1],
    sum_s: f64,
    count: u64,
}

/// The registry: cheap to update from every request, rendered on `GET /metrics`.
#[derive(Debug, Default)]
pub struct Metrics {
    http: Mutex<BTreeMap<SeriesKey, Histogram>>,
    http_in_flight: AtomicI64,
    samples: AtomicU64,
    heavy_rejected: AtomicU64,
    heavy_timeouts: AtomicU64,
}

impl Metrics {
    /// Record one finished request.
    pub fn observe(&self, method: &str, route: &str, status: u16, elapsed: Duration) {
        let seconds = elapsed.as_secs_f64();
        let bucket = LATENCY_BUCKETS_S.iter().position(|&le| seconds <= le).unwrap_or(LATENCY_BUCKETS_S.len());
        let key = SeriesKey { method: method.to_string(), route: route.to_string(), status };
        let mut http = self.http.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        let h = http.entry(key).or_default();
        if let Some(b) = h.buckets.get_mut(bucket) {
            *b += 1;
        }
        h.sum_s += seconds;
        h.count += 1;
    }

    pub fn add_samples(&self, n: u64) {
        self.samples.fetch_add(n, Ordering::Relaxed);
    }

    pub fn heavy_rejected(&self) {
        self.heavy_rejected.fetch_add(1, Ordering::Relaxed);
    }

    pub fn heavy_timed_out(&self) {
        self.heavy_timeouts.fetch_add(1, Ordering::Relaxed);
    }

    /// The Prometheus text exposition of every metric.
    pub fn render(&self, heavy_in_flight: usize, heavy_limit: usize) -> String {
        let mut out = String::with_capacity(4096);
        let http = self.http.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).clone();
        out.push_str(
            "# HELP crusher_http_requests_total HTTP requests answered, by method, route template and status.\n",
        );
        out.push_str("# TYPE crusher_http_requests_total counter\n");
        for (k, h) in &http {
            let _ = writeln!(out, "crusher_http_requests_total{{{}}} {}", labels(k), h.count);
        }
        out.push_str(
            "# HELP crusher_http_request_duration_seconds Time from request received to response headers (s).\n",
        );
        out.push_str("# TYPE crusher_http_request_duration_seconds histogram\n");
        for (k, h) in &http {
            let labels = labels(k);
            let mut cumulative = 0;
            for (le, n) in LATENCY_BUCKETS_S.iter().zip(h.buckets.iter()) {
                cumulative += n;
                let _ =
                    writeln!(out, "crusher_http_request_duration_seconds_bucket{{{labels},le=\"{le}\"}} {cumulative}");
            }
            let _ = writeln!(out, "crusher_http_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}} {}", h.count);
            let _ = writeln!(out, "crusher_http_request_duration_seconds_sum{{{labels}}} {}", h.sum_s);
            let _ = writeln!(out, "crusher_http_request_duration_seconds_count{{{labels}}} {}", h.count);
        }
        let gauge = |out: &mut String, name: &str, kind: &str, help: &str, value: String| {
            let _ = write!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n");
        };
        gauge(
            &mut out,
            "crusher_http_requests_in_flight",
            "gauge",
            "HTTP requests being handled, this scrape included.",
            self.http_in_flight.load(Ordering::Relaxed).to_string(),
        );
        gauge(
            &mut out,
            "crusher_samples_computed_total",
            "counter",
            "Time samples computed by the engine's sample loops.",
            self.samples.load(Ordering::Relaxed).to_string(),
        );
        gauge(
            &mut out,
            "crusher_heavy_requests_in_flight",
            "gauge",
            "Analysis computations running now (a timed-out one counts until it stops).",
            heavy_in_flight.to_string(),
        );
        gauge(
            &mut out,
            "crusher_heavy_requests_limit",
            "gauge",
            "Most analysis computations allowed at once (--max-concurrent).",
            heavy_limit.to_string(),
        );
        gauge(
            &mut out,
            "crusher_heavy_requests_rejected_total",
            "counter",
            "Analysis requests refused with 503 because the concurrency limit was reached.",
            self.heavy_rejected.load(Ordering::Relaxed).to_string(),
        );
        gauge(
            &mut out,
            "crusher_heavy_requests_timed_out_total",
            "counter",
            "Analysis requests answered 504 because the computation exceeded --timeout-ms.",
            self.heavy_timeouts.load(Ordering::Relaxed).to_string(),
        );
        out
    }
}

fn labels(k: &SeriesKey) -> String {
    format!("method=\"{}\",route=\"{}\",status=\"{}\"", escape(&k.method), escape(&k.route), k.status)
}

/// Escape a label value (Prometheus text format: backslash, double quote, newline).
fn escape(value: &str) -> String {
    value.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

/// Middleware: time every request and count it under its route template and status.
pub async fn track(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = request.method().as_str().to_string();
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| UNMATCHED_ROUTE.to_string());
    /// Decrements the in-flight gauge even when the client goes away mid-request.
    struct InFlight<'a>(&'a AtomicI64);
    impl Drop for InFlight<'_> {
        fn drop(&mut self) {
            self.0.fetch_sub(1, Ordering::Relaxed);
        }
    }
    state.metrics.http_in_flight.fetch_add(1, Ordering::Relaxed);
    let _in_flight = InFlight(&state.metrics.http_in_flight);
    let response = next.run(request).await;
    state.metrics.observe(&method, &route, response.status().as_u16(), started.elapsed());
    response
}

/// Prometheus metrics in the text exposition format.
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses((status = 200, description = "Prometheus text exposition format 0.0.4", body = String, content_type = "text/plain")))]
pub async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    let body = state.metrics.render(state.heavy_in_flight(), state.limits.max_concurrent);
    ([(header::CONTENT_TYPE, PROMETHEUS_TEXT)], body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_are_cumulative_and_match_the_count() {
        let m = Metrics::default();
        m.observe("POST", "/v1/kinematics", 200, Duration::from_micros(500));
        m.observe("POST", "/v1/kinematics", 200, Duration::from_millis(20));
        m.observe("POST", "/v1/kinematics", 200, Duration::from_secs(60));
        let text = m.render(0, 8);
        let line = |needle: &str| {
            text.lines()
                .find(|l| l.starts_with(needle))
                .unwrap_or_else(|| panic!("no {needle} in\n{text}"))
                .rsplit(' ')
                .next()
                .unwrap()
                .to_string()
        };
        let labels = "method=\"POST\",route=\"/v1/kinematics\",status=\"200\"";
        assert_eq!(line(&format!("crusher_http_request_duration_seconds_bucket{{{labels},le=\"0.001\"}}")), "1");
        assert_eq!(line(&format!("crusher_http_request_duration_seconds_bucket{{{labels},le=\"0.025\"}}")), "2");
        assert_eq!(line(&format!("crusher_http_request_duration_seconds_bucket{{{labels},le=\"30\"}}")), "2");
        assert_eq!(line(&format!("crusher_http_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}}")), "3");
        assert_eq!(line(&format!("crusher_http_request_duration_seconds_count{{{labels}}}")), "3");
        assert_eq!(line(&format!("crusher_http_requests_total{{{labels}}}")), "3");
    }

    #[test]
    fn label_values_are_escaped() {
        assert_eq!(escape("a\"b\\c\nd"), "a\\\"b\\\\c\\nd");
    }
}
