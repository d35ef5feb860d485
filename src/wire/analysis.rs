//! Request → engine → response, synchronously. The HTTP handlers run these on a blocking
//! thread; the CLI calls them directly, so both paths give byte-identical JSON.

use super::output::{Shape, CYCLE_FIELDS, DYNAMICS_FIELDS, KINEMATICS_FIELDS};
use super::problem::RequestError;
use super::{
    chamber_zones, ChamberReportDto, CycleRequest, CycleResponse, DynamicsResponse, FitRequest, FitResponse,
    ForwardKinematicsRequest, ForwardKinematicsResponse, KinematicsResponse, LegLengthsDto, PoseSeriesDto,
    SizeReductionRequest, SizeReductionResponse, WorkspaceResponse,
};
use crate::config::Limits;
use crate::engine::{
    check_finite, run_dynamics, run_kinematics, run_loaded_dynamics, wrenches, ChamberPeriod, LoadError, SeriesSpec,
};
use crate::engine::{Warning, WarningCode};
use crate::model::chamber::Capacity;
use crate::model::forward_kinematics::forward_kinematics_series;
use crate::model::math::Vec3;
use crate::model::trajectory::{fit_harmonic, OmegaChoice};
use crate::model::validation::{finite_slice, ValidationError};

/// `POST /v1/kinematics`.
pub fn kinematics(
    request: &CycleRequest,
    ignored_fields: &[String],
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
    ignored_fields: &[String],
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
    ignored_fields: &[String],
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
    ignored_fields: &[String],
    limits: &Limits,
) -> Result<ForwardKinematicsResponse, RequestError> {
    let (design, rows, start, options) = request.to_model(limits.max_samples)?;
    let solutions = forward_kinematics_series(&design, &rows, start, &options).map_err(|(k, e)| {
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
    ignored_fields: &[String],
    limits: &Limits,
) -> Result<DynamicsResponse, RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let shape = Shape::new(request.output.as_ref(), DYNAMICS_FIELDS)?;
    let mut series = run_dynamics(&input, None, &shape.series())?;
    series.kinematics.summary.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(DynamicsResponse::new(series, &shape))
}

/// `POST /v1/cycle` (and `crusher-cycle run`): everything about one cycle. With a `crushing`
/// section: the size reduction, and with `crushing.chamber` the zones from the geometry, the
/// crushing wrench (engine/cycle.rs) and the loaded and no-load forces
/// (`engine::run_loaded_dynamics`); errors inside the section name
/// `crushing.<field>`.
pub fn cycle(
    request: &CycleRequest,
    ignored_fields: &[String],
    limits: &Limits,
) -> Result<CycleResponse, RequestError> {
    let input = request.to_model(limits.max_samples)?;
    let shape = Shape::new(request.output.as_ref(), CYCLE_FIELDS)?;
    let spec = shape.series();
    let period = crate::engine::period(&input);
    let Some(crushing) = &request.crushing else {
        let mut series = run_dynamics(&input, None, &spec)?;
        series.kinematics.summary.warnings.extend(Warning::unknown_fields(ignored_fields));
        return Ok(CycleResponse::new(series, None, period, &shape));
    };
    let Some(period) = period else {
        return Err(ValidationError::new(
            "crushing",
            "crushing energy is per cycle: the trajectory must be periodic (harmonic with ω > 0, gyration with ω ≠ 0, \
             or a periodic sample table)",
        )
        .into());
    };
    let frequency = 1.0 / period;
    let mut remarks = Vec::new();
    let response = match (&crushing.zones, &crushing.chamber) {
        (Some(_), Some(_)) => {
            return Err(ValidationError::new(
                "crushing",
                "give the zones by hand (`zones`) or a crushing chamber (`chamber`), not both",
            )
            .into())
        }
        (None, None) => {
            return Err(ValidationError::new(
                "crushing.zones",
                "give the zones (`zones`) or a crushing chamber (`chamber`)",
            )
            .into())
        }
        (Some(zones), None) => {
            let sr = size_reduction(&crushing.size_reduction_request(zones.clone()), Some(frequency))
                .map_err(|e| prefix(e, "crushing"))?;
            let mut response = CycleResponse::new(run_dynamics(&input, None, &spec)?, None, period.into(), &shape);
            response.set_crushing_energy(sr.energy.crushing_per_cycle, crushing.throughput);
            response.size_reduction = Some(sr);
            response
        }
        (None, Some(dto)) => {
            let at_chamber = |e: ValidationError| e.at("crushing.chamber");
            let chamber = dto.to_model().map_err(at_chamber)?;
            let law = crushing.pressure.to_model().map_err(|e| e.at("crushing.pressure"))?;
            let chamber_period = ChamberPeriod::new(&input, &chamber, period, dto.gravity, dto.profile_levels, &law)
                .map_err(at_chamber)?;
            let zones = chamber_zones(&chamber_period, &mut remarks);
            let mut sr =
                size_reduction(&crushing.size_reduction_request(zones), Some(frequency)).map_err(|e| match e {
                    // Errors of a geometry-derived zone name the chamber (there is no `zones` field).
                    RequestError::Invalid(v) if v.field.starts_with("zones") => RequestError::Invalid(
                        ValidationError::new("crushing.chamber", format!("geometry-derived {}: {}", v.field, v.reason)),
                    ),
                    other => prefix(other, "crushing"),
                })?;
            sr.warnings.append(&mut remarks);
            let spreads: Vec<f64> = sr.zones.iter().map(|z| z.feed_sigma).collect();
            let load = chamber_period.load(&input, &chamber, &law, &spreads).map_err(|e| match e {
                LoadError::Chamber(v) => v.at("crushing.chamber"),
                LoadError::Grid(v) => v.at("time"),
            })?;
            let (loaded, no_load) = run_loaded_dynamics(&input, &wrenches(&load), &spec)?;
            let capacity = Capacity::new(&chamber, &chamber_period.cycle, period, dto.bulk_density, load.energy)
                .map_err(at_chamber)?;
            let mut response = CycleResponse::new(loaded, Some(no_load), period.into(), &shape);
            response.set_crushing_energy(load.energy, crushing.throughput);
            if shape.wants("crushing_wrench") {
                response.set_wrench(&load, shape.every());
            }
            response.chamber =
                Some(ChamberReportDto::new(&chamber, &chamber_period, &load, &capacity, dto.bulk_density));
            response.size_reduction = Some(sr);
            response
        }
    };
    check_finite("crushing results", &response.added_numbers(), &[])?;
    let mut response = response;
    if let Some(summary) = response.summary.as_mut() {
        summary.kinematics.warnings.extend(Warning::unknown_fields(ignored_fields));
    }
    if !shape.wants("size_reduction") {
        response.size_reduction = None;
    }
    if !shape.wants("chamber") {
        response.chamber = None;
    }
    Ok(response)
}

/// Prefix the field of a validation error (other errors unchanged).
fn prefix(e: RequestError, parent: &str) -> RequestError {
    match e {
        RequestError::Invalid(v) => RequestError::Invalid(v.at(parent)),
        other => other,
    }
}

/// `POST /v1/calibrate` (and `crusher-cycle calibrate`): fit the crushing parameters to the
/// surveys (engine::calibration); unrecognised request fields become `unknown_field` warnings.
pub fn calibrate(
    request: &super::CalibrateRequest,
    ignored_fields: &[String],
) -> Result<crate::engine::calibration::CalibrationReport, RequestError> {
    let mut report = crate::engine::calibration::calibrate(&request.to_model()?)?;
    report.warnings.extend(Warning::unknown_fields(ignored_fields));
    Ok(report)
}

/// `POST /v1/size-reduction`, and the `crushing` section of a cycle: the feed through the zones
/// (MODEL.md §6–7). `cycle_frequency_hz` (Hz), when given (the cycle passes its trajectory's
/// ω/2π), takes precedence over the request's `cycle_frequency`/`omega` and gives the power.
/// Validation errors name fields relative to the `SizeReductionRequest`.
pub fn size_reduction(
    request: &SizeReductionRequest,
    cycle_frequency_hz: Option<f64>,
) -> Result<SizeReductionResponse, RequestError> {
    use super::{quantile_size, CrushingEnergyDto, SizeDistributionDto, SpreadDto, ZoneOutcomeDto};
    let model = request.to_model()?;
    let result = model.run()?;
    let classes = &model.classes;
    let finest = classes.finest();
    let mut warnings = Vec::new();
    let requested = request.request_frequency()?;
    let frequency = match cycle_frequency_hz {
        Some(f) if f.is_finite() && f > 0.0 => {
            if requested.is_some_and(|r| r != f) {
                warnings.push(Warning::remark(
                    WarningCode::CycleFrequencyOverridden,
                    format!("the cycle frequency {f} Hz of the trajectory replaces the request's"),
                ));
            }
            Some(f)
        }
        _ => requested,
    };
    let mut zones = Vec::with_capacity(result.zones.len());
    for (k, z) in result.zones.iter().enumerate() {
        let dist = SizeDistributionDto::from(&z.product);
        let p80 =
            quantile_size(z.product.quantile(classes, 0.8), &format!("zone {} P80", k + 1), finest, &mut Vec::new());
        zones.push(ZoneOutcomeDto {
            retained: dist.retained,
            passing: dist.passing,
            energy: z.energy,
            feed_sigma: z.feed_spread,
            p80,
        });
    }
    // MODEL.md §6: the default breakage law holds for ε ≈ 0.1–0.3; say where it extrapolates.
    // Parameters given in the request carry no range (the request states none).
    if request.breakage.is_none() {
        let (lo, hi) = crate::model::comminution::breakage::DEFAULT_EPSILON_RANGE;
        let outside: Vec<String> = (model.zones.iter().enumerate())
            .filter(|(_, z)| z.compression_ratio > 0.0 && !(lo..=hi).contains(&z.compression_ratio))
            .map(|(k, _)| (k + 1).to_string())
            .collect();
        if !outside.is_empty() {
            warnings.push(
                Warning::remark(
                    WarningCode::OutsideCalibratedRange,
                    format!(
                        "the default breakage parameters hold for ε in [{lo}, {hi}]; {} zone(s) (numbers in `items`) \
                         run outside it, so their breakage is an extrapolation: calibrate `breakage` for this chamber",
                        outside.len()
                    ),
                )
                .about(outside),
            );
        }
    }
    let f80 = quantile_size(model.feed.quantile(classes, 0.8), "F80", finest, &mut warnings);
    let f50 = quantile_size(model.feed.quantile(classes, 0.5), "F50", finest, &mut warnings);
    let p80 = quantile_size(result.product.quantile(classes, 0.8), "P80", finest, &mut warnings);
    let p50 = quantile_size(result.product.quantile(classes, 0.5), "P50", finest, &mut warnings);
    let energy = result.energy_per_cycle;
    // MODEL.md §7: power = E1 · f (W); specific energy (J/kg) / 3600 = kWh/t.
    let power = frequency.map(|f| energy * f);
    let specific_energy = power.zip(request.throughput).map(|(p, t)| p / t / 3600.0);
    let response = SizeReductionResponse {
        sieves: classes.sieves().to_vec(),
        top_size: classes.top(),
        class_sizes: classes.representative_sizes().iter().copied().collect(),
        feed: SizeDistributionDto::from(&model.feed),
        product: SizeDistributionDto::from(&result.product),
        zones,
        f80,
        f50,
        p80,
        p50,
        reduction_ratio: f80 / p80,
        sigma: SpreadDto { feed: model.feed.spread(classes), product: result.product.spread(classes) },
        mass_balance_error: result.mass_balance_error,
        energy: CrushingEnergyDto {
            crushing_per_cycle: energy,
            per_zone: result.zones.iter().map(|z| z.energy).collect(),
        },
        cycle_frequency: frequency,
        power,
        specific_energy,
        warnings,
    };
    check_size_reduction_finite(&response)?;
    Ok(response)
}

/// Every number of the response finite (JSON never carries null), via `engine::check_finite`.
fn check_size_reduction_finite(r: &SizeReductionResponse) -> Result<(), RequestError> {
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
