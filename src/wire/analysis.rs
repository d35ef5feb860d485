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
use crate::engine::{check_finite, run_cycle, run_dynamics, run_kinematics, SeriesSpec};
use crate::engine::{IgnoredFields, Warning, WarningCode};
use crate::model::forward_kinematics::{forward_kinematics_series, FkError};
use crate::model::math::Vec3;
use crate::model::trajectory::{fit_harmonic, OmegaChoice};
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
    let fit = fit_harmonic(&t, &pose, request.order, choice).map_err(|e| {
        if e.field.starts_with('t') {
            e.at("samples")
        } else {
            e
        }
    })?;
    let mut response = FitResponse::new(fit, t.len(), relative);
    for (name, column) in [("residual_rms", &response.residual_rms), ("r_squared", &response.r_squared)] {
        check_finite(name, column, &[])?;
    }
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
    let solutions = forward_kinematics_series(&design, &rows, start, &options).map_err(|(k, e)| {
        if e == FkError::Cancelled {
            return RequestError::Unanalysable(crate::engine::EngineError::Cancelled { t: None });
        }
        let field = match request.lengths {
            LegLengthsDto::One(_) => "lengths".to_string(),
            LegLengthsDto::Series(_) => format!("lengths[{k}]"),
        };
        RequestError::Invalid(ValidationError::new(field, e.to_string()))
    })?;
    let times: Vec<f64> = match &request.t {
        Some(t) => t.clone(),
        None => (0..rows.len()).map(|k| k as f64).collect(),
    };
    let column = |j: usize| solutions.iter().map(|s| s.pose[j]).collect::<Vec<f64>>();
    let pose =
        PoseSeriesDto { x: column(0), y: column(1), z: column(2), alpha: column(3), beta: column(4), gamma: column(5) };
    for (name, c) in [
        ("pose.x", &pose.x),
        ("pose.y", &pose.y),
        ("pose.z", &pose.z),
        ("pose.alpha", &pose.alpha),
        ("pose.beta", &pose.beta),
        ("pose.gamma", &pose.gamma),
    ] {
        check_finite(name, c, &times)?;
    }
    let mut warnings =
        stroke_warnings(&rows, design.actuator.stroke_min, design.actuator.stroke_max, request.t.as_deref());
    warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(ForwardKinematicsResponse {
        t: request.t.clone(),
        pose,
        iterations: solutions.iter().map(|s| s.iterations).collect(),
        residual: solutions.iter().map(|s| s.residual).collect(),
        jacobian_condition: solutions.iter().map(|s| s.condition).collect(),
        warnings,
    })
}

/// Measured lengths outside the stroke: one warning per leg and side, with the sample count.
fn stroke_warnings(rows: &[[f64; 6]], min: f64, max: f64, t: Option<&[f64]>) -> Vec<Warning> {
    let mut out = Vec::new();
    let when = |k: usize| t.and_then(|t| t.get(k).copied());
    for leg in 0..6 {
        for (code, outside, bound) in
            [(WarningCode::StrokeBelowMin, true, min), (WarningCode::StrokeAboveMax, false, max)]
        {
            let hits: Vec<usize> = (0..rows.len())
                .filter(|&k| if outside { rows[k][leg] < bound } else { rows[k][leg] > bound })
                .collect();
            if let (Some(&first), Some(&last)) = (hits.first(), hits.last()) {
                out.push(Warning {
                    code,
                    message: format!(
                        "measured length of leg {} is outside the stroke [{min}, {max}] m at {} samples (first sample {first})",
                        leg + 1,
                        hits.len()
                    ),
                    leg: Some(leg + 1),
                    count: hits.len(),
                    first_time: when(first),
                    last_time: when(last),
                    items: Vec::new(),
                });
            }
        }
    }
    out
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
