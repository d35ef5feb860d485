//! Thin handlers: extract, run the analysis on a blocking thread, answer.

use axum::extract::State;
use axum::http::{header, Method, Uri};
use axum::response::IntoResponse;
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use super::analysis;
use super::dto::{CycleRequest, CycleResponse, DynamicsResponse, KinematicsResponse};
use super::error::{ApiError, Problem};
use super::extract::ApiJson;
use super::state::AppState;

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
    ))]
pub async fn kinematics(
    State(state): State<AppState>,
    body: ApiJson<CycleRequest>,
) -> Result<Json<KinematicsResponse>, ApiError> {
    let limits = state.limits.clone();
    run_blocking(move || analysis::kinematics(&body.value, &body.ignored_fields, &limits)).await.map(Json)
}

/// Driving forces of the six actuators over the cycle (leg model per `leg_model`), per-leg and
/// total power, no-load energy; includes every column of `/v1/kinematics`.
#[utoipa::path(post, path = "/v1/dynamics", tag = "analysis", request_body = CycleRequest,
    responses(
        (status = 200, description = "Columnar time series, energy and summary", body = DynamicsResponse),
        (status = 400, description = "Body is not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the size limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not a JSON body", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field, or unanalysable pose (degenerate leg, every sample singular)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn dynamics(
    State(state): State<AppState>,
    body: ApiJson<CycleRequest>,
) -> Result<Json<DynamicsResponse>, ApiError> {
    let limits = state.limits.clone();
    run_blocking(move || analysis::dynamics(&body.value, &body.ignored_fields, &limits)).await.map(Json)
}

/// Everything about one cycle, for dashboards: today the kinematics, driving forces, power and
/// no-load energy (size reduction and crushing energy will join). `crusher-cycle run` prints the same JSON.
#[utoipa::path(post, path = "/v1/cycle", tag = "analysis", request_body = CycleRequest,
    responses(
        (status = 200, description = "Columnar time series, energy and summary", body = CycleResponse),
        (status = 400, description = "Body is not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the size limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not a JSON body", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field, or unanalysable pose (degenerate leg, every sample singular)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn cycle(State(state): State<AppState>, body: ApiJson<CycleRequest>) -> Result<Json<CycleResponse>, ApiError> {
    let limits = state.limits.clone();
    run_blocking(move || analysis::cycle(&body.value, &body.ignored_fields, &limits)).await.map(Json)
}

/// Run CPU-bound work off the async executor, keeping the current tracing span.
pub async fn run_blocking<T, F>(work: F) -> Result<T, ApiError>
where
    F: FnOnce() -> Result<T, ApiError> + Send + 'static,
    T: Send + 'static,
{
    let span = tracing::Span::current();
    tokio::task::spawn_blocking(move || span.in_scope(work))
        .await
        .map_err(|e| ApiError::Internal(format!("analysis task failed: {e}")))?
}

/// Unknown route: 404 problem+json.
pub async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound(uri.path().to_string())
}

/// Known route, wrong method: 405 problem+json.
pub async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::MethodNotAllowed(format!("{method} is not allowed on {}", uri.path()))
}
