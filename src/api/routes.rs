//! Thin handlers: extract, run the analysis on a blocking thread, answer.

use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::{header, HeaderMap, Method, Uri};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, Problem};
use super::extract::{ApiJson, JsonOrCsv};
use super::runner::{run_blocking, AnswerShare};
use super::state::AppState;
use crate::config::Limits;
use crate::engine::calibration::CalibrationReport;
use crate::engine::{Analysis, Field, IgnoredFields};
use crate::engine::{ForwardKinematicsReport, SizeReductionReport, TrajectoryFitReport, WorkspaceReport};
use crate::wire::analysis;
use crate::wire::output::{answer_bytes_as, Format};
use crate::wire::table::render;
use crate::wire::{
    CalibrateRequest, CycleRequest, CycleRequestSchema, DynamicsRequestSchema, FitQuery, FitRequest,
    ForwardKinematicsRequest, KinematicsRequestSchema, RequestError, SeriesRoute, SizeReductionRequest,
};
use crate::wire::{CycleRoute, DynamicsRoute, KinematicsRoute, ProblemKind};
use std::collections::BTreeMap;
use std::marker::PhantomData;
use utoipa::openapi::{RefOr, Schema};
use utoipa::PartialSchema;

/// The paper example request, embedded at build time (`data/paper_example.json`).
pub const PAPER_EXAMPLE: &str = include_str!("../../data/paper_example.json");

/// The loaded example request (`data/loaded_example.json`): the reference design gyrating at
/// 30 rad/s in a small crushing chamber.
pub const LOADED_EXAMPLE: &str = include_str!("../../data/loaded_example.json");

/// Liveness and readiness answer.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok` (liveness), `ready` (readiness), or why the service is not ready.
    pub status: &'static str,
    /// Service version.
    pub version: &'static str,
}

/// Liveness: the process is up.
#[utoipa::path(get, path = "/healthz", tag = "operations",
    responses((status = 200, description = "The process is up", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health { status: "ok", version: env!("CARGO_PKG_VERSION") })
}

/// Prometheus metrics in the text exposition format.
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses((status = 200, description = "Prometheus text exposition format 0.0.4", body = String, content_type = "text/plain")))]
pub async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    state.metrics.set_bytes_in_flight(state.body_bytes.used(), state.answer_bytes.used());
    let body = state.metrics.render(state.heavy_in_flight(), state.limits.max_concurrent);
    ([(header::CONTENT_TYPE, super::metrics::PROMETHEUS_TEXT)], body)
}

/// Readiness: the service accepts analyses.
#[utoipa::path(get, path = "/readyz", tag = "operations",
    responses((status = 200, description = "The service accepts analyses", body = Health),
        (status = 503, description = "The service refuses every analysis (`--max-concurrent 0`)", body = Health)))]
pub async fn readyz(State(state): State<AppState>) -> Response {
    // `--max-concurrent 0` refuses every analysis (maintenance): not ready for traffic.
    match state.limits.max_concurrent {
        0 => (
            axum::http::StatusCode::SERVICE_UNAVAILABLE,
            Json(Health { status: "refusing analyses (--max-concurrent 0)", version: env!("CARGO_PKG_VERSION") }),
        )
            .into_response(),
        _ => Json(Health { status: "ready", version: env!("CARGO_PKG_VERSION") }).into_response(),
    }
}

/// The request reproducing the seed paper's numerical example on the reference design.
#[utoipa::path(get, path = "/v1/examples/paper", tag = "examples",
    responses((status = 200, description = "A complete cycle request, ready to POST", body = CycleRequestSchema)))]
pub async fn paper_example() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], PAPER_EXAMPLE)
}

/// A loaded cycle: the reference design gyrating at ω = 30 rad/s (286 rpm) with a small
/// crushing chamber (`crushing.chamber`), so `/v1/cycle` returns loaded forces in the kN range.
#[utoipa::path(get, path = "/v1/examples/loaded", tag = "examples",
    responses((status = 200, description = "A complete cycle request with a crushing chamber, ready to POST", body = CycleRequestSchema)))]
pub async fn loaded_example() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], LOADED_EXAMPLE)
}

