//! `POST /v1/sweep`: maps to `engine::sweep`, answering JSON or, with
//! `Accept: application/x-ndjson`, one line per point as it finishes and a final line. A point
//! is `wire::evaluate_point` (the `/v1/cycle` path). The sweep takes one `--max-concurrent`
//! permit per thread it computes on; past `--sweep-timeout-ms`, when the client goes away or
//! when the drain ends, its flag is raised and every worker stops at its next check.

use std::convert::Infallible;
use std::pin::Pin;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use tokio::sync::mpsc::error::TrySendError;
use tokio::sync::{mpsc, OwnedSemaphorePermit};

use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::state::AppState;
use crate::config::RETRY_AFTER_S;
use crate::engine::progress::{CancelFlag, CancelOnDrop};
use crate::engine::sweep::{self, Stopped, Sweep, SweepEnd, SweepPoint, SweepReport};
use crate::wire::{evaluator, ndjson_line, raw_problem, SweepRequest, NDJSON};

/// Evaluate a cycle request over axes of its fields (a design study). Each point's `result` is
/// exactly the `POST /v1/cycle` answer for the base with the point's values set, shaped by the
/// base's `output` (without `output.fields`: `summary`, `energy`, and `size_reduction` with
/// crushing); an invalid point is its own 422 problem in place, the others still computed.
/// Points run in parallel, one thread per free `--max-concurrent` permit up to
/// `--sweep-threads`. With `Accept: application/x-ndjson` the points stream as they finish, then
/// a final line `{"done": true, "count", "failed", "elapsed_s", "best", "pareto"}`; a sweep cut
/// short ends with `{"done": false, "problem": …}`.
#[utoipa::path(post, path = "/v1/sweep", tag = "analysis", request_body = SweepRequest,
    responses(
        (status = 200, description = "Every point in index order, with `best` and `pareto` when an objective is given; with `Accept: application/x-ndjson`, one `SweepPoint` per line as they finish and a final `SweepEnd` line",
            content((SweepReport = "application/json"), (SweepPoint = "application/x-ndjson"))),
        (status = 422, description = "Invalid sweep: an axis' pointer or parent (`axes[k].path`), values, combine, objective, more points or samples than the limits (`axes`), or series over the answer size limit (`base.output`)", body = Problem, content_type = "application/problem+json"),
        super::routes::AnalysisErrors,
    ))]
pub async fn sweep(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: ApiJson<SweepRequest>,
) -> Result<Response, ApiError> {
    let sweep = body.value.to_model(&state.limits)?;
    let base_problem = body.value.base_problem();
    let wants_ndjson = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.to_ascii_lowercase().contains(NDJSON));
    let (permits, threads) = acquire(&state, state.limits.sweep_threads().min(sweep.count()))?;
    // A child of the server's drain flag: the end of the drain stops the sweep too.
    let run = Run { flag: state.shutdown.child(), state, sweep, base_problem, threads, permits };
    if wants_ndjson {
        Ok(run.stream())
    } else {
        run.json().await
    }
}

/// As many permits as `wanted` threads, or fewer if not free (at least one, else 503).
pub(super) fn acquire(state: &AppState, wanted: usize) -> Result<(OwnedSemaphorePermit, usize), ApiError> {
    for n in (1..=wanted.max(1)).rev() {
        let Ok(n32) = u32::try_from(n) else { continue };
        if let Ok(permit) = state.heavy.clone().try_acquire_many_owned(n32) {
            return Ok((permit, n));
        }
    }
    state.metrics.heavy_rejected();
    Err(ApiError::Overloaded { retry_after_s: RETRY_AFTER_S })
}

/// A sweep ready to run on its permits.
struct Run {
    state: AppState,
    sweep: Sweep,
    /// Every point's problem when the base itself is not a valid body (`SweepRequest::base_problem`).
    base_problem: Option<crate::wire::RequestError>,
    threads: usize,
    permits: OwnedSemaphorePermit,
    flag: CancelFlag,
}

impl Run {
    /// The JSON answer: every point, then best and pareto; cut short (past `--sweep-timeout-ms`,
    /// drain) a 504.
    async fn json(self) -> Result<Response, ApiError> {
        let Run { state, sweep, base_problem, threads, permits, flag } = self;
        let _cancel_on_drop = CancelOnDrop(flag.clone());
        let limits = state.limits.clone();
        let metrics = state.metrics.clone();
        let span = tracing::Span::current();
        let task = tokio::task::spawn_blocking(move || {
            let _span = span.enter();
            let indices: Vec<usize> = (0..sweep.count()).collect();
            let result = sweep::run(&sweep, &indices, threads, &flag, evaluator(&limits, base_problem), |_| true);
            // The permits are held until every worker has stopped (the scope joined them).
            drop(permits);
            result.map(|(points, samples)| {
                metrics.add_samples(samples);
                serde_json::to_vec(&SweepReport::new(points, sweep.objective()))
            })
        });
        json_answer(&state, task, "sweep").await
    }

