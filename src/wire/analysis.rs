//! Request → engine → response, synchronously. The HTTP handlers run these on a blocking
//! thread; the CLI calls them directly, so both paths give byte-identical JSON.

use super::output::Format;
use super::output::{check_answer_size, check_rows_size, output_spec, SectionBytes};
use super::problem::RequestError;
use super::{CycleRequest, FitRequest, ForwardKinematicsRequest, LegLengthsDto, SizeReductionRequest};
use crate::config::Limits;
use crate::engine::{self, fit_trajectory, run_cycle, run_dynamics, run_kinematics};
use crate::engine::{Analysis, CycleInput, OutputSpec, SizeReductionReport, WorkspaceReport};
use crate::engine::{CycleReport, DynamicsSeries, ForwardKinematicsReport, KinematicsSeries};
use crate::engine::{EngineError, ForwardKinematicsError, IgnoredFields, Warning};
use crate::model::math::Vec3;
use crate::model::trajectory::OmegaChoice;
use crate::model::validation::{finite_slice, FieldPath, ValidationError};

/// `POST /v1/kinematics`, answered as JSON.
pub fn kinematics(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<KinematicsSeries, RequestError> {
    kinematics_as(request, ignored_fields, limits, Format::Json)
}

/// `POST /v1/kinematics`, its size checked for an answer in `format`.
pub fn kinematics_as(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
    format: Format,
) -> Result<KinematicsSeries, RequestError> {
    let (input, spec) = shaped_input(request, Analysis::Kinematics, || Ok(SectionBytes::default()), limits, format)?;
    let mut series = run_kinematics(&input, &spec)?;
    if let Some(summary) = series.summary.as_mut() {
        summary.warnings.extend(Warning::partial_period(&input));
    }
    series.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(series)
}

/// The engine's input of a series request and what its `output` asks of `analysis`, the answer
/// refused before computing when its series and `sections` (the `crushing` section's, given once
/// the input is valid) would exceed `--max-response-bytes` in `format` (`output::check_answer_size`).
fn shaped_input(
    request: &CycleRequest,
    analysis: Analysis,
    sections: impl FnOnce() -> Result<SectionBytes, RequestError>,
    limits: &Limits,
    format: Format,
) -> Result<(CycleInput, OutputSpec), RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let spec = output_spec(request.output.as_ref(), analysis)?;
    let samples = input.time.count as u64;
    check_answer_size(request.output.as_ref(), analysis, samples, sections()?, limits.max_response_bytes, format)?;
    Ok((input, spec))
}