/// The analysis routes, one row each: `series` answers route `R`'s shaped series (JSON, CSV or
/// Arrow per `Accept`, [`SeriesAnswers`]), `json` the JSON of an analysis of the body. Each row
/// gives the path, the request schema, the 422 reasons and the handler's doc (the operation's
/// summary); the answers every analysis shares are [`AnalysisErrors`].
macro_rules! analysis_route {
    ($(#[doc = $doc:tt])* series $name:ident: $path:tt, $schema:ident, $answers:ident, invalid = $invalid:tt, $route:ty) => {
        $(#[doc = $doc])*
        #[utoipa::path(post, path = $path, tag = "analysis", request_body = $schema,
            responses(
                $answers,
                (status = 422, description = $invalid, body = Problem, content_type = "application/problem+json"),
                AnalysisErrors,
            ))]
        pub async fn $name(state: State<AppState>, headers: HeaderMap, body: ApiJson<CycleRequest>) -> SeriesAnswer {
            series::<$route>(state, headers, body).await
        }
    };
    ($(#[doc = $doc:tt])* json $name:ident: $path:tt, $schema:ident($request:ty) => $report:ident, ok = $ok:tt, invalid = $invalid:tt, $analyse:expr) => {
        $(#[doc = $doc])*
        #[utoipa::path(post, path = $path, tag = "analysis", request_body = $schema,
            responses(
                (status = 200, description = $ok, body = $report),
                (status = 422, description = $invalid, body = Problem, content_type = "application/problem+json"),
                AnalysisErrors,
            ))]
        pub async fn $name(state: State<AppState>, body: ApiJson<$request>) -> JsonAnswer<$report> {
            json_answer(state, body, $analyse).await
        }
    };
}

analysis_route! {
    /// Inverse kinematics over the cycle: leg lengths, velocities, accelerations, cond(J_x).
    series kinematics: "/v1/kinematics", KinematicsRequestSchema, KinematicsAnswers,
    invalid = "Invalid field or unanalysable pose", KinematicsRoute
}

analysis_route! {
    /// Workspace check of a cycle: every leg's length range against its stroke, the worst
    /// cond(J_x) and where, and `feasible` with reasons.
    json workspace: "/v1/workspace", CycleRequestSchema(CycleRequest) => WorkspaceReport,
    ok = "Leg ranges, worst condition number, feasibility",
    invalid = "Invalid field or unanalysable pose", analysis::workspace
}

/// Least-squares harmonic fit (seed eq. 51 form) of sampled poses; ω given or estimated.
/// JSON body, or the samples as a `text/csv` body (seed Table 2 layout) with the options as query
/// parameters (the query applies to CSV bodies only).
#[utoipa::path(post, path = "/v1/trajectory/fit", tag = "analysis",
    request_body(description = "A FitRequest, or the samples as CSV (Time,AX,AY,AZ,DX,DY,DZ)",
        content((FitRequest = "application/json"), (String = "text/csv"))),
    params(FitQuery),
    responses(
        (status = 200, description = "Harmonic coefficients (paste as trajectory.harmonic), residuals, R²", body = TrajectoryFitReport),
        (status = 422, description = "Invalid samples, option or query parameter; ω not determined", body = Problem, content_type = "application/problem+json"),
        AnalysisErrors,
    ))]
pub async fn trajectory_fit(
    state: State<AppState>,
    query: Result<Query<FitQuery>, QueryRejection>,
    body: JsonOrCsv<FitRequest>,
) -> JsonAnswer<TrajectoryFitReport> {
    let body = match body {
        JsonOrCsv::Json(json) => json,
        JsonOrCsv::Csv(csv) => {
            let Query(query) = query.map_err(|e| ApiError::shape("query", e.body_text()))?;
            ApiJson { value: query.into_request(csv)?, ignored_fields: IgnoredFields::default() }
        }
    };
    json_answer(state, body, analysis::trajectory_fit).await
}

analysis_route! {
    /// Forward kinematics: mantle pose(s) from measured leg lengths (Newton–Raphson on SO(3)).
    json forward_kinematics: "/v1/forward-kinematics", ForwardKinematicsRequest(ForwardKinematicsRequest) => ForwardKinematicsReport,
    ok = "Poses, iterations and residuals per set of lengths",
    invalid = "Invalid field, lengths not reachable (no convergence) or singular pose", analysis::forward_kinematics
}

