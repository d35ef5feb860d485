//! The cycle and size-reduction use cases with their crushing section (MODEL.md §6–7): zones by
//! hand or from the chamber, the size reduction, the crushing load, the loaded and no-load
//! forces, the capacity and the energies. Plain model inputs in, typed reports out; the wire
//! layer only converts requests and formats the answers.

use serde::Serialize;
use utoipa::ToSchema;

use super::chamber_report::ChamberReport;
use super::fields::Field;
use super::size_reduction::{size_reduction, SizeReductionReport};
use super::{
    check_finite, geometry_zone_error, geometry_zones_fed, half_sector_wrenches, period, quarter_sector_wrenches,
    run_dynamics, run_loaded_dynamics_with_reference, wrenches, CycleEnergy, CycleInput, DynamicsSeries,
    DynamicsSummary, EngineError, ForceColumns, GeometryZones, LegDynamics, LoadError, NoLoadEnergy, OutputSpec,
    ThroughputBasis, Warning, WarningCode,
};
use crate::model::chamber::{Chamber, CrushingLoad, PressureLaw};
use crate::model::comminution::zones::pressed_bed_share;
use crate::model::comminution::{Breakage, Distribution, Selection, SizeClasses, SizeReduction, Zone};
use crate::model::validation::{FieldPath, ValidationError};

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
    /// Bulk density of the compressed beds (kg/m³), > 0: the mass per stroke of the t10 law.
    pub bulk_density: f64,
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

/// One leg's columns: the kinematics plus the actuator force and power. With a `crushing`
/// section `force` and `power` are the loaded ones (crushing wrench applied) and the no-load
/// ones follow as `force_no_load`, `power_no_load`; without it they are the no-load ones.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CycleLeg {
    #[serde(flatten)]
    pub forces: LegDynamics,
    /// Actuator force without the crushing load (N); present with a `crushing` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub force_no_load: Option<Vec<f64>>,
    /// Actuator power without the crushing load (W); present with a `crushing` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub power_no_load: Option<Vec<f64>>,
}

/// The crushing wrench on the mantle per sample: the force of the bed on the mantle and its
/// moment about O1, base frame (the external wrench of MODEL.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct WrenchSeries {
    /// Force x (N).
    pub fx: Vec<f64>,
    /// Force y (N).
    pub fy: Vec<f64>,
    /// Force z (N).
    pub fz: Vec<f64>,
    /// Moment about O1, x (N·m).
    pub nx: Vec<f64>,
    /// Moment about O1, y (N·m).
    pub ny: Vec<f64>,
    /// Moment about O1, z (N·m).
    pub nz: Vec<f64>,
}

impl WrenchSeries {
    /// The wrench of `load`, every `every`-th sample.
    fn new(load: &CrushingLoad, every: usize) -> Self {
        let c = |f: &dyn Fn(usize) -> f64| (0..load.force.len()).step_by(every.max(1)).map(f).collect::<Vec<f64>>();
        Self {
            fx: c(&|k| load.force[k].x),
            fy: c(&|k| load.force[k].y),
            fz: c(&|k| load.force[k].z),
            nx: c(&|k| load.moment[k].x),
            ny: c(&|k| load.moment[k].y),
            nz: c(&|k| load.moment[k].z),
        }
    }
}

/// Everything about one cycle (the answer of `/v1/cycle`, the dashboard endpoint): what
/// `/v1/dynamics` returns, with the forces loaded by the crushing section when one is given,
/// plus the size reduction, the chamber and the energy per cycle. Every array has one value per
/// returned sample of `t`; a field is absent when `output.fields` leaves it out.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = CycleResponse)]
pub struct CycleReport {
    #[serde(flatten)]
    pub columns: ForceColumns<CycleLeg>,
    /// Total actuator power without the crushing load (W); present with a `crushing` section.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub power_no_load: Vec<f64>,
    /// Crushing wrench per sample; present with a `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_wrench: Option<WrenchSeries>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub energy: Option<CycleEnergy>,
    /// Extremes and warnings of the (loaded, with a crushing section) forces.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub summary: Option<DynamicsSummary>,
    /// The size reduction of the `crushing` section (zones by hand or from the chamber).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub size_reduction: Option<SizeReductionReport>,
    /// The chamber report of `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub chamber: Option<ChamberReport>,
    /// Warnings about the request itself (`unknown_field`: a field the service does not read),
    /// whatever `output.fields` asks; absent when there are none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<Warning>,
}

/// How well the chamber's sectors resolve the crushing load (MODEL.md §7 "Azimuth quadrature"):
/// the same cycle with the load at half and at a quarter of the sectors, and from the three
/// resolutions the estimate of the second-order azimuth error of `summary.force_peak_abs`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct LoadResolution {
    /// `summary.force_peak_abs` with the load on every other sector node, i.e. at half the
    /// sectors (N).
    pub force_peak_abs_half_sectors: f64,
    /// `summary.force_peak_abs` with the load on every fourth sector node, a quarter of the
    /// sectors (N).
    pub force_peak_abs_quarter_sectors: f64,
    /// Estimated azimuth error of `summary.force_peak_abs` (N): `max(|P(h) − P(2h)|,
    /// |P(2h) − P(4h)|) / 3`, the Richardson estimate (second order) of whichever pair of
    /// resolutions differs more. The finer difference alone vanishes by accident where the
    /// peak's error changes sign with the sectors; the coarser one bounds the error at 2h, and
    /// the error at h does not exceed it (MODEL.md §7 "Error estimate").
    pub force_peak_error: f64,
    /// `force_peak_error / force_peak_abs` (dimensionless); above [`MAX_PEAK_ERROR`] (0.01) the
    /// answer warns `load_under_resolved`.
    pub force_peak_relative_error: f64,
}

