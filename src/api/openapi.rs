//! The OpenAPI document, generated from the handlers and DTOs. Checked in at
//! `openapi/openapi.json`; `tests/service/openapi_sync.rs` fails when the two differ.

use utoipa::openapi::RefOr;
use utoipa::{Modify, OpenApi};

use super::auth::BearerScheme;
use super::error::Problem;
use super::routes;
use crate::engine::{self, Warning};
use crate::wire::*;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "crusher-cycle",
        description = "Cycle analysis of a 6-DOF robotic crusher: a cone-crusher mantle on a Stewart platform of six hydraulic actuators. All quantities are SI (m, kg, s, rad, N, Pa, J, W); time series are columnar, one array per quantity. Errors are RFC 9457 application/problem+json.",
        license(name = "MIT OR Apache-2.0")
    ),
    modifiers(&PaperExample, &OutputFieldsPerRoute, &BearerScheme),
    paths(routes::healthz, routes::readyz, routes::paper_example, routes::loaded_example, routes::kinematics, routes::dynamics,
        routes::cycle, routes::workspace, routes::trajectory_fit, routes::forward_kinematics, routes::size_reduction,
        routes::calibrate, super::sweep::sweep, super::optimize::optimize, super::monitor::monitor,
        super::monitor::monitor_ws, super::monitor::monitor_example, super::routes::metrics),
    components(schemas(Problem, CycleRequest, engine::KinematicsSeries, engine::DynamicsSeries, engine::CycleReport,
        Warning, engine::WorkspaceReport, FitRequest, engine::TrajectoryFitReport, ForwardKinematicsRequest,
        engine::ForwardKinematicsReport, SizeReductionRequest, engine::SizeReductionReport, CalibrateRequest,
        crate::engine::calibration::CalibrationReport, SweepRequest, crate::wire::SweepReport,
        crate::wire::SweepPoint, crate::wire::SweepEnd, OptimizeRequest,
        crate::wire::OptimizeReport, crate::wire::Evaluation,
        crate::wire::OptimizeEnd, MonitorRequest, MonitorStreamConfig,
        crate::engine::monitor::MonitorReport)),
    tags(
        (name = "analysis", description = "Cycle analyses"),
        (name = "examples", description = "Ready-made requests"),
        (name = "operations", description = "Health and readiness probes, metrics"),
    )
)]
pub struct ApiDoc;

/// Every cycle request body (`CycleRequest` and its per-route copies) carries the paper example as its example: Swagger UI's
/// "Try it out" starts from a valid request, and contract fuzzers (scripts/fuzz.sh) send it,
/// so the 200 response schema of every cycle endpoint is checked, not only the errors.
struct PaperExample;

impl Modify for PaperExample {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let Ok(example) = serde_json::from_str::<serde_json::Value>(routes::PAPER_EXAMPLE) else { return };
        for item in openapi.paths.paths.values_mut() {
            let bodies =
                [&mut item.post, &mut item.put].into_iter().flatten().filter_map(|op| match op.request_body.as_mut() {
                    Some(RefOr::T(body)) => Some(body),
                    _ => None,
                });
            for content in bodies.flat_map(|body| body.content.values_mut()) {
                if let RefOr::T(content) = content {
                    // `CycleRequest` or, once `OutputFieldsPerRoute` has run, its per-route copies.
                    let is_cycle = matches!(&content.schema, Some(RefOr::Ref(r))
                        if OUTPUT_ROUTES.iter().any(|(_, _, name)| r.ref_location.ends_with(&format!("/{name}Request"))));
                    if is_cycle {
                        content.example = Some(example.clone());
                    }
                }
            }
        }
    }
}

/// Each cycle route's request names the fields its answer has: `/v1/kinematics` takes a
/// `KinematicsRequest` whose `output` is a `KinematicsOutput` (`fields` an enum of
/// `engine::Analysis::Kinematics.fields()`), likewise `Dynamics…` and `Cycle…` (the sweep's and
/// the optimiser's `base` are cycle requests). One Rust type, `CycleRequest`, parses all three:
/// the per-route schemas are copies of its schema that differ only in `output`.
struct OutputFieldsPerRoute;

const OUTPUT_ROUTES: [(engine::Analysis, &str, &str); 3] = [
    (engine::Analysis::Kinematics, "/v1/kinematics", "Kinematics"),
    (engine::Analysis::Dynamics, "/v1/dynamics", "Dynamics"),
    (engine::Analysis::Cycle, "/v1/cycle", "Cycle"),
];

impl Modify for OutputFieldsPerRoute {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use serde_json::{json, Value};
        // The schemas round-trip through JSON (utoipa's maps there are ordered by name, so
        // nothing else moves); editing them there keeps this short.
        let Some(components) = openapi.components.as_mut() else { return };
        let Ok(Value::Object(mut schemas)) = serde_json::to_value(&components.schemas) else { return };
        let (Some(request), Some(output)) = (schemas.get("CycleRequest").cloned(), schemas.remove("Output")) else {
            return;
        };
        for (analysis, _, name) in OUTPUT_ROUTES {
            let names: Vec<&str> = analysis.fields().iter().map(|f| f.name()).collect();
            let mut route_output = output.clone();
            route_output["properties"]["fields"]["items"] = json!({"type": "string", "enum": names});
            schemas.insert(format!("{name}Output"), route_output);
            let mut route_request = request.clone();
            if let Some(Value::Array(choices)) = route_request.pointer_mut("/properties/output/oneOf") {
                for choice in choices.iter_mut().filter(|c| c.get("$ref").is_some()) {
                    choice["$ref"] = json!(format!("#/components/schemas/{name}Output"));
                }
            }
            schemas.insert(format!("{name}Request"), route_request);
        }
        let Ok(edited) = serde_json::from_value(Value::Object(schemas)) else { return };
        components.schemas = edited;
        for (_, path, name) in OUTPUT_ROUTES {
            let body = openapi
                .paths
                .paths
                .get_mut(path)
                .and_then(|item| item.post.as_mut())
                .and_then(|op| op.request_body.as_mut());
            let Some(RefOr::T(body)) = body else { continue };
            for content in body.content.values_mut() {
                if let RefOr::T(content) = content {
                    content.schema = Some(RefOr::Ref(utoipa::openapi::Ref::from_schema_name(format!("{name}Request"))));
                }
            }
        }
    }
}

/// The document as pretty JSON with a trailing newline (the checked-in form).
pub fn openapi_json() -> String {
    let mut s = ApiDoc::openapi().to_pretty_json().unwrap_or_default();
    s.push('\n');
    s
}
