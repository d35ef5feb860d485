//! One sweep or optimisation point on the `/v1/cycle` path: [`evaluate_point`] (shared by the
//! HTTP handlers, the CLI and the benches) and the [`evaluator`] the runs take.

use serde::Serialize;
use serde_json::value::RawValue;
use serde_json::Value;

use super::super::analysis;
use super::super::output::to_json;
use super::super::problem::{Problem, RequestError};
use super::super::{parse_json, CycleRequest};
use crate::config::Limits;
use crate::engine::EngineError;
use crate::model::validation::ValidationError;

/// What evaluating one point's request gave: the status its own `POST /v1/cycle` would get and
/// that call's exact body (the answer, or the problem details).
#[derive(Debug, Clone)]
pub struct PointOutcome {
    pub status: u16,
    pub body: Box<RawValue>,
}

/// One point: exactly what `POST /v1/cycle` answers for `request` (status and body bytes);
/// `None` once the computation was cancelled (the caller runs it under `progress::track`). The
/// request is serialised and parsed as the endpoint parses a body (size limit, unknown-field
/// warnings), analysed by `analysis::cycle` and serialised as the endpoint does.
pub fn evaluate_point(request: &Value, limits: &Limits) -> Option<PointOutcome> {
    let cycle = || -> Result<Vec<u8>, RequestError> {
        let bytes = serde_json::to_vec(request).map_err(|e| RequestError::Internal(format!("point request: {e}")))?;
        if bytes.len() > limits.max_body_bytes {
            return Err(RequestError::PayloadTooLarge { limit: limits.max_body_bytes });
        }
        let body = parse_json::<CycleRequest>(&bytes)?;
        let response = analysis::cycle(&body.value, &body.ignored_fields, limits)?;
        to_json(&response, false)
    };
    // A panic in one point is that point's 500, not the sweep's.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(cycle))
        .unwrap_or_else(|_| Err(RequestError::Internal("a sweep point panicked".into())));
    match result {
        Err(RequestError::Unanalysable(EngineError::Cancelled { .. })) => None,
        Ok(bytes) => Some(outcome(bytes)),
        Err(e) => Some(problem_outcome(&e)),
    }
}

/// The evaluator a sweep or an optimisation runs: a point whose request could not be built (an
/// axis' parent missing at that point) is its 422 naming the axis; with `base_problem`
/// ([`SweepRequest::base_problem`]) every point is that problem, as its `/v1/cycle` call would be.
pub fn evaluator(
    limits: &Limits,
    base_problem: Option<RequestError>,
) -> impl Fn(Result<Value, ValidationError>) -> Option<PointOutcome> + Sync + '_ {
    let every_point = base_problem.map(|e| problem_outcome(&e));
    move |request| match (&every_point, request) {
        (Some(outcome), _) => Some(outcome.clone()),
        (None, Ok(request)) => evaluate_point(&request, limits),
        (None, Err(e)) => Some(problem_outcome(&RequestError::Invalid(e))),
    }
}

fn outcome(bytes: Vec<u8>) -> PointOutcome {
    let body = String::from_utf8(bytes).ok().and_then(|s| RawValue::from_string(s).ok());
    match body {
        Some(body) => PointOutcome { status: 200, body },
        None => problem_outcome(&RequestError::Internal("a sweep point's answer is not JSON".into())),
    }
}

fn problem_outcome(e: &RequestError) -> PointOutcome {
    if let RequestError::Internal(msg) = e {
        tracing::error!(error = %msg, "internal error in a sweep point");
    }
    PointOutcome { status: e.status(), body: raw_problem(&e.problem()) }
}

/// A problem body as raw JSON (the bytes an error answer carries).
pub fn raw_problem(problem: &Problem) -> Box<RawValue> {
    serde_json::value::to_raw_value(problem).unwrap_or_default()
}

/// One NDJSON line (with its newline).
pub fn ndjson_line<T: Serialize>(value: &T) -> Vec<u8> {
    let mut line = serde_json::to_vec(value).unwrap_or_default();
    line.push(b'\n');
    line
}
