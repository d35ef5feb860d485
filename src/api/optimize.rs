//! `POST /v1/optimize`: maps to `wire::CycleOptimization` on `engine::optimize`, answering JSON or, with
//! `Accept: application/x-ndjson`, one line per evaluation as it finishes and a final line.
//! Bounded as a sweep (`runner`): one `--max-concurrent` slot per thread (each runs starts),
//! `--sweep-timeout-ms`, and a timeout, a disconnect or the end of the drain raise the run's
//! flag, which stops every start at its next check.

use std::time::Instant;

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};

use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::runner::{self, Deadline, Slots};
use super::state::AppState;
use super::sweep::wants_ndjson;
use crate::engine::sweep::Stopped;
use crate::wire::{evaluator, ndjson_line, raw_problem, Evaluation, OptimizeEnd, OptimizeReport, OptimizeRequest};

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
    let slots = Slots::take(&state, state.limits.sweep_threads().min(optimization.start_count()))?;
    let limits = state.limits.clone();
    let metrics = state.metrics.clone();
    let deadline = Deadline::sweep(&state);
    if !wants_ndjson(&headers) {
        let work = move |flag: &_, threads| {
            let (report, samples) = optimization
                .run(threads, flag, evaluator(&limits, None), |_| true)
                .map_err(|Stopped| deadline.timeout())?;
            metrics.add_samples(samples);
            serde_json::to_vec(&report).map_err(|e| ApiError::internal(format!("serialising the optimisation: {e}")))
        };
        let bytes = runner::run(&state, slots, deadline, work).await?;
        return Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response());
    }
    Ok(runner::spawn(&state, slots, move |stream, threads| {
        let started = Instant::now();
        let mut count = 0;
        let result = optimization.run(threads, stream.flag(), evaluator(&limits, None), |evaluation: &Evaluation| {
            count += 1;
            stream.send(Bytes::from(ndjson_line(evaluation)))
        });
        let elapsed_s = started.elapsed().as_secs_f64();
        let end = match result {
            Ok((report, samples)) => {
                metrics.add_samples(samples);
                OptimizeEnd::finished(elapsed_s, report)
            }
            Err(Stopped) => OptimizeEnd::cut_short(count, elapsed_s, raw_problem(&stream.stop_problem())),
        };
        Bytes::from(ndjson_line(&end))
    }))
}
