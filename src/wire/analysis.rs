//! Request → engine → response, synchronously. The HTTP handlers run these on a blocking
//! thread; the CLI calls them directly, so both paths give byte-identical JSON.

use super::output::{Shape, CYCLE_FIELDS, DYNAMICS_FIELDS, KINEMATICS_FIELDS};
use super::problem::RequestError;
use super::{
    CycleRequest, CycleResponse, DynamicsResponse, FitRequest, FitResponse, ForwardKinematicsRequest,
    ForwardKinematicsResponse, KinematicsResponse, LegLengthsDto, PoseSeriesDto, SizeReductionRequest,
    SizeReductionResponse, WorkspaceResponse,
};
use crate::config::Limits;
use crate::engine::{self, check_finite, fit_trajectory, run_cycle, run_dynamics, run_kinematics, SeriesSpec};
use crate::engine::{EngineError, ForwardKinematicsError, IgnoredFields, Warning};
use crate::model::math::Vec3;
use crate::model::trajectory::OmegaChoice;
use crate::model::validation::{finite_slice, ValidationError};

/// `POST /v1/kinematics`.
pub fn kinematics(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<KinematicsResponse, RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let shape = Shape::new(request.output.as_ref(), KINEMATICS_FIELDS)?;
    let mut series = run_kinematics(&input, &shape.series())?;
    series.summary.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(KinematicsResponse::new(series, &shape))
}

/// `POST /v1/workspace`: leg ranges against the stroke and the worst cond(J_x), from the
/// kinematics summary of the cycle.
pub fn workspace(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<WorkspaceResponse, RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let series = run_kinematics(&input, &SeriesSpec::NONE)?;
    let mut response = WorkspaceResponse::new(&series, &input.design, input.max_condition);
    response.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(response)
}

/// `POST /v1/trajectory/fit`: harmonic least-squares fit of sampled poses (MODEL.md §2).
pub fn trajectory_fit(
    request: &FitRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<FitResponse, RequestError> {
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
    let report = fit_trajectory(&t, &pose, request.order, choice, relative).map_err(|e| match e {
        EngineError::Invalid(v) if v.field.starts_with('t') => RequestError::Invalid(v.at("samples")),
        other => other.into(),
    })?;
    let mut response = FitResponse::new(report);
    response.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(response)
}

/// `POST /v1/forward-kinematics`: poses from measured leg lengths, warm-started sample to sample.
pub fn forward_kinematics(
    request: &ForwardKinematicsRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<ForwardKinematicsResponse, RequestError> {
    let (design, rows, start, options) = request.to_model(limits.max_samples)?;
    let report =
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
    let [x, y, z, alpha, beta, gamma] = report.pose;
    let mut warnings = report.warnings;
    warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(ForwardKinematicsResponse {
        t: request.t.clone(),
        pose: PoseSeriesDto { x, y, z, alpha, beta, gamma },
        iterations: report.iterations,
        residual: report.residual,
        jacobian_condition: report.jacobian_condition,
        warnings,
    })
}

/// `POST /v1/dynamics`: the kinematics plus driving forces, power and no-load energy.
pub fn dynamics(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<DynamicsResponse, RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let shape = Shape::new(request.output.as_ref(), DYNAMICS_FIELDS)?;
    let mut series = run_dynamics(&input, None, &shape.series())?;
    series.kinematics.summary.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(DynamicsResponse::new(series, &shape))
}

/// `POST /v1/cycle` (and `crusher-cycle run`): everything about one cycle
/// (`engine::run_cycle`). With a `crushing` section: the size reduction, and with
/// `crushing.chamber` the zones from the geometry, the crushing wrench and the loaded and no-load
/// forces; errors inside the section name `crushing.<field>`.
pub fn cycle(
    request: &CycleRequest,
    ignored_fields: &IgnoredFields,
    limits: &Limits,
) -> Result<CycleResponse, RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let shape = Shape::new(request.output.as_ref(), CYCLE_FIELDS)?;
    let crushing = request.crushing.as_ref().map(|c| c.to_model().map_err(|e| e.at("crushing"))).transpose()?;
    let mut report = run_cycle(&input, crushing.as_ref(), &shape.series())?;
    report.forces.kinematics.summary.warnings.extend(Warning::unknown_fields(ignored_fields));
    let response = CycleResponse::from_report(report, &shape)?;
    check_finite("crushing results", &response.added_numbers(), &[])?;
    Ok(response)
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
/// `engine::size_reduction`). Validation errors name fields relative to the request.
pub fn size_reduction(request: &SizeReductionRequest) -> Result<SizeReductionResponse, RequestError> {
    let report = crate::engine::size_reduction(
        request.to_model()?,
        request.request_frequency()?,
        None,
        request.breakage.is_none(),
        request.throughput,
    )?;
    SizeReductionResponse::checked(&report)
}

/// Every number of the response finite (JSON never carries null), via `engine::check_finite`.
pub(super) fn check_size_reduction_finite(r: &SizeReductionResponse) -> Result<(), RequestError> {
    let scalars = [
        r.f80,
        r.f50,
        r.p80,
        r.p50,
        r.reduction_ratio,
        r.sigma.feed,
        r.sigma.product,
        r.mass_balance_error,
        r.energy.crushing_per_cycle,
    ];
    let optional: Vec<f64> = [r.power, r.specific_energy].into_iter().flatten().collect();
    check_finite("size-reduction summary", &scalars, &[])?;
    check_finite("crushing power", &optional, &[])?;
    check_finite("product distribution", &r.product.retained, &[])?;
    for z in &r.zones {
        check_finite("zone distribution", &z.retained, &[])?;
    }
    Ok(())
}