analysis_route! {
    /// Size reduction over n crushing zones and the crushing energy (MODEL.md §6–7).
    json size_reduction: "/v1/size-reduction", SizeReductionRequest(SizeReductionRequest) => SizeReductionReport,
    ok = "Product and zone distributions, F80/P80, energy",
    invalid = "Invalid field: sieves, fractions, zones or law parameters",
    |request, ignored, limits| analysis::size_reduction(request, ignored, limits.max_response_bytes)
}

analysis_route! {
    /// Calibration: fit the selection, breakage and pressure parameters to plant surveys by
    /// weighted least squares (Levenberg–Marquardt with bounds), with standard errors, 95 %
    /// intervals, correlations, identifiability, and the surveys measured against predicted.
    json calibrate: "/v1/calibrate", CalibrateRequest(CalibrateRequest) => CalibrationReport,
    ok = "Fitted parameters (paste into a size-reduction request), statistics, surveys measured vs predicted",
    invalid = "Invalid field: surveys, product on other sieves, no compressing zone, unknown parameter, bound outside the law's validity",
    analysis::calibrate
}

analysis_route! {
    /// Driving forces of the six actuators over the cycle (leg model per `leg_model`), per-leg and
    /// total power, no-load energy; includes every column of `/v1/kinematics`.
    series dynamics: "/v1/dynamics", DynamicsRequestSchema, DynamicsAnswers,
    invalid = "Invalid field, or unanalysable pose (degenerate leg, every sample singular)", DynamicsRoute
}

analysis_route! {
    /// Everything about one cycle, for dashboards: the kinematics, driving forces, power and
    /// no-load energy; with a `crushing` section also the size reduction and the energy per cycle
    /// (E1, E0 per cycle, total), and with `crushing.chamber` the zones from the liner geometry,
    /// the crushing wrench and the loaded forces next to the no-load ones. `crusher-cycle run`
    /// prints the same JSON.
    series cycle: "/v1/cycle", CycleRequestSchema, CycleAnswers,
    invalid = "Invalid field (inside the crushing section: `crushing.<field>`; liners that touch or cross, empty chamber, non-periodic trajectory with crushing), or unanalysable pose (degenerate leg, every sample singular)",
    CycleRoute
}

/// A series answer as CSV (RFC 4180): a header row of the flattened JSON names (`t`, `x` …
/// `gamma`, `leg1_length` …, `crushing_wrench_fx` …), one row per returned sample, the JSON
/// answer's numbers (SI units as documented for each JSON field).
#[derive(ToSchema)]
#[schema(value_type = String)]
#[allow(dead_code)]
pub struct CsvTable(String);

/// A series answer as an Arrow IPC stream: one record batch, a float64 column per series
/// (`force_valid` boolean) under the CSV names; the rest of the answer as JSON in the schema's
/// custom metadata `crusher_cycle`.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
#[allow(dead_code)]
pub struct ArrowStream(Vec<u8>);

/// The error answers every analysis endpoint shares (each path adds its own 422 reasons), each
/// under its kind's status. Documentation only: the responses themselves are built by [`ApiError`].
pub struct AnalysisErrors;

