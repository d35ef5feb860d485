//! `POST /v1/sweep`: maps to `wire::Sweep` on the engine's pool, answering JSON or, with
//! `Accept: application/x-ndjson`, one line per point as it finishes and a final line. A point
//! is `wire::evaluate_point` (the `/v1/cycle` path). The sweep runs through `runner` on one
//! `--max-concurrent` slot per thread it computes on; past `--sweep-timeout-ms`, when the client
//! goes away or when the drain ends, its flag is raised and every worker stops at its next check.

use std::time::Instant;

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};

use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::runner::{self, Deadline, Slots};
use super::state::AppState;
use crate::engine::sweep::Stopped;
use crate::wire::{evaluator, ndjson_line, raw_problem, SweepEnd, SweepPoint, SweepReport, SweepRequest, NDJSON};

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
    let slots = Slots::take(&state, state.limits.sweep_threads().min(sweep.count()))?;
    let limits = state.limits.clone();
    let metrics = state.metrics.clone();
    let indices: Vec<usize> = (0..sweep.count()).collect();
    let deadline = Deadline::sweep(&state);
    if !wants_ndjson(&headers) {
        let work = move |flag: &_, threads| {
            let (points, samples) = sweep
                .run(&indices, threads, flag, evaluator(&limits, base_problem), |_| true)
                .map_err(|Stopped| deadline.timeout())?;
            metrics.add_samples(samples);
            serde_json::to_vec(&SweepReport::new(points, sweep.objective()))
                .map_err(|e| ApiError::internal(format!("serialising the sweep: {e}")))
        };
        let bytes = runner::run(&state, slots, deadline, work).await?;
        return Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response());
    }
    Ok(runner::spawn(&state, slots, move |stream, threads| {
        let started = Instant::now();
        let (mut count, mut failed) = (0, 0);
        let result =
            sweep.run(&indices, threads, stream.flag(), evaluator(&limits, base_problem), |point: &SweepPoint| {
                count += 1;
                failed += usize::from(point.failed());
                stream.send(Bytes::from(ndjson_line(point)))
            });
        let elapsed_s = started.elapsed().as_secs_f64();
        let end = match result {
            Ok((points, samples)) => {
                metrics.add_samples(samples);
                SweepEnd::finished(elapsed_s, SweepReport::new(points, sweep.objective()))
            }
            Err(Stopped) => SweepEnd::cut_short(count, failed, elapsed_s, raw_problem(&stream.stop_problem())),
        };
        Bytes::from(ndjson_line(&end))
    }))
}

/// The client asks for the NDJSON stream (`Accept: application/x-ndjson`).
pub(super) fn wants_ndjson(headers: &HeaderMap) -> bool {
    headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).is_some_and(|v| v.to_ascii_lowercase().contains(NDJSON))
}