/// Largest estimated relative azimuth error of the peak force without a `load_under_resolved`
/// warning (dimensionless).
pub const MAX_PEAK_ERROR: f64 = 0.01;

impl LoadResolution {
    /// From the peak at the chamber's sectors, at half and at a quarter of them (N).
    pub fn new(peak: f64, half_sectors: f64, quarter_sectors: f64) -> Self {
        // Second order: e(h) ≈ C h², so e(h) ≈ (P(h) − P(2h)) / (2² − 1). Where the peak's
        // error changes sign with the sectors (a closing front crossing a node) that difference
        // can vanish while e(h) does not; e(2h) ≈ (P(2h) − P(4h)) / 3 bounds it then
        // (MODEL.md §7 "Error estimate": the steeper chamber at 36 sectors).
        let fine = (peak - half_sectors).abs() / 3.0;
        let coarse = (half_sectors - quarter_sectors).abs() / 3.0;
        let error = fine.max(coarse);
        let relative = if peak > 0.0 { error / peak } else { 0.0 };
        Self {
            force_peak_abs_half_sectors: half_sectors,
            force_peak_abs_quarter_sectors: quarter_sectors,
            force_peak_error: error,
            force_peak_relative_error: relative,
        }
    }

    /// The `load_under_resolved` warning when the estimate exceeds [`MAX_PEAK_ERROR`].
    fn warning(&self, sectors: usize) -> Option<Warning> {
        (self.force_peak_relative_error > MAX_PEAK_ERROR).then(|| {
            Warning::remark(
                WarningCode::LoadUnderResolved,
                format!(
                    "the peak actuator force has an estimated azimuth error of {:.3e} N ({:.2} %) at {sectors} sectors \
                     (the same cycle at half and a quarter of the sectors peaks at {:.6e} and {:.6e} N): raise \
                     crushing.chamber.sectors",
                    self.force_peak_error,
                    100.0 * self.force_peak_relative_error,
                    self.force_peak_abs_half_sectors,
                    self.force_peak_abs_quarter_sectors
                ),
            )
        })
    }
}

impl CycleReport {
    /// The forces reported as `force` (loaded when `no_load` is given) and, beside loaded ones,
    /// the no-load run; `period` is T (s) when periodic. Both runs kept what the spec returns.
    fn new(main: DynamicsSeries, no_load: Option<DynamicsSeries>, period: Option<f64>) -> Self {
        let DynamicsSeries { columns, energy, summary, warnings } = main;
        let (legs_no_load, power_no_load, loaded_energy, no_load_energy) = match no_load {
            // The no-load fields report the no-load run; the loaded ones the main run.
            Some(n) => (Some(n.columns.legs), n.columns.power, energy, n.energy),
            None => (None, Vec::new(), None, energy),
        };
        let no_load_energy = no_load_energy.map(NoLoadEnergy::from);
        let mut extra = legs_no_load.map(Vec::into_iter);
        let legs = (columns.legs.into_iter())
            .map(|l| {
                let (force_no_load, power_no_load) = match extra.as_mut().and_then(Iterator::next) {
                    Some(n) => (Some(n.force), Some(n.power)),
                    None => (None, None),
                };
                CycleLeg { forces: l, force_no_load, power_no_load }
            })
            .collect();
        let ForceColumns { t, pose, jacobian_condition, force_valid, power, .. } = columns;
        Self {
            columns: ForceColumns { t, pose, legs, jacobian_condition, force_valid, power },
            power_no_load,
            crushing_wrench: None,
            energy: no_load_energy.map(|e| CycleEnergy::new(e, loaded_energy, period)),
            summary,
            size_reduction: None,
            chamber: None,
            warnings,
        }
    }

    /// Every number of the crushing section (energy, wrench, chamber) finite, via [`check_finite`].
    fn check_finite(&self) -> Result<(), EngineError> {
        let mut numbers: Vec<f64> = self.energy.iter().flat_map(CycleEnergy::numbers).collect();
        if let Some(w) = &self.crushing_wrench {
            for c in [&w.fx, &w.fy, &w.fz, &w.nx, &w.ny, &w.nz] {
                numbers.extend_from_slice(c);
            }
        }
        if let Some(c) = &self.chamber {
            numbers.extend(c.numbers());
        }
        if let Some(r) = self.summary.as_ref().and_then(|s| s.load_resolution.as_ref()) {
            numbers.extend([
                r.force_peak_abs_half_sectors,
                r.force_peak_abs_quarter_sectors,
                r.force_peak_error,
                r.force_peak_relative_error,
            ]);
        }
        check_finite("crushing results", &numbers, &[])
    }
}