impl AnalysisErrors {
    /// The kinds, what each means on an analysis route, and the header it sets (name, meaning, schema).
    #[allow(clippy::type_complexity)] // one table row per kind reads better than a struct for seven rows
    const KINDS: [(ProblemKind, &'static str, Option<(&'static str, &'static str, fn() -> RefOr<Schema>)>); 7] = [
        (ProblemKind::MalformedJson, "Body is not JSON", None),
        (
            ProblemKind::Unauthorized,
            "An API key is required (the server was started with --api-keys-file) and none or a wrong one was sent",
            Some(("WWW-Authenticate", "`Bearer realm=\"crusher-cycle\"`", String::schema)),
        ),
        (
            ProblemKind::BodyTimeout,
            "The body arrived slower than --body-min-rate over a --body-rate-window-ms, stalled (--body-stall-ms) or took longer than --body-total-timeout-ms",
            None,
        ),
        (ProblemKind::PayloadTooLarge, "Body over the size limit (--max-body-bytes)", None),
        (ProblemKind::UnsupportedMediaType, "Not a JSON body (where CSV is not accepted either)", None),
        (
            ProblemKind::Overloaded,
            "Too many analyses in progress (--max-concurrent), request bodies in flight (--max-inflight-body-bytes) or answer bytes being computed or sent (--max-inflight-answer-bytes); retry after `Retry-After` seconds",
            Some(("Retry-After", "Seconds to wait before retrying", u64::schema)),
        ),
        (ProblemKind::Timeout, "The analysis exceeded the compute timeout (--timeout-ms); ask for fewer samples", None),
    ];
}

impl utoipa::IntoResponses for AnalysisErrors {
    fn responses() -> BTreeMap<String, RefOr<utoipa::openapi::Response>> {
        use utoipa::openapi::{header::HeaderBuilder, ContentBuilder, Ref, ResponseBuilder};
        let problem = ContentBuilder::new().schema(Some(Ref::from_schema_name("Problem"))).build();
        Self::KINDS
            .iter()
            .map(|(kind, description, header)| {
                let mut response = ResponseBuilder::new().description(*description);
                if let Some((name, meaning, schema)) = header {
                    let header = HeaderBuilder::new().schema(Some(schema())).description(Some(*meaning));
                    response = response.header(*name, header.build());
                }
                let response = response.content(super::error::PROBLEM_JSON, problem.clone()).build();
                (kind.status().to_string(), RefOr::T(response))
            })
            .collect()
    }
}

/// A JSON analysis' answer, or the problem.
pub type JsonAnswer<T> = Result<Json<T>, ApiError>;

/// A series route's answer: the series in the format asked for, or the problem.
pub type SeriesAnswer = Result<Response, ApiError>;

/// The answers of series route `R` besides its 422 reasons and [`AnalysisErrors`]: the series in
/// the three formats, and 406. Documentation only, as [`AnalysisErrors`].
pub struct SeriesAnswers<R>(PhantomData<R>);
pub type KinematicsAnswers = SeriesAnswers<KinematicsRoute>;
pub type DynamicsAnswers = SeriesAnswers<DynamicsRoute>;
pub type CycleAnswers = SeriesAnswers<CycleRoute>;

impl<R: SeriesRoute> utoipa::IntoResponses for SeriesAnswers<R> {
    fn responses() -> BTreeMap<String, RefOr<utoipa::openapi::Response>> {
        use utoipa::openapi::{ContentBuilder, Ref, ResponseBuilder};
        let schema = |name: std::borrow::Cow<'static, str>| {
            ContentBuilder::new().schema(Some(Ref::from_schema_name(name))).build()
        };
        let parts = if R::ANALYSIS.has(Field::Energy) { "series, energy and summary" } else { "series and summary" };
        let ok = ResponseBuilder::new()
            .description(format!(
                "Columnar time {parts} (JSON), or the series as CSV or an Arrow IPC stream (`Accept`, docs/API.md \"Formats\")"
            ))
            .content(Format::Json.media_type(), schema(R::Report::name()))
            .content(Format::Csv.media_type(), schema(CsvTable::name()))
            .content(Format::Arrow.media_type(), schema(ArrowStream::name()))
            .build();
        let not_acceptable = ResponseBuilder::new()
            .description(
                "The Accept header names none of the three formats, or a CSV/Arrow answer would have no series",
            )
            .content(super::error::PROBLEM_JSON, schema(Problem::name()))
            .build();
        BTreeMap::from([
            ("200".to_string(), RefOr::T(ok)),
            (ProblemKind::NotAcceptable.status().to_string(), RefOr::T(not_acceptable)),
        ])
    }
}

/// A JSON answer: `analysis` of the body under the limits on the blocking pool (the permits,
/// the compute timeout).
async fn json_answer<T, A>(
    State(state): State<AppState>,
    body: ApiJson<T>,
    analysis: impl FnOnce(&T, &IgnoredFields, &Limits) -> Result<A, RequestError> + Send + 'static,
) -> JsonAnswer<A>
where
    T: Send + 'static,
    A: Send + 'static,
{
    let limits = state.limits.clone();
    run_blocking(&state, move || Ok(analysis(&body.value, &body.ignored_fields, &limits)?)).await.map(Json)
}

