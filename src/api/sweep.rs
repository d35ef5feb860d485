//! `POST /v1/sweep`: maps to `engine::sweep`, answering JSON or, with
//! `Accept: application/x-ndjson`, one line per point as it finishes and a final line.
//! [`evaluate_point`] is the one place a point meets the cycle analysis (also used by the CLI).

use std::convert::Infallible;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use serde_json::value::RawValue;
use serde_json::Value;
use tokio::sync::{mpsc, OwnedSemaphorePermit};

use super::analysis;
use super::dto::{CycleRequest, SweepRequest};
use super::error::{ApiError, Problem};
use super::extract::{parse_json, ApiJson};
use super::output::render;
use super::state::AppState;
use crate::config::{Limits, RETRY_AFTER_S};
use crate::engine::progress::{self, CancelFlag};
use crate::engine::sweep::{self, PointOutcome, Stopped, Sweep, SweepEnd, SweepPoint, SweepReport};
use crate::engine::EngineError;
use crate::model::validation::ValidationError;

/// Media type of the streamed answer.
pub const NDJSON: &str = "application/x-ndjson";

/// One point: exactly what `POST /v1/cycle` answers for `request` (status and body bytes),
/// computed under `cancel`; `None` once cancelled. The seam between the sweep and the cycle use
/// case: the body is serialised and parsed as the endpoint parses it (unknown-field warnings
/// included), analysed, and shaped by the request's `output`.
pub fn evaluate_point(request: &Value, cancel: &CancelFlag, limits: &Limits) -> Option<PointOutcome> {
    let cycle = || -> Result<Vec<u8>, ApiError> {
        let bytes = serde_json::to_vec(request).map_err(|e| ApiError::Internal(format!("point request: {e}")))?;
        if bytes.len() > limits.max_body_bytes {
            return Err(ApiError::PayloadTooLarge { limit: limits.max_body_bytes });
        }
        let body = parse_json::<CycleRequest>(&bytes)?;
        let response = analysis::cycle(&body.value, &body.ignored_fields, limits)?;
        render(&response, body.value.output.as_ref(), false)
    };
    // A panic in one point is that point's 500, not the sweep's.
    let run = || std::panic::catch_unwind(std::panic::AssertUnwindSafe(cycle));
    let (result, samples) = progress::track(cancel.clone(), run);
    let result = result.unwrap_or_else(|_| Err(ApiError::Internal("a sweep point panicked".into())));
    match result {
        Err(ApiError::Unanalysable(EngineError::Cancelled { .. })) => None,
        Ok(bytes) => Some(outcome(200, bytes, samples)),
        Err(e) => Some(problem_outcome(&e, samples)),
    }
}

fn outcome(status: u16, bytes: Vec<u8>, samples: u64) -> PointOutcome {
    let body = String::from_utf8(bytes).ok().and_then(|s| RawValue::from_string(s).ok());
    match body {
        Some(body) => PointOutcome { status, body, samples },
        None => problem_outcome(&ApiError::Internal("a sweep point's answer is not JSON".into()), samples),
    }
}

fn problem_outcome(e: &ApiError, samples: u64) -> PointOutcome {
    if let ApiError::Internal(msg) = e {
        tracing::error!(error = %msg, "internal error in a sweep point");
    }
    PointOutcome { status: e.status().as_u16(), body: raw_problem(e), samples }
}

/// The problem details of `e` as raw JSON.
pub fn raw_problem(e: &ApiError) -> Box<RawValue> {
    serde_json::value::to_raw_value(&e.problem()).unwrap_or_else(|_| Box::<RawValue>::default())
}

/// The evaluator `engine::sweep::run` takes: a point whose request could not be built (an
/// axis' parent missing at that point) is its 422 naming the axis.
pub fn evaluator(
    limits: &Limits,
) -> impl Fn(Result<Value, ValidationError>, &CancelFlag) -> Option<PointOutcome> + Sync + '_ {
    move |request, cancel| match request {
        Ok(request) => evaluate_point(&request, cancel, limits),
        Err(e) => Some(problem_outcome(&ApiError::Invalid(e), 0)),
    }
}

/// Serialise one NDJSON line (with its newline).
pub fn ndjson_line<T: serde::Serialize>(value: &T) -> Vec<u8> {
    let mut line = serde_json::to_vec(value).unwrap_or_default();
    line.push(b'\n');
    line
}

/// Evaluate a cycle request over axes of its fields (a design study). Each point's `result` is
/// exactly the `POST /v1/cycle` answer for the base with the point's values set, shaped by the
/// base's `output` (without `output.fields`: `summary`, `energy`, and `size_reduction` with
/// crushing). Points run in parallel, one thread per free `--max-concurrent` permit up to
/// `--sweep-threads`. With `Accept: application/x-ndjson` the points stream as they finish, then
/// a final line `{"done": true, "count", "failed", "elapsed_s", "best", "pareto"}`; a sweep cut
/// short ends with `{"done": false, "problem": …}`.
#[utoipa::path(post, path = "/v1/sweep", tag = "analysis", request_body = SweepRequest,
    responses(
        (status = 200, description = "Every point in index order, with `best` and `pareto` when an objective is given; with `Accept: application/x-ndjson`, one `SweepPoint` per line as they finish and a final `SweepEnd` line",
            content((SweepReport = "application/json"), (SweepPoint = "application/x-ndjson"))),
        (status = 422, description = "Invalid sweep: an axis' pointer or parent (`axes[k].path`), values, combine, objective, or more points or samples than the limits (`axes`)", body = Problem, content_type = "application/problem+json"),
        super::routes::AnalysisErrors,
    ))]
