//! Thin handlers: extract, run the analysis on a blocking thread, answer.

use axum::extract::State;
use axum::http::{header, Method, Uri};
use axum::response::IntoResponse;
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use super::analysis;
use super::dto::{CycleRequest, KinematicsResponse, SizeReductionRequest, SizeReductionResponse};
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

/// Size reduction over n crushing zones and the crushing energy (MODEL.md §6–7).
#[utoipa::path(post, path = "/v1/size-reduction", tag = "analysis", request_body = SizeReductionRequest,
    responses(
        (status = 200, description = "Product and zone distributions, F80/P80, energy", body = SizeReductionResponse),
        (status = 400, description = "Body is not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over the size limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not a JSON body", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field: sieves, fractions, zones or law parameters", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn size_reduction(body: ApiJson<SizeReductionRequest>) -> Result<Json<SizeReductionResponse>, ApiError> {
    run_blocking(move || {
        let mut response = analysis::size_reduction(&body.value, None)?;
        response.warnings.extend(analysis::ignored_field_warnings(&body.ignored_fields));
        Ok(response)
    })
    .await
    .map(Json)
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