/// The cycle use case: kinematics and forces over the grid, and with a crushing section the size
/// reduction and, from a chamber, the crushing load on the forces; what `spec` selects is
/// returned.
pub fn run_cycle(
    input: &CycleInput,
    crushing: Option<&CrushingInput>,
    spec: &OutputSpec,
) -> Result<CycleReport, EngineError> {
    let Some(crushing) = crushing else {
        return Ok(CycleReport::new(run_dynamics(input, None, spec)?, None, period(input)));
    };
    let period = crushing_period(input)?;
    let frequency = Some(1.0 / period);
    // Errors of the zones name them (`at_zones`), the rest the crushing section.
    let run_size_reduction = |zones, at_zones: fn(ValidationError) -> ValidationError, throughput: Option<f64>| {
        let c = crushing;
        let invalid = |e: ValidationError| match e.field.is_under(&FieldPath::name("zones")) {
            true => at_zones(e),
            false => e.at("crushing"),
        };
        let model = SizeReduction::new(c.classes.clone(), c.feed.clone(), zones, c.selection, c.breakage, c.pressure)
            .and_then(|m| m.with_bulk_density(c.bulk_density))
            .map_err(invalid)?;
        size_reduction(model, None, frequency, c.default_breakage, throughput).map_err(|e| match e {
            EngineError::Invalid(v) => EngineError::Invalid(invalid(v)),
            other => other,
        })
    };
    let requested = crushing.throughput.map(|q| (q, ThroughputBasis::Request));
    match &crushing.zones {
        CrushingZones::ByHand(zones) => {
            // Hand zones have no capacity: only the request's throughput (MODEL.md §7).
            let size_reduction = run_size_reduction(zones.clone(), |e| e.at("crushing"), crushing.throughput)?;
            let report = CycleReport::new(run_dynamics(input, None, spec)?, None, Some(period));
            let e1 = size_reduction.energy.crushing_per_cycle;
            with_crushing(report, e1, size_reduction, requested, spec)
        }
        CrushingZones::Chamber(chamber_input) => {
            let chamber = &chamber_input.chamber;
            let law = &crushing.pressure;
            // One flow: the capacity, the fills and the events the size reduction applies.
            let GeometryZones { period: chamber_period, flow, zones, mut remarks } =
                geometry_zones_fed(input, chamber_input, period, law, crushing.throughput)?;
            // Without a throughput the capacity is the per-tonne basis; without a capacity (nothing
            // crushed) there is none.
            let throughput =
                requested.or((flow.mass_flow > 0.0).then_some((flow.mass_flow, ThroughputBasis::Capacity)));
            let mut size_reduction = run_size_reduction(zones, geometry_zone_error, throughput.map(|(q, _)| q))?;
            size_reduction.warnings.append(&mut remarks);
            let spreads: Vec<f64> = size_reduction.zones.iter().map(|z| z.feed_sigma).collect();
            let beds: Vec<f64> = flow.zones.iter().map(|z| pressed_bed_share(z.fill)).collect();
            let load = chamber_period.load_filled(input, chamber, law, &spreads, &beds).map_err(|e| match e {
                LoadError::Chamber(v) => v.at("crushing.chamber"),
                LoadError::Grid(v) => v.at("time"),
            })?;
            let (half, quarter) = (half_sector_wrenches(&load), quarter_sector_wrenches(&load));
            let (forces, no_load, [half_peak, quarter_peak]) =
                run_loaded_dynamics_with_reference(input, &wrenches(&load), [&half, &quarter], spec)?;
            let capacity = flow.with_energy(load.energy, period);
            let mut report = CycleReport::new(forces, Some(no_load), Some(period));
            report.crushing_wrench = spec.wants(Field::CrushingWrench).then(|| WrenchSeries::new(&load, spec.every));
            if let Some(summary) = report.summary.as_mut() {
                let resolution = LoadResolution::new(summary.force_peak_abs, half_peak, quarter_peak);
                summary.kinematics.warnings.extend(resolution.warning(chamber.sectors));
                summary.load_resolution = Some(resolution);
            }
            report.chamber = spec.wants(Field::Chamber).then(|| {
                ChamberReport::new(
                    chamber,
                    &chamber_period,
                    &load,
                    &capacity,
                    chamber_input.bulk_density,
                    crushing.throughput,
                )
            });
            with_crushing(report, load.energy, size_reduction, throughput, spec)
        }
    }
}

/// `report` with the crushing energy E1 per cycle (J), the size reduction and the throughput of
/// the per-tonne figures (kg/s and where it comes from), checked finite.
fn with_crushing(
    mut report: CycleReport,
    e1: f64,
    size_reduction: SizeReductionReport,
    throughput: Option<(f64, ThroughputBasis)>,
    spec: &OutputSpec,
) -> Result<CycleReport, EngineError> {
    report.energy = report.energy.map(|e| e.with_crushing(e1, throughput));
    report.size_reduction = spec.wants(Field::SizeReduction).then_some(size_reduction);
    report.check_finite()?;
    Ok(report)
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