    /// The NDJSON stream: a line per point as it finishes, then the final line. The stream stops
    /// (its permits freed, the final line `{"done": false, …}` written) past `--sweep-timeout-ms`
    /// and when the drain starts, whether or not the client reads; a client gone stops it too.
    fn stream(self) -> Response {
        let Run { state, sweep, base_problem, threads, permits, flag } = self;
        let (tx, rx) = mpsc::channel::<Bytes>(64);
        let (watchdog, stop) = watchdog(&state, &flag);
        let lines = Lines { rx, _cancel_on_drop: CancelOnDrop(flag.clone()) };
        let span = tracing::Span::current();
        tokio::task::spawn_blocking(move || {
            let _span = span.enter();
            let started = Instant::now();
            let indices: Vec<usize> = (0..sweep.count()).collect();
            let (mut count, mut failed) = (0, 0);
            let evaluate = evaluator(&state.limits, base_problem);
            let result = sweep::run(&sweep, &indices, threads, &flag, evaluate, |point: &SweepPoint| {
                count += 1;
                failed += usize::from(point.failed());
                send_unless_stopped(&tx, Bytes::from(ndjson_line(point)), &flag)
            });
            drop(permits);
            watchdog.abort();
            let elapsed_s = started.elapsed().as_secs_f64();
            let end = match result {
                Ok((points, samples)) => {
                    state.metrics.add_samples(samples);
                    let report = SweepReport::new(points, sweep.objective());
                    SweepEnd::finished(elapsed_s, report)
                }
                Err(Stopped) => {
                    let problem = stop_problem(&state, &stop);
                    SweepEnd::cut_short(count, failed, elapsed_s, raw_problem(&problem))
                }
            };
            // Bounded: a client that reads nothing is dropped by the write timeout (server.rs),
            // which closes the channel.
            let _ = tx.blocking_send(Bytes::from(ndjson_line(&end)));
        });
        ([(header::CONTENT_TYPE, NDJSON)], Body::from_stream(lines)).into_response()
    }
}

/// Why a stream stopped early (`Run::stream`).
const RUNNING: u8 = 0;
const TIMED_OUT: u8 = 1;
const DRAINING: u8 = 2;
/// How often a stream's watchdog looks at the drain, and a blocked sender at its flag.
const STREAM_POLL: Duration = Duration::from_millis(50);

/// Raises `flag` past `--sweep-timeout-ms` (a stream's time limit) or once the drain starts;
/// abort the handle when the run ends. The value says why it fired ([`stop_problem`]).
pub(super) fn watchdog(state: &AppState, flag: &CancelFlag) -> (tokio::task::JoinHandle<()>, Arc<AtomicU8>) {
    let stop = Arc::new(AtomicU8::new(RUNNING));
    let handle =
        tokio::spawn(watch_stream(flag.clone(), state.draining.clone(), stop.clone(), state.limits.sweep_timeout()));
    (handle, stop)
}

/// The problem of the final line of a stream the [`watchdog`] stopped (a timeout is counted).
pub(super) fn stop_problem(state: &AppState, stop: &AtomicU8) -> Problem {
    match stop.load(Ordering::Relaxed) {
        DRAINING => ApiError::ShuttingDown.problem(),
        reason => {
            if reason == TIMED_OUT {
                state.metrics.heavy_timed_out();
            }
            ApiError::Timeout { limit_ms: state.limits.sweep_timeout_ms }.problem()
        }
    }
}

/// Raise the stream's flag past `limit` or once the drain starts, saying which in `stop`.
async fn watch_stream(flag: CancelFlag, draining: CancelFlag, stop: Arc<AtomicU8>, limit: Duration) {
    let deadline = tokio::time::Instant::now() + limit;
    loop {
        if draining.is_cancelled() {
            stop.store(DRAINING, Ordering::Relaxed);
            break;
        }
        if tokio::time::Instant::now() >= deadline {
            stop.store(TIMED_OUT, Ordering::Relaxed);
            break;
        }
        tokio::time::sleep(STREAM_POLL.min(deadline.saturating_duration_since(tokio::time::Instant::now()))).await;
    }
    flag.cancel();
}

/// Queue one line for the client; while the queue is full (the client reads slowly or not at
/// all) wait for room but give up as soon as the sweep's flag is raised, so a client that stops
/// reading cannot hold the sweep's permits past its timeout. `false`: stop the sweep.
pub(super) fn send_unless_stopped(tx: &mpsc::Sender<Bytes>, mut line: Bytes, flag: &CancelFlag) -> bool {
    loop {
        match tx.try_send(line) {
            Ok(()) => return true,
            Err(TrySendError::Closed(_)) => return false,
            Err(TrySendError::Full(back)) if !flag.is_cancelled() => {
                line = back;
                std::thread::sleep(STREAM_POLL);
            }
            Err(TrySendError::Full(_)) => return false,
        }
    }
}

/// The JSON answer of a blocking run (sweep or optimisation) within `--sweep-timeout-ms`: its
/// bytes, or 504 past the limit or when the run was stopped (drain).
pub(super) async fn json_answer(
    state: &AppState,
    task: tokio::task::JoinHandle<Result<serde_json::Result<Vec<u8>>, Stopped>>,
    what: &str,
) -> Result<Response, ApiError> {
    let timeout = ApiError::Timeout { limit_ms: state.limits.sweep_timeout_ms };
    match tokio::time::timeout(state.limits.sweep_timeout(), task).await {
        Ok(Ok(Ok(Ok(bytes)))) => Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response()),
        Ok(Ok(Ok(Err(e)))) => Err(ApiError::internal(format!("serialising the {what}: {e}"))),
        Ok(Ok(Err(Stopped))) | Err(_) => {
            state.metrics.heavy_timed_out();
            Err(timeout)
        }
        Ok(Err(e)) => Err(ApiError::internal(format!("{what} task failed: {e}"))),
    }
}

/// The body of the stream: the lines as the sweep sends them; dropping it (client gone) stops
/// the sweep.
pub(super) struct Lines {
    pub(super) rx: mpsc::Receiver<Bytes>,
    pub(super) _cancel_on_drop: CancelOnDrop,
}

impl futures_core::Stream for Lines {
    type Item = Result<Bytes, Infallible>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        self.get_mut().rx.poll_recv(cx).map(|line| line.map(Ok))
    }
}
