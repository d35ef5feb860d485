//! The cycle and size-reduction use cases with their crushing section (MODEL.md §6–7): zones by
//! hand or from the chamber, the size reduction, the crushing load, the loaded and no-load
//! forces, the capacity and the energies. Plain model inputs in, typed reports out; the wire
//! layer only converts requests and formats the answers.

use super::{
    period, run_dynamics, run_loaded_dynamics, wrenches, ChamberPeriod, CycleInput, DynamicsSeries, EngineError,
    LoadError, SeriesSpec, Warning, WarningCode,
};
use crate::model::chamber::{Capacity, Chamber, CrushingLoad, PressureLaw};
use crate::model::comminution::breakage::DEFAULT_EPSILON_RANGE;
use crate::model::comminution::{
    Breakage, Distribution, Quantile, Selection, SizeClasses, SizeReduction, SizeReductionResult, Zone,
};
use crate::model::validation::ValidationError;

/// The crushing section of a cycle, validated. Field paths of its errors start with `crushing`.
#[derive(Debug, Clone)]
pub struct CrushingInput {
    pub classes: SizeClasses,
    pub feed: Distribution,
    pub zones: CrushingZones,
    pub selection: Selection,
    pub breakage: Breakage,
    /// `breakage` holds the default parameters, whose stated ε range applies (MODEL.md §6).
    pub default_breakage: bool,
    pub pressure: PressureLaw,
    /// Mass throughput (kg/s), > 0: gives the specific energies.
    pub throughput: Option<f64>,
}

/// Where the zones of a crushing section come from.
#[derive(Debug, Clone)]
pub enum CrushingZones {
    /// Given by hand (1 to 1000, feed end first).
    ByHand(Vec<Zone>),
    /// From the liner geometry and the mantle motion over one period (MODEL.md §7).
    Chamber(ChamberInput),
}

/// A crushing chamber and the settings of its zone stacking and capacity.
#[derive(Debug, Clone)]
pub struct ChamberInput {
    pub chamber: Chamber,
    /// Fall acceleration of the zone stacking (m/s²).
    pub gravity: f64,
    /// Heights of the reported gap profile.
    pub profile_levels: usize,
    /// Bulk density of the discharged material (kg/m³), for the capacity.
    pub bulk_density: f64,
}

/// A size reduction and what follows from it (MODEL.md §6–7), with its warnings.
#[derive(Debug, Clone)]
pub struct SizeReductionReport {
    pub model: SizeReduction,
    pub result: SizeReductionResult,
    /// Size through which 80 % (50 %) of the feed and of the product passes (m).
    pub f80: f64,
    pub f50: f64,
    pub p80: f64,
    pub p50: f64,
    /// P80 of every zone's output (m).
    pub zone_p80: Vec<f64>,
    /// Cycle frequency (Hz) the power uses, when known.
    pub cycle_frequency: Option<f64>,
    /// Crushing power E1·f (W), with a cycle frequency.
    pub power: Option<f64>,
    /// Specific crushing energy (kWh/t), with a cycle frequency and a throughput.
    pub specific_energy: Option<f64>,
    pub warnings: Vec<Warning>,
}