pub async fn sweep(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: ApiJson<SweepRequest>,
) -> Result<Response, ApiError> {
    let sweep = body.value.to_model(state.limits.sweep())?;
    let wants_ndjson = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.to_ascii_lowercase().contains(NDJSON));
    let (permits, threads) = acquire(&state, state.limits.sweep_threads().min(sweep.count()))?;
    let run = Run { state: state.clone(), sweep, threads, permits, flag: CancelFlag::new() };
    if wants_ndjson {
        Ok(run.stream())
    } else {
        run.json().await
    }
}

/// As many permits as `wanted` threads, or fewer if not free (at least one, else 503).
fn acquire(state: &AppState, wanted: usize) -> Result<(OwnedSemaphorePermit, usize), ApiError> {
    for n in (1..=wanted.max(1)).rev() {
        let Ok(n32) = u32::try_from(n) else { continue };
        if let Ok(permit) = state.heavy.clone().try_acquire_many_owned(n32) {
            return Ok((permit, n));
        }
    }
    state.metrics.heavy_rejected();
    Err(ApiError::Overloaded { retry_after_s: RETRY_AFTER_S })
}

/// Raises the flag when dropped: the answer future or the stream went away (client gone,
/// timeout), so the remaining points stop.
struct CancelOnDrop(CancelFlag);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

/// A sweep ready to run on its permits.
struct Run {
    state: AppState,
    sweep: Sweep,
    threads: usize,
    permits: OwnedSemaphorePermit,
    flag: CancelFlag,
}

impl Run {
    /// The JSON answer: every point, then best and pareto; past `--sweep-timeout-ms` a 504.
    async fn json(self) -> Result<Response, ApiError> {
        let Run { state, sweep, threads, permits, flag } = self;
        let _cancel_on_drop = CancelOnDrop(flag.clone());
        let limits = state.limits.clone();
        let metrics = state.metrics.clone();
        let task = tokio::task::spawn_blocking(move || {
            let indices: Vec<usize> = (0..sweep.count()).collect();
            let result = sweep::run(&sweep, &indices, threads, &flag, evaluator(&limits), |_| true);
            drop(permits);
            result.map(|(points, samples)| {
                metrics.add_samples(samples);
                serde_json::to_vec(&SweepReport::new(points, sweep.objective()))
            })
        });
        let timeout = ApiError::Timeout { limit_ms: state.limits.sweep_timeout_ms };
        match tokio::time::timeout(state.limits.sweep_timeout(), task).await {
            Ok(Ok(Ok(Ok(bytes)))) => Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response()),
            Ok(Ok(Ok(Err(e)))) => Err(ApiError::Internal(format!("serialising the sweep: {e}"))),
            Ok(Ok(Err(Stopped))) | Err(_) => {
                state.metrics.heavy_timed_out();
                Err(timeout)
            }
            Ok(Err(e)) => Err(ApiError::Internal(format!("sweep task failed: {e}"))),
        }
    }

    /// The NDJSON stream: a line per point as it finishes, then the final line.
    fn stream(self) -> Response {
        let Run { state, sweep, threads, permits, flag } = self;
        let (tx, rx) = mpsc::channel::<Bytes>(64);
        let timed_out = Arc::new(AtomicBool::new(false));
        let watchdog = {
            let (flag, timed_out, limit) = (flag.clone(), timed_out.clone(), state.limits.sweep_timeout());
            tokio::spawn(async move {
                tokio::time::sleep(limit).await;
                timed_out.store(true, Ordering::Relaxed);
                flag.cancel();
            })
        };
        let lines = Lines { rx, _cancel_on_drop: CancelOnDrop(flag.clone()) };
        tokio::task::spawn_blocking(move || {
            let started = Instant::now();
            let indices: Vec<usize> = (0..sweep.count()).collect();
            let (mut count, mut failed) = (0, 0);
            let result =
                sweep::run(&sweep, &indices, threads, &flag, evaluator(&state.limits), |point: &SweepPoint| {
                    count += 1;
                    failed += usize::from(point.failed());
                    tx.blocking_send(Bytes::from(ndjson_line(point))).is_ok()
                });
            drop(permits);
            watchdog.abort();
            let elapsed_s = started.elapsed().as_secs_f64();
            let end = match result {
                Ok((points, samples)) => {
                    state.metrics.add_samples(samples);
                    let report = SweepReport::new(points, sweep.objective());
                    SweepEnd {
                        done: true,
                        count,
                        failed,
                        elapsed_s,
                        best: report.best,
                        pareto: report.pareto,
                        problem: None,
                        shard: None,
                    }
                }
                Err(Stopped) => {
                    if timed_out.load(Ordering::Relaxed) {
                        state.metrics.heavy_timed_out();
                    }
                    let problem = raw_problem(&ApiError::Timeout { limit_ms: state.limits.sweep_timeout_ms });
                    SweepEnd {
                        done: false,
                        count,
                        failed,
                        elapsed_s,
                        best: None,
                        pareto: None,
                        problem: Some(problem),
                        shard: None,
                    }
                }
            };
            let _ = tx.blocking_send(Bytes::from(ndjson_line(&end)));
        });
        ([(header::CONTENT_TYPE, NDJSON)], Body::from_stream(lines)).into_response()
    }
}

/// The body of the stream: the lines as the sweep sends them; dropping it (client gone) stops
/// the sweep.
struct Lines {
    rx: mpsc::Receiver<Bytes>,
    _cancel_on_drop: CancelOnDrop,
}

impl futures_core::Stream for Lines {
    type Item = Result<Bytes, Infallible>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        self.get_mut().rx.poll_recv(cx).map(|line| line.map(Ok))
    }
}