/// The series routes ([`SeriesRoute`]: `/v1/kinematics`, `/v1/dynamics`, `/v1/cycle`): the
/// format the `Accept` header asks for ([`negotiate`]), the answer's estimated bytes reserved
/// (`--max-inflight-answer-bytes`), the route's analysis run under the limits on the blocking pool
/// and its response rendered there, shaped by the request's `output` (the analysis refuses an
/// answer over `--max-response-bytes` in that format before computing).
async fn series<R: SeriesRoute>(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: ApiJson<CycleRequest>,
) -> SeriesAnswer {
    let format = negotiate(&headers)?;
    let limits = state.limits.clone();
    let share = AnswerShare::reserve(&state, answer_estimate(&body.value, R::ANALYSIS, format, &limits))?;
    let bytes = run_blocking(&state, move || {
        let response = R::analyse(&body.value, &body.ignored_fields, &limits, format)?;
        Ok(render(response, format, false)?)
    })
    .await?;
    Ok(share.respond(
        bytes,
        match format {
            Format::Json => "application/json",
            Format::Csv => "text/csv; charset=utf-8; header=present",
            Format::Arrow => Format::Arrow.media_type(),
        },
    ))
}

/// The bytes to reserve for the answer of `request` before computing it: the series estimate
/// (`wire::output`) of its samples, at most `--max-response-bytes` (a larger one is refused
/// before computing); a grid that does not tell its samples is refused too, so it reserves the
/// fixed part only.
fn answer_estimate(request: &CycleRequest, kind: Analysis, format: Format, limits: &Limits) -> u64 {
    let samples = request.time.sample_count().filter(|n| n.is_finite() && *n >= 0.0).unwrap_or(0.0);
    let samples = (samples as u64).min(limits.max_samples as u64);
    answer_bytes_as(request.output.as_ref(), kind, samples, format).min(limits.max_response_bytes as u64)
}

/// The answer's format from the `Accept` header (RFC 9110 §12.5.1): the media range with the
/// highest q that one of JSON, CSV or Arrow matches, the first on a tie; no header, `*/*` and
/// `application/*` are JSON, `text/*` is CSV. An entry whose q is not a qvalue (`q=1.5`,
/// `q=inf`, `q=NaN`) is ignored, as if it were not there. A header that none matches is a 406.
pub fn negotiate(headers: &HeaderMap) -> Result<Format, ApiError> {
    let mut best: Option<(f32, Format)> = None;
    let mut any = false;
    for value in headers.get_all(header::ACCEPT) {
        let Ok(value) = value.to_str() else { continue };
        for range in value.split(',') {
            let mut parts = range.split(';').map(str::trim);
            let media = parts.next().unwrap_or_default().to_ascii_lowercase();
            let q = parts.find_map(|p| p.strip_prefix("q=").or_else(|| p.strip_prefix("Q="))).map_or(Some(1.0), qvalue);
            let (false, Some(q)) = (media.is_empty(), q) else { continue };
            any = true;
            let format = match media.as_str() {
                "application/json" | "application/*" | "*/*" => Format::Json,
                "text/csv" | "text/*" => Format::Csv,
                "application/vnd.apache.arrow.stream" => Format::Arrow,
                _ => continue,
            };
            if q > 0.0 && best.is_none_or(|(b, _)| q > b) {
                best = Some((q, format));
            }
        }
    }
    match best {
        Some((_, format)) => Ok(format),
        None if !any => Ok(Format::Json),
        None => Err(ApiError::Request(RequestError::NotAcceptable(format!(
            "this route answers {}: the Accept header names none of them",
            Format::ALL.map(Format::media_type).join(", ")
        )))),
    }
}

/// A qvalue (RFC 9110 §12.4.2): `0` to `1` with at most three decimals; anything else `None`.
fn qvalue(text: &str) -> Option<f32> {
    let (whole, decimals) = text.split_once('.').unwrap_or((text, ""));
    let digits = decimals.len() <= 3 && decimals.bytes().all(|b| b.is_ascii_digit());
    match whole {
        "0" if digits => text.parse().ok(),
        "1" if digits && decimals.bytes().all(|b| b == b'0') => Some(1.0),
        _ => None,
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
