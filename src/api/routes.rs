//! Thin handlers: extract, run the analysis on a blocking thread, answer.

use axum::extract::State;
use axum::http::{header, Method, Uri};
use axum::response::IntoResponse;
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use super::analysis;
use super::dto::{CycleRequest, KinematicsResponse};
use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::state::AppState;
use crate::config::RETRY_AFTER_S;
use crate::engine::progress::{self, CancelFlag};
use crate::engine::EngineError;

/// The paper example request, embedded at build time (`data/paper_example.json`).
pub const PAPER_EXAMPLE: &str = include_str!("../../data/paper_example.json");

/// Liveness and readiness answer.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok` (liveness) or `ready` (readiness).
    pub status: &'static str,
    /// Service version.
    pub version: &'static str,
}

/// Liveness: the process is up.
#[utoipa::path(get, path = "/healthz", tag = "operations", responses((status = 200, body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health { status: "ok", version: env!("CARGO_PKG_VERSION") })
}

/// Readiness: the service accepts analyses.
#[utoipa::path(get, path = "/readyz", tag = "operations", responses((status = 200, body = Health)))]
pub async fn readyz() -> Json<Health> {
    Json(Health { status: "ready", version: env!("CARGO_PKG_VERSION") })
}

/// The request reproducing the seed paper's numerical example on the reference design.
#[utoipa::path(get, path = "/v1/examples/paper", tag = "examples",
    responses((status = 200, description = "A complete cycle request, ready to POST", body = CycleRequest)))]
pub async fn paper_example() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], PAPER_EXAMPLE)
}

/// Inverse kinematics over the cycle: leg lengths, velocities, accelerations, cond(J_x).
#[utoipa::path(post, path = "/v1/kinematics", tag = "analysis", request_body = CycleRequest,
    responses(
        (status = 200, description = "Columnar time series and summary", body = KinematicsResponse),
        (status = 400, description = "Body is not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the size limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not a JSON body", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field or unanalysable pose", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Too many analyses in progress (--max-concurrent); retry after `Retry-After` seconds", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds to wait before retrying"))),
        (status = 504, description = "The analysis exceeded the compute timeout (--timeout-ms); ask for fewer samples", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn kinematics(
    State(state): State<AppState>,
    body: ApiJson<CycleRequest>,
) -> Result<Json<KinematicsResponse>, ApiError> {
    let limits = state.limits.clone();
    run_blocking(&state, move || analysis::kinematics(&body.value, &body.ignored_fields, &limits)).await.map(Json)
}

/// Run one analysis off the async executor, keeping the current tracing span, under the
/// service's limits. Every analysis handler goes through here, so each gets:
/// - the concurrency bound: no free permit → 503 `Overloaded` with `Retry-After` at once (no
///   queue); the permit is held by the computing thread until it really stops;
/// - the compute timeout: past `Limits::timeout_ms` → 504, and the engine loop is cancelled at
///   its next check (`engine::progress`); it is also cancelled when the client goes away;
/// - the `crusher_samples_computed_total` count.
pub async fn run_blocking<T, F>(state: &AppState, work: F) -> Result<T, ApiError>
where
    F: FnOnce() -> Result<T, ApiError> + Send + 'static,
    T: Send + 'static,
{
    let overloaded = ApiError::Overloaded { retry_after_s: RETRY_AFTER_S };
    let Ok(permit) = state.heavy.clone().try_acquire_owned() else {
        state.metrics.heavy_rejected();
        return Err(overloaded);
    };
    /// Raises the flag when this future ends for any reason (done, timed out, dropped).
    struct CancelOnDrop(CancelFlag);
    impl Drop for CancelOnDrop {
        fn drop(&mut self) {
            self.0.cancel();
        }
    }
    let flag = CancelFlag::new();
    let _cancel_on_drop = CancelOnDrop(flag.clone());
    let span = tracing::Span::current();
    let metrics = state.metrics.clone();
    let task = tokio::task::spawn_blocking(move || {
        let (result, samples) = progress::track(flag, || span.in_scope(work));
        metrics.add_samples(samples);
        drop(permit);
        result
    });
    let limit_ms = state.limits.timeout_ms;
    match tokio::time::timeout(state.limits.timeout(), task).await {
        Ok(Ok(Err(ApiError::Unanalysable(EngineError::Cancelled { .. })))) | Err(_) => {
            state.metrics.heavy_timed_out();
            Err(ApiError::Timeout { limit_ms })
        }
        Ok(Ok(result)) => result,
        Ok(Err(e)) => Err(ApiError::Internal(format!("analysis task failed: {e}"))),
    }
}

/// Unknown route: 404 problem+json.
pub async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound(uri.path().to_string())
}

/// Known route, wrong method: 405 problem+json.
pub async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::MethodNotAllowed(format!("{method} is not allowed on {}", uri.path()))
}