/// `SizeReduction` run and reported. `requested_frequency` is the request's own cycle frequency
/// (Hz); `cycle_frequency` (the trajectory's, in a cycle) takes precedence with a warning when
/// they differ. `default_breakage`: the breakage law is the defaults (their ε range applies).
pub fn size_reduction(
    model: SizeReduction,
    requested_frequency: Option<f64>,
    cycle_frequency: Option<f64>,
    default_breakage: bool,
    throughput: Option<f64>,
) -> Result<SizeReductionReport, ValidationError> {
    let result = model.run()?;
    let mut warnings = Vec::new();
    let frequency = match cycle_frequency {
        Some(f) if f.is_finite() && f > 0.0 => {
            if requested_frequency.is_some_and(|r| r != f) {
                warnings.push(Warning::remark(
                    WarningCode::CycleFrequencyOverridden,
                    format!("the cycle frequency {f} Hz of the trajectory replaces the request's"),
                ));
            }
            Some(f)
        }
        _ => requested_frequency,
    };
    let classes = &model.classes;
    let finest = classes.finest();
    let zone_p80 = (result.zones.iter().enumerate())
        .map(|(k, z)| quantile_size(z.product.quantile(classes, 0.8), &format!("zone {} P80", k + 1), finest, None))
        .collect();
    // MODEL.md §6: the default breakage law holds for ε ≈ 0.1–0.3; say where it extrapolates.
    // Parameters given in the request carry no range (the request states none).
    if default_breakage {
        let (lo, hi) = DEFAULT_EPSILON_RANGE;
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
    let w = Some(&mut warnings);
    let f80 = quantile_size(model.feed.quantile(classes, 0.8), "F80", finest, w);
    let f50 = quantile_size(model.feed.quantile(classes, 0.5), "F50", finest, Some(&mut warnings));
    let p80 = quantile_size(result.product.quantile(classes, 0.8), "P80", finest, Some(&mut warnings));
    let p50 = quantile_size(result.product.quantile(classes, 0.5), "P50", finest, Some(&mut warnings));
    // MODEL.md §7: power = E1 · f (W); specific energy (J/kg) / 3600 = kWh/t.
    let power = frequency.map(|f| result.energy_per_cycle * f);
    let specific_energy = power.zip(throughput).map(|(p, t)| p / t / 3600.0);
    Ok(SizeReductionReport {
        model,
        result,
        f80,
        f50,
        p80,
        p50,
        zone_p80,
        cycle_frequency: frequency,
        power,
        specific_energy,
        warnings,
    })
}

/// `Quantile` → size, recording a warning when it lies below the finest sieve.
fn quantile_size(q: Quantile, name: &str, finest: f64, warnings: Option<&mut Vec<Warning>>) -> f64 {
    if let Some(warnings) = warnings.filter(|_| q.in_pan) {
        warnings.push(Warning::remark(
            WarningCode::QuantileBelowFinestSieve,
            format!(
                "{name} = {:.4e} m is below the finest sieve {finest} m: interpolated towards x_min = x_N/2 (zero passing); add finer sieves",
                q.size
            ),
        ).about([name.to_string()]));
    }
    q.size
}

/// A geometry-derived chamber over the cycle: its zones, load and capacity.
#[derive(Debug, Clone)]
pub struct ChamberOutcome {
    pub input: ChamberInput,
    pub period: ChamberPeriod,
    pub load: CrushingLoad,
    pub capacity: Capacity,
}

/// The crushing section's results.
#[derive(Debug, Clone)]
pub struct CrushingReport {
    pub size_reduction: SizeReductionReport,
    /// With a chamber: its zones, crushing wrench and capacity.
    pub chamber: Option<ChamberOutcome>,
    /// E1 per cycle (J): the chamber's pressure integral, else the size reduction's.
    pub crushing_energy: f64,
    pub throughput: Option<f64>,
}

/// One cycle: the forces (loaded by the chamber's wrench when there is one), the no-load forces
/// beside loaded ones, and the crushing section's results.
#[derive(Debug, Clone)]
pub struct CycleReport {
    /// Period T = 2π/ω (s) of a periodic trajectory.
    pub period: Option<f64>,
    /// The forces reported as `force`: loaded with a chamber, else the no-load ones.
    pub forces: DynamicsSeries,
    /// The no-load forces of a loaded cycle.
    pub no_load: Option<DynamicsSeries>,
    pub crushing: Option<CrushingReport>,
}

/// The cycle use case: kinematics and forces over the grid (the series `spec` selects), and with
/// a crushing section the size reduction and, from a chamber, the crushing load on the forces.
pub fn run_cycle(
    input: &CycleInput,
    crushing: Option<&CrushingInput>,
    spec: &SeriesSpec,
) -> Result<CycleReport, EngineError> {
    let Some(crushing) = crushing else {
        return Ok(CycleReport {
            period: period(input),
            forces: run_dynamics(input, None, spec)?,
            no_load: None,
            crushing: None,
        });
    };
    let period = crushing_period(input)?;
    let frequency = Some(1.0 / period);
    let at_crushing = |e: ValidationError| e.at("crushing");
    let model = |zones| {
        let c = crushing;
        SizeReduction::new(c.classes.clone(), c.feed.clone(), zones, c.selection, c.breakage, c.pressure)
    };
    let run_size_reduction =
        |model| size_reduction(model, None, frequency, crushing.default_breakage, crushing.throughput);
    match &crushing.zones {
        CrushingZones::ByHand(zones) => {
            let size_reduction = model(zones.clone()).and_then(run_size_reduction).map_err(at_crushing)?;
            let forces = run_dynamics(input, None, spec)?;
            let crushing_energy = size_reduction.result.energy_per_cycle;
            Ok(CycleReport {
                period: Some(period),
                forces,
                no_load: None,
                crushing: Some(CrushingReport {
                    size_reduction,
                    chamber: None,
                    crushing_energy,
                    throughput: crushing.throughput,
                }),
            })
        }
        CrushingZones::Chamber(chamber_input) => {
            let at_chamber = |e: ValidationError| e.at("crushing.chamber");
            let chamber = &chamber_input.chamber;
            let law = &crushing.pressure;
            let GeometryZones { period: chamber_period, zones, mut remarks } =
                geometry_zones(input, chamber_input, period, law)?;
            let mut size_reduction =
                model(zones).and_then(run_size_reduction).map_err(|e| match e.field.starts_with("zones") {
                    true => geometry_zone_error(e),
                    false => e.at("crushing"),
                })?;
            size_reduction.warnings.append(&mut remarks);
            let spreads: Vec<f64> = size_reduction.result.zones.iter().map(|z| z.feed_spread).collect();
            let load = chamber_period.load(input, chamber, law, &spreads).map_err(|e| match e {
                LoadError::Chamber(v) => v.at("crushing.chamber"),
                LoadError::Grid(v) => v.at("time"),
            })?;
            let (forces, no_load) = run_loaded_dynamics(input, &wrenches(&load), spec)?;
            let capacity =
                Capacity::new(chamber, &chamber_period.cycle, period, chamber_input.bulk_density, load.energy)
                    .map_err(at_chamber)?;
            let crushing_energy = load.energy;
            Ok(CycleReport {
                period: Some(period),
                forces,
                no_load: Some(no_load),
                crushing: Some(CrushingReport {
                    size_reduction,
                    chamber: Some(ChamberOutcome {
                        input: chamber_input.clone(),
                        period: chamber_period,
                        load,
                        capacity,
                    }),
                    crushing_energy,
                    throughput: crushing.throughput,
                }),
            })
        }
    }
}

/// The period T (s) of a cycle with a crushing section: E1 is per cycle, so the trajectory must
/// be periodic (field `crushing`).
pub fn crushing_period(input: &CycleInput) -> Result<f64, ValidationError> {
    period(input).ok_or_else(|| {
        ValidationError::new(
            "crushing",
            "crushing energy is per cycle: the trajectory must be periodic (harmonic with ω > 0, gyration with ω ≠ 0, \
             or a periodic sample table)",
        )
    })
}

/// A chamber's size-reduction zones over one period of the trajectory (MODEL.md §7 → §6).
#[derive(Debug, Clone)]
pub struct GeometryZones {
    /// The chamber over the period: motion and chamber zones (for the load and the capacity).
    pub period: ChamberPeriod,
    /// The size-reduction zones, feed end first.
    pub zones: Vec<Zone>,
    /// `closed_gap_limited` remarks, one per zone concerned.
    pub remarks: Vec<Warning>,
}

impl GeometryZones {
    /// The cycle frequency 1/T (Hz) the zones' strokes are counted over.
    pub fn frequency(&self) -> f64 {
        1.0 / self.period.period
    }
}

/// The zones of `chamber` over one period `period` (s) of the input's trajectory, the beds
/// pressed by `law` (their ε_k are energy-equivalent under it): what `/v1/cycle` runs the size
/// reduction over. Field paths from the cycle request's root (`crushing.chamber…`).
pub fn geometry_zones(
    input: &CycleInput,
    chamber: &ChamberInput,
    period: f64,
    law: &PressureLaw,
) -> Result<GeometryZones, ValidationError> {
    let chamber_period =
        ChamberPeriod::new(input, &chamber.chamber, period, chamber.gravity, chamber.profile_levels, law)
            .map_err(|e| e.at("crushing.chamber"))?;
    let mut remarks = Vec::new();
    let zones = chamber_zones(&chamber_period, &mut remarks).map_err(geometry_zone_error)?;
    Ok(GeometryZones { period: chamber_period, zones, remarks })
}

/// An error of a geometry-derived zone (`zones[k].…`) names the chamber: there is no `zones`
/// field (`crushing.chamber`, the reason saying which zone).
pub fn geometry_zone_error(e: ValidationError) -> ValidationError {
    if e.is_cancelled() {
        return e;
    }
    ValidationError::new("crushing.chamber", format!("geometry-derived {}: {}", e.field, e.reason))
}

/// The zones of a chamber as size-reduction zones (MODEL.md §7 → §6): ε_k, the normal closed gap
/// at the compression height (the selection scale), b_k = open volume per area, A_k, the strokes
/// per period and the share of the stream. A closed gap above b_k (a nearly still gap) is
/// limited to b_k, with a warning. Field paths `zones[k].…`.
fn chamber_zones(period: &ChamberPeriod, warnings: &mut Vec<Warning>) -> Result<Vec<Zone>, ValidationError> {
    (period.cycle.zones.iter().enumerate())
        .map(|(k, z)| {
            let b = z.open_volume_per_area();
            if z.closed_gap > b {
                warnings.push(Warning::remark(
                    WarningCode::ClosedGapLimited,
                    format!(
                        "zone {}: the closed gap {:.4e} m exceeds the open bed volume per area {:.4e} m; the selection uses the latter",
                        k + 1,
                        z.closed_gap,
                        b
                    ),
                ).about([(k + 1).to_string()]));
            }
            // A zone that never closes has no strokes; it breaks nothing and takes no energy.
            let strokes = if z.strokes > 0.0 { z.strokes } else { 1.0 };
            Zone::new(z.epsilon, z.closed_gap.min(b), b, z.area)
                .and_then(|zone| zone.with_strokes_and_share(strokes, z.share))
                .map_err(|e| e.at(&format!("zones[{k}]")))
        })
        .collect()
}
