//! `POST /v1/optimize`: maps to `engine::optimize`, answering JSON or, with
//! `Accept: application/x-ndjson`, one line per evaluation as it finishes and a final line.
//! Bounded as a sweep (`api::sweep`'s permits, stream and cancel-on-drop): one `--max-concurrent`
//! permit per thread (each runs starts), `--sweep-timeout-ms`, and a timeout, a disconnect or
//! the end of the drain raise the run's flag, which stops every start at its next check.

use std::time::Instant;

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use tokio::sync::{mpsc, OwnedSemaphorePermit};

use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::state::AppState;
use super::sweep::{acquire, json_answer, send_unless_stopped, stop_problem, watchdog, Lines};
use crate::engine::optimize::{self, Evaluation, Optimization, OptimizeEnd, OptimizeReport};
use crate::engine::progress::{CancelFlag, CancelOnDrop};
use crate::engine::sweep::Stopped;
use crate::wire::{evaluator, ndjson_line, raw_problem, OptimizeRequest, NDJSON};

/// Choose numbers of a cycle request (design, trajectory) that minimise or maximise one
/// result under constraints, with COBYLA on the variables scaled to their boxes. Each
/// evaluation is exactly the `POST /v1/cycle` answer of its point; a point that fails (its own
/// 422) is infeasible, not an error. `best.result` is that point's answer, so setting
/// `best.values` in the base and calling `/v1/cycle` reproduces `best.objective`. Starts run in
/// parallel (one per free `--max-concurrent` permit up to `--sweep-threads`); the answer does
/// not depend on how many. With `Accept: application/x-ndjson` the evaluations stream as they
/// finish, then `{"done": true, "best", "evaluations", …}`; a run cut short (past
/// `--sweep-timeout-ms`, drain) ends with `{"done": false, "problem": …}`.
#[utoipa::path(post, path = "/v1/optimize", tag = "analysis", request_body = OptimizeRequest,
    responses(
        (status = 200, description = "The best feasible point with its `/v1/cycle` answer, the run's termination and every evaluation ordered by (start, evaluation); with `Accept: application/x-ndjson`, one `Evaluation` per line as they finish and a final `OptimizeEnd` line",
            content((OptimizeReport = "application/json"), (Evaluation = "application/x-ndjson"))),
        (status = 422, description = "Invalid optimisation: a variable's pointer or parent (`variables[k].path`), inverted or non-finite bounds (`variables[k].bounds`), a start outside them, the objective (one goal), `max_evaluations` over `--max-optimize-evaluations` or too few for the starts, `starts`, or series over the answer size limit (`base.output`)", body = Problem, content_type = "application/problem+json"),
        super::routes::AnalysisErrors,
    ))]
pub async fn optimize(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: ApiJson<OptimizeRequest>,
) -> Result<Response, ApiError> {
    let optimization = body.value.to_model(&state.limits)?;
    let wants_ndjson = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.to_ascii_lowercase().contains(NDJSON));
    let (permits, threads) = acquire(&state, state.limits.sweep_threads().min(optimization.start_count()))?;
    // A child of the server's drain flag: the end of the drain stops the run too.
    let run = Run { flag: state.shutdown.child(), state, optimization, threads, permits };
    if wants_ndjson {
        Ok(run.stream())
    } else {
        run.json().await
    }
}

/// An optimisation ready to run on its permits.
struct Run {
    state: AppState,
    optimization: Optimization,
    threads: usize,
    permits: OwnedSemaphorePermit,
    flag: CancelFlag,
}

impl Run {
    /// Run on this (blocking) thread; the permits are held until every start has stopped.
    fn run(self, on_evaluation: impl FnMut(&Evaluation) -> bool) -> (AppState, Result<OptimizeReport, Stopped>) {
        let Run { state, optimization, threads, permits, flag } = self;
        let result = optimize::run(&optimization, threads, &flag, evaluator(&state.limits, None), on_evaluation);
        drop(permits);
        let result = result.map(|(report, samples)| {
            state.metrics.add_samples(samples);
            report
        });
        (state, result)
    }

    /// The JSON answer; cut short (past `--sweep-timeout-ms`, drain) a 504.
    async fn json(self) -> Result<Response, ApiError> {
        let state = self.state.clone();
        let _cancel_on_drop = CancelOnDrop(self.flag.clone());
        let span = tracing::Span::current();
        let task = tokio::task::spawn_blocking(move || {
            let _span = span.enter();
            self.run(|_| true).1.map(|report| serde_json::to_vec(&report))
        });
        json_answer(&state, task, "optimisation").await
    }

    /// The NDJSON stream: a line per evaluation as it finishes, then the final line.
    fn stream(self) -> Response {
        let (tx, rx) = mpsc::channel::<Bytes>(64);
        let (watchdog, stop) = watchdog(&self.state, &self.flag);
        let flag = self.flag.clone();
        let lines = Lines { rx, _cancel_on_drop: CancelOnDrop(self.flag.clone()) };
        let span = tracing::Span::current();
        tokio::task::spawn_blocking(move || {
            let _span = span.enter();
            let started = Instant::now();
            let mut count = 0;
            let (state, result) = self.run(|evaluation| {
                count += 1;
                send_unless_stopped(&tx, Bytes::from(ndjson_line(evaluation)), &flag)
            });
            watchdog.abort();
            let elapsed_s = started.elapsed().as_secs_f64();
            let end = match result {
                Ok(report) => OptimizeEnd::finished(elapsed_s, report),
                Err(Stopped) => {
                    let problem = stop_problem(&state, &stop);
                    OptimizeEnd::cut_short(count, elapsed_s, raw_problem(&problem))
                }
            };
            let _ = tx.blocking_send(Bytes::from(ndjson_line(&end)));
        });
        ([(header::CONTENT_TYPE, NDJSON)], Body::from_stream(lines)).into_response()
    }
}