/// `POST /v1/workspace`: leg ranges against the stroke and the worst cond(J_x), from the
/// kinematics summary of the cycle.
pub fn workspace(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<WorkspaceReport, RequestError> {
    let mut report = engine::workspace(&request.to_model(limits.max_samples)?)?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// `POST /v1/trajectory/fit`: harmonic least-squares fit of sampled poses (MODEL.md §2).
pub fn trajectory_fit(
    request: &FitRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<engine::TrajectoryFitReport, RequestError> {
    let home = match &request.home {
        Some(h) => {
            finite_slice("home", h)?;
            Some(Vec3::from_column_slice(h))
        }
        None => None,
    };
    let rows = request.samples.rows(home, limits.max_samples).map_err(|e| e.at("samples"))?;
    let (t, pose, relative) = (rows.t, rows.pose, rows.relative);
    // Same sample rules as a sampled trajectory (≥ 4, strictly increasing, finite).
    request.samples.sampled(t.clone(), pose.clone(), limits.max_samples).map_err(|e| e.at("samples"))?;
    let choice = match (request.omega, request.omega_range) {
        (Some(w), None) => OmegaChoice::Given(w),
        (None, range) => OmegaChoice::Estimate(range.map(|[a, b]| (a, b))),
        (Some(_), Some(_)) => {
            return Err(ValidationError::new("omega_range", "give `omega` or `omega_range`, not both").into())
        }
    };
    let mut report = fit_trajectory(&t, &pose, request.order, choice, relative).map_err(|e| match e {
        EngineError::Invalid(v) if v.field.is_under(&FieldPath::name("t")) => RequestError::Invalid(v.at("samples")),
        other => other.into(),
    })?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// `POST /v1/forward-kinematics`: poses from measured leg lengths, warm-started sample to sample.
pub fn forward_kinematics(
    request: &ForwardKinematicsRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<ForwardKinematicsReport, RequestError> {
    let (design, rows, start, options) = request.to_model(limits.max_samples)?;
    // Per sample: t, the pose, iterations, residual and cond(J_x).
    check_rows_size("lengths", rows.len(), 1 + 6 + 3, limits.max_response_bytes)?;
    let mut report =
        engine::forward_kinematics(&design, &rows, start, &options, request.t.as_deref()).map_err(|e| match e {
            ForwardKinematicsError::Sample { index, error } => {
                let field = match request.lengths {
                    LegLengthsDto::One(_) => "lengths".to_string(),
                    LegLengthsDto::Series(_) => format!("lengths[{index}]"),
                };
                RequestError::Invalid(ValidationError::new(field, error.to_string()))
            }
            ForwardKinematicsError::Engine(e) => e.into(),
        })?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// `POST /v1/dynamics`: the kinematics plus driving forces, power and no-load energy, as JSON.
pub fn dynamics(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<DynamicsSeries, RequestError> {
    dynamics_as(request, ignored_fields, limits, Format::Json)
}

/// `POST /v1/dynamics`, its size checked for an answer in `format`.
pub fn dynamics_as(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
    format: Format,
) -> Result<DynamicsSeries, RequestError> {
    let (input, spec) = shaped_input(request, Analysis::Dynamics, || Ok(SectionBytes::default()), limits, format)?;
    let mut series = run_dynamics(&input, None, &spec)?;
    if let Some(summary) = series.summary.as_mut() {
        summary.kinematics.warnings.extend(Warning::partial_period(&input));
    }
    series.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(series)
}

/// `POST /v1/cycle` (and `crusher-cycle run`): everything about one cycle
/// (`engine::run_cycle`). With a `crushing` section: the size reduction, and with
/// `crushing.chamber` the zones from the geometry, the crushing wrench and the loaded and no-load
/// forces; errors inside the section name `crushing.<field>`. Answered as JSON.
pub fn cycle(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<CycleReport, RequestError> {
    cycle_as(request, ignored_fields, limits, Format::Json)
}

/// `POST /v1/cycle`, its size checked for an answer in `format`.
pub fn cycle_as(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
    format: Format,
) -> Result<CycleReport, RequestError> {
    let mut crushing = None;
    let sections = || -> Result<SectionBytes, RequestError> {
        crushing = request.crushing.as_ref().map(|c| c.to_model().map_err(|e| e.at("crushing"))).transpose()?;
        Ok(SectionBytes::of(crushing.as_ref()))
    };
    let (input, spec) = shaped_input(request, Analysis::Cycle, sections, limits, format)?;
    let mut report = run_cycle(&input, crushing.as_ref(), &spec)?;
    if let Some(summary) = report.summary.as_mut() {
        summary.kinematics.warnings.extend(Warning::partial_period(&input));
    }
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// `POST /v1/calibrate` (and `crusher-cycle calibrate`): fit the crushing parameters to the
/// surveys (engine::calibration); unrecognised request fields become `unknown_field` warnings.
pub fn calibrate(
    request: &super::CalibrateRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<crate::engine::calibration::CalibrationReport, RequestError> {
    let mut report = crate::engine::calibration::calibrate(&request.to_model(limits.max_samples)?)?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// `POST /v1/size-reduction`: the feed through the zones (MODEL.md §6–7,
/// `engine::size_reduction`). Validation errors name fields relative to the request;
/// unrecognised request fields become `unknown_field` warnings.
pub fn size_reduction(
    request: &SizeReductionRequest,
    ignored_fields: &IgnoredFields,
    max_response_bytes: usize,
) -> Result<SizeReductionReport, RequestError> {
    let model = request.to_model()?;
    // Refused before computing, as every answer (issue #41): zones × sieves make its size.
    let bytes = SectionBytes::size_reduction_only(model.zones.len(), model.classes.sieve_count());
    if bytes > max_response_bytes as u64 {
        return Err(ValidationError::new(
            "zones",
            format!(
                "the answer would be about {bytes} bytes (every zone's distribution over the sieves), over the limit \
                 of {max_response_bytes} bytes (--max-response-bytes): give fewer zones or sieves"
            ),
        )
        .into());
    }
    let mut report = engine::size_reduction(
        model,
        request.request_frequency()?,
        None,
        request.breakage.is_none(),
        request.throughput,
    )?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// Numbers a monitor answer holds per sample: t, the pose, `valid`, its velocity and acceleration,
/// the six no-load forces, the crushing wrench, CSS and OSS (the events and summary are bounded).
const MONITOR_NUMBERS_PER_SAMPLE: u64 = 1 + 6 + 1 + 6 + 6 + 6 + 6 + 2;

/// `POST /v1/monitor` (and `crusher-cycle monitor`): the estimated state of the whole series
/// (engine::monitor, MODEL.md §9); unrecognised request fields become `unknown_field` warnings.
pub fn monitor(
    request: &super::MonitorRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<crate::engine::monitor::MonitorReport, RequestError> {
    let setup = super::monitor::setup(&request.design, request.crushing.as_ref(), &request.options)?;
    let chunk = request.measured.chunk(limits.max_samples).map_err(|e| e.at("measured"))?;
    check_rows_size("measured.t", chunk.t.len(), MONITOR_NUMBERS_PER_SAMPLE, limits.max_response_bytes)?;
    let mut report = crate::engine::monitor::monitor(setup, &chunk).map_err(|e| match e {
        EngineError::Invalid(v) => RequestError::Invalid(v.at("measured")),
        other => other.into(),
    })?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}
