//! The OpenAPI document, generated from the handlers and DTOs. Checked in at
//! `openapi/openapi.json`; `tests/openapi_sync.rs` fails when the two differ.

use utoipa::OpenApi;

use super::dto::*;
use super::error::Problem;
use super::routes;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "crusher-cycle",
        description = "Cycle analysis of a 6-DOF robotic crusher: a cone-crusher mantle on a Stewart platform of six hydraulic actuators. All quantities are SI (m, kg, s, rad, N, Pa, J, W); time series are columnar, one array per quantity. Errors are RFC 9457 application/problem+json.",
        license(name = "MIT OR Apache-2.0")
    ),
    paths(routes::healthz, routes::readyz, routes::paper_example, routes::loaded_example, routes::kinematics, routes::dynamics, routes::cycle,
        routes::workspace, routes::trajectory_fit, routes::forward_kinematics, routes::size_reduction),
    components(schemas(Problem, CycleRequest, KinematicsResponse, DynamicsResponse, CycleResponse, WarningDto,
        WorkspaceResponse, FitRequest, FitResponse, ForwardKinematicsRequest, ForwardKinematicsResponse,
        SizeReductionRequest, SizeReductionResponse)),
    tags(
        (name = "analysis", description = "Cycle analyses"),
        (name = "examples", description = "Ready-made requests"),
        (name = "operations", description = "Health and readiness probes"),
    )
)]
pub struct ApiDoc;

/// The document as pretty JSON with a trailing newline (the checked-in form).
pub fn openapi_json() -> String {
    let mut s = ApiDoc::openapi().to_pretty_json().unwrap_or_default();
    s.push('\n');
    s
}
