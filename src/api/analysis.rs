//! Request → engine → response, synchronously. The HTTP handlers run these on a blocking
//! thread; the CLI calls them directly, so both paths give byte-identical JSON.

use super::dto::{CycleRequest, KinematicsResponse, SizeReductionRequest, SizeReductionResponse, WarningDto};
use super::error::ApiError;
use crate::config::Limits;
use crate::engine::{check_finite, run_kinematics};

/// `POST /v1/kinematics`.
pub fn kinematics(request: &CycleRequest, ignored_fields: &[String], limits: &Limits) -> Result<KinematicsResponse, ApiError> {
    let input = request.to_model(limits.max_samples)?;
    let mut response = KinematicsResponse::from(run_kinematics(&input)?);
    response.summary.warnings.extend(ignored_field_warnings(ignored_fields));
    Ok(response)
}

/// One `unknown_field` warning per request field that was not recognised (likely a typo).
pub fn ignored_field_warnings(ignored_fields: &[String]) -> impl Iterator<Item = WarningDto> + '_ {
    ignored_fields.iter().map(|path| WarningDto {
        code: "unknown_field".to_string(),
        message: format!("request field `{path}` is not recognised and was ignored"),
        leg: None,
        count: 0,
        first_time: None,
        last_time: None,
    })
}

/// `POST /v1/size-reduction`, and the `crushing` section of a cycle: the feed through the zones
/// (MODEL.md §6–7). `cycle_frequency_hz` (Hz), when given (the cycle passes its trajectory's
/// ω/2π), takes precedence over the request's `cycle_frequency`/`omega` and gives the power.
/// Validation errors name fields relative to the `SizeReductionRequest`.
pub fn size_reduction(request: &SizeReductionRequest, cycle_frequency_hz: Option<f64>) -> Result<SizeReductionResponse, ApiError> {
    use super::dto::{quantile_size, remark, CrushingEnergyDto, SizeDistributionDto, SpreadDto, ZoneOutcomeDto};
    let model = request.to_model()?;
    let result = model.run()?;
    let classes = &model.classes;
    let finest = classes.finest();
    let mut warnings = Vec::new();
    let requested = request.request_frequency()?;
    let frequency = match cycle_frequency_hz {
        Some(f) if f.is_finite() && f > 0.0 => {
            if requested.is_some_and(|r| r != f) {
                warnings.push(remark(
                    "cycle_frequency_overridden",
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
        let p80 = quantile_size(z.product.quantile(classes, 0.8), &format!("zone {} P80", k + 1), finest, &mut Vec::new());
        zones.push(ZoneOutcomeDto { retained: dist.retained, passing: dist.passing, energy: z.energy, feed_sigma: z.feed_spread, p80 });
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
        energy: CrushingEnergyDto { crushing_per_cycle: energy, per_zone: result.zones.iter().map(|z| z.energy).collect() },
        cycle_frequency: frequency,
        power,
        specific_energy,
        warnings,
    };
    check_size_reduction_finite(&response)?;
    Ok(response)
}

/// Every number of the response finite (JSON never carries null), via `engine::check_finite`.
fn check_size_reduction_finite(r: &SizeReductionResponse) -> Result<(), ApiError> {
    let scalars = [r.f80, r.f50, r.p80, r.p50, r.reduction_ratio, r.sigma.feed, r.sigma.product, r.mass_balance_error, r.energy.crushing_per_cycle];
    let optional: Vec<f64> = [r.power, r.specific_energy].into_iter().flatten().collect();
    check_finite("size-reduction summary", &scalars, &[])?;
    check_finite("crushing power", &optional, &[])?;
    check_finite("product distribution", &r.product.retained, &[])?;
    for z in &r.zones {
        check_finite("zone distribution", &z.retained, &[])?;
    }
    Ok(())
}
