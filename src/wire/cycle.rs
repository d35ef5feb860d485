//! `POST /v1/cycle`: the optional `crushing` section of the cycle request (size reduction, and
//! the crushing chamber of MODEL.md §7) and the cycle response (kinematics, loaded and no-load
//! driving forces, energy, size reduction, chamber report).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::dynamics::{DynamicsSummaryDto, NoLoadEnergyDto};
use super::kinematics::{LegKinematicsDto, PoseSeriesDto};
use super::output::Shape;
use super::problem::RequestError;
use super::size_reduction::{laws_to_model, zones_to_model};
use super::size_reduction::{BreakageDto, FeedDto, PressureDto, SelectionDto, SizeReductionResponse, ZoneDto};
use crate::engine::{
    ChamberInput, ChamberPeriod, CrushingInput, CrushingZones, CycleReport, DynamicsSeries, KinematicsSeries,
};
use crate::engine::{Warning, WarningCode};
use crate::model::chamber::gap::{DEFAULT_BANDS_PER_ZONE, DEFAULT_PROFILE_LEVELS, DEFAULT_SECTORS};
use crate::model::chamber::{
    Capacity, Chamber, ChamberWarning, CrushingLoad, LinerProfile, DEFAULT_BULK_DENSITY, STANDARD_GRAVITY,
};
use crate::model::validation::{positive, ValidationError};

// ---------------------------------------------------------------- request

/// Crushing in the cycle: the fields of a `SizeReductionRequest` (its cycle frequency is the
/// trajectory's ω/2π) with the zones given by hand (`zones`) or derived from the liner
/// geometry and the mantle motion (`chamber`) — exactly one of the two. The trajectory must be
/// periodic (harmonic with ω > 0, gyration, periodic table): E1 is per cycle.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Crushing)]
pub struct CrushingDto {
    pub feed: FeedDto,
    /// Crushing zones by hand, feed end first, 1 to 1000. Give `zones` or `chamber`, not both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zones: Option<Vec<ZoneDto>>,
    #[serde(default)]
    pub selection: SelectionDto,
    /// Breakage law (seed eq. 49); absent: the defaults, fitted for ε in [0.1, 0.3] (warning `outside_calibrated_range` beyond).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakage: Option<BreakageDto>,
    #[serde(default)]
    pub pressure: PressureDto,
    /// Mass throughput (kg/s), > 0; gives the specific crushing energy (kWh/t).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throughput: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chamber: Option<ChamberDto>,
}

/// The crushing chamber (MODEL.md §7): two axisymmetric liners. The zones follow from the
/// mantle motion over one period (free-fall stacking from the feed level), the bed pressure
/// loads the mantle (the crushing wrench) and its work per cycle is E1.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Chamber)]
pub struct ChamberDto {
    /// Concave liner in the base frame: [z, r] points (m, m), z strictly increasing, r > 0, 2 to 1024 points.
    pub concave: Vec<[f64; 2]>,
    /// Mantle liner in the mantle frame (origin O1): [ζ, r] points (m, m), ζ strictly increasing, r > 0, 2 to 1024 points.
    pub mantle: Vec<[f64; 2]>,
    /// Height of the feed (top of the first zone) in the base frame (m); inside the liners.
    pub feed_level: f64,
    /// Equal azimuth sectors (1 to 720, default 36 = 10° each), each evaluated at its middle.
    #[serde(default = "default_sectors")]
    pub sectors: usize,
    /// Height bands per zone of the load quadrature (midpoint rule), 1 to 64, default 8.
    #[serde(default = "default_bands")]
    pub bands_per_zone: usize,
    /// Bulk density of the material in the chamber (kg/m³), > 0, default 1600; used by the capacity estimate.
    #[serde(default = "default_bulk_density")]
    pub bulk_density: f64,
    /// Fall acceleration of the free-fall zone stacking (m/s²), > 0, default 9.80665 (independent of the request's `gravity` vector).
    #[serde(default = "default_fall")]
    pub gravity: f64,
    /// Heights of the reported gap profile, from the discharge to the feed level (2 to 501, default 21).
    #[serde(default = "default_levels")]
    pub profile_levels: usize,
}

fn default_sectors() -> usize {
    DEFAULT_SECTORS
}
fn default_bands() -> usize {
    DEFAULT_BANDS_PER_ZONE
}
fn default_bulk_density() -> f64 {
    DEFAULT_BULK_DENSITY
}
fn default_fall() -> f64 {
    STANDARD_GRAVITY
}
fn default_levels() -> usize {
    DEFAULT_PROFILE_LEVELS
}

impl ChamberDto {
    /// Field paths relative to the chamber (`concave[1].z`, `feed_level`, `sectors`, …).
    pub fn to_model(&self) -> Result<Chamber, ValidationError> {
        let points = |p: &[[f64; 2]]| p.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>();
        let concave = LinerProfile::new(&points(&self.concave)).map_err(|e| e.at("concave"))?;
        let mantle = LinerProfile::new(&points(&self.mantle)).map_err(|e| e.at("mantle"))?;
        crate::model::validation::positive("bulk_density", self.bulk_density)?;
        Chamber::new(concave, mantle, self.feed_level, self.sectors, self.bands_per_zone)
    }

    /// The chamber with the settings of its zone stacking and capacity; field paths as [`Self::to_model`].
    pub fn to_input(&self) -> Result<ChamberInput, ValidationError> {
        Ok(ChamberInput {
            chamber: self.to_model()?,
            gravity: self.gravity,
            profile_levels: self.profile_levels,
            bulk_density: self.bulk_density,
        })
    }
}

impl CrushingDto {
    /// Validate and convert to the engine's crushing input; field paths relative to this
    /// section (the cycle prefixes them with `crushing`).
    pub fn to_model(&self) -> Result<CrushingInput, ValidationError> {
        let zones = match (&self.zones, &self.chamber) {
            (Some(_), Some(_)) => {
                return Err(ValidationError::new(
                    "",
                    "give the zones by hand (`zones`) or a crushing chamber (`chamber`), not both",
                ))
            }
            (None, None) => {
                return Err(ValidationError::new("zones", "give the zones (`zones`) or a crushing chamber (`chamber`)"))
            }
            (Some(zones), None) => CrushingZones::ByHand(zones_to_model(zones)?),
            (None, Some(chamber)) => CrushingZones::Chamber(chamber.to_input().map_err(|e| e.at("chamber"))?),
        };
        let (classes, feed) = self.feed.to_model().map_err(|e| e.at("feed"))?;
        let (selection, breakage, pressure) = laws_to_model(&self.selection, self.breakage.as_ref(), &self.pressure)?;
        if let Some(t) = self.throughput {
            positive("throughput", t)?;
        }
        Ok(CrushingInput {
            classes,
            feed,
            zones,
            selection,
            breakage,
            default_breakage: self.breakage.is_none(),
            pressure,
            throughput: self.throughput,
        })
    }
}

// ---------------------------------------------------------------- response

/// One leg's columns: the kinematics plus the actuator force and power. With a `crushing`
/// section `force` and `power` are the loaded ones (crushing wrench applied) and the no-load
/// ones follow as `force_no_load`, `power_no_load`; without it they are the no-load ones.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = CycleLeg)]
pub struct CycleLegDto {
    #[serde(flatten)]
    pub kinematics: LegKinematicsDto,
    /// Actuator force f_i (N), positive = pushing; loaded when crushing is given; 0 where `force_valid` is false.
    pub force: Vec<f64>,
    /// Actuator power P_i = f_i l̇_i (W), positive = the actuator delivers work; loaded when crushing is given.
    pub power: Vec<f64>,
    /// Actuator force without the crushing load (N); present with a `crushing` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force_no_load: Option<Vec<f64>>,
    /// Actuator power without the crushing load (W); present with a `crushing` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub power_no_load: Option<Vec<f64>>,
}

/// The crushing wrench on the mantle per sample: the force of the bed on the mantle and its
/// moment about O1, base frame (the external wrench of MODEL.md §4).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = WrenchSeries)]
pub struct WrenchSeriesDto {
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

/// The time series of a cycle; every array has one value per returned sample of `t`. A field is
/// absent when `output.fields` leaves it out.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = CycleSeries)]
pub struct CycleSeriesDto {
    /// Sample times (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub t: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub pose: Option<PoseSeriesDto>,
    /// Six legs, leg 1 first.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub legs: Option<Vec<CycleLegDto>>,
    /// Condition number of the twist Jacobian J_x per sample (dimensionless; clamped at 1/ε ≈ 4.5e15 when singular).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub jacobian_condition: Option<Vec<f64>>,
    /// True where forces were computed; false where cond(J_x) exceeds `max_jacobian_condition`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub force_valid: Option<Vec<bool>>,
    /// Total actuator power P = Σ P_i (W); loaded when crushing is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub power: Option<Vec<f64>>,
    /// Total actuator power without the crushing load (W); present with a `crushing` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub power_no_load: Option<Vec<f64>>,
    /// Crushing wrench per sample; present with a `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_wrench: Option<WrenchSeriesDto>,
}

/// Energy of a cycle (MODEL.md §5, §7; seed eq. 53 E = E1 + E0). The `no_load_*` fields are
/// integrals over the analysed interval of the no-load forces; `no_load_per_cycle`, `crushing`
/// and `total` are per cycle (one period T = 2π/ω).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = CycleEnergy)]
pub struct CycleEnergyDto {
    #[serde(flatten)]
    pub no_load: NoLoadEnergyDto,
    /// Period T = 2π/ω of the trajectory (s); absent when it is not periodic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// E0 per cycle (J): `no_load × period / integrated_time`; absent when the trajectory is not periodic or nothing was integrated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_load_per_cycle: Option<f64>,
    /// Crushing energy E1 per cycle (J): from the chamber's pressure integral with a `crushing.chamber`, else `size_reduction.energy.crushing_per_cycle`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub crushing: Option<f64>,
    /// Total energy per cycle (J): what the actuators draw, per `total_basis`. With a `crushing.chamber`
    /// (`loaded_actuators`): ∫ Σ (P_i⁺ − η P_i⁻) dt per cycle with the loaded forces (MODEL.md §5), which
    /// exceeds E1 + E0 when η < 1; with zones by hand there are no loaded forces (`crushing_plus_no_load`): E1 + E0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub total: Option<f64>,
    /// What `total` holds: `loaded_actuators` or `crushing_plus_no_load`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub total_basis: Option<TotalBasis>,
    /// E1 + E0 per cycle (J) = `crushing + no_load_per_cycle`, the seed's decomposition (eq. 53).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub crushing_plus_no_load: Option<f64>,
    /// Loaded actuator energy per cycle (J): `loaded × period / integrated_time`; with a `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loaded_per_cycle: Option<f64>,
    /// Crushing power E1/T (W).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub crushing_power: Option<f64>,
    /// Total power `total`/T (W).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub total_power: Option<f64>,
    /// Specific crushing energy E1/T / `crushing.throughput` (kWh/t); with a throughput.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub specific_energy: Option<f64>,
    /// Net work of the actuators with the crushing load over the analysed interval, ∫ Σ P_i dt (J); with a crushing section.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loaded_net: Option<f64>,
    /// Loaded work of actuators that cannot regenerate, ∫ Σ max(P_i, 0) dt (J).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loaded_motoring: Option<f64>,
    /// Loaded work the actuators absorb, ∫ Σ max(−P_i, 0) dt (J).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loaded_braking: Option<f64>,
    /// Loaded energy ∫ Σ (P_i⁺ − η P_i⁻) dt over the analysed interval (J), η = `regeneration_efficiency`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loaded: Option<f64>,
}

/// What `energy.total` holds (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TotalBasis {
    /// ∫ Σ (P_i⁺ − η P_i⁻) dt per cycle with the loaded forces (a `crushing.chamber`).
    LoadedActuators,
    /// E1 + E0 (zones by hand: no loaded forces).
    CrushingPlusNoLoad,
}

/// Geometry-derived zones, columnar (one value per zone, feed end first); docs/MODEL.md §7 gives
/// the definitions: `energy = strokes · open_volume · ∫_0^epsilon p dε` at the zone's feed spread,
/// `open_volume = area · open_volume_per_area`.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = ChamberZones)]
pub struct ChamberZonesDto {
    /// Upper edge of the zone, base frame (m).
    pub top: Vec<f64>,
    /// Lower edge, the compression height (m); the last zone ends at the discharge level.
    pub bottom: Vec<f64>,
    /// Mean opening time per stroke at the upper edge, the free fall that set the zone's height (s).
    pub fall_time: Vec<f64>,
    /// Share of the stream the zone compresses (dimensionless, 0..=1): 1 except for the last zone, `(top − discharge) / fall`.
    pub share: Vec<f64>,
    /// Compression strokes per declared period (dimensionless), mean over the sectors.
    pub strokes: Vec<f64>,
    /// Energy-equivalent volumetric bed compression ε_k (dimensionless): the ε of the breakage law; ∫_0^ε_k p dε is the open-volume-weighted mean of the sector beds' strokes.
    pub epsilon: Vec<f64>,
    /// Normal closed gap at the compression height, mean over sectors and strokes (m): the selection scale.
    pub closed_gap: Vec<f64>,
    /// Normal open gap at the compression height, mean over sectors and strokes (m).
    pub open_gap: Vec<f64>,
    /// Open bed volume of the zone per stroke, all sectors (m³).
    pub open_volume: Vec<f64>,
    /// Closed bed volume of the zone per stroke, all sectors (m³).
    pub closed_volume: Vec<f64>,
    /// Mantle liner area in the zone A_k (m²), mean over the period.
    pub area: Vec<f64>,
    /// Open bed volume per mantle area, open_volume / area (m): the b_k of E1_k = A_k b_k ∫p dε (was `bed_height`).
    pub open_volume_per_area: Vec<f64>,
    /// E1_k per declared period from the sector beds' pressure integral (J).
    pub energy: Vec<f64>,
}

/// Sector-mean normal gaps over the chamber height (discharge first).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = GapProfile)]
pub struct GapProfileDto {
    /// Heights, base frame (m).
    pub z: Vec<f64>,
    /// Sector mean of the largest normal gap over the period (m).
    pub open_gap: Vec<f64>,
    /// Sector mean of the smallest normal gap over the period (m).
    pub closed_gap: Vec<f64>,
}

/// Free-fall capacity estimate: per sector, once per cycle the bed above the discharge falls
/// ½ g t_open² (at most the chamber height) through the open annulus; Q = ρ_bulk Σ V / T. An
/// upper bound set by the discharge opening; calibrate with plant data.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = ChamberCapacity)]
pub struct CapacityDto {
    /// Bulk density used (kg/m³).
    pub bulk_density: f64,
    /// Bulk volume discharged per cycle (m³).
    pub volume_per_cycle: f64,
    /// Mass throughput (kg/s).
    pub mass_flow: f64,
    /// Mass throughput (t/h).
    pub throughput_t_per_h: f64,
    /// Crushing energy per mass discharged, E1 / (ρ_bulk V per cycle) (kWh/t).
    pub specific_energy_kwh_per_t: f64,
}

/// The chamber over one declared period of the trajectory. Gaps are normal to the liners: the
/// shortest distance from a concave point to the mantle surface (what a lead plug measures).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = ChamberReport)]
pub struct ChamberReportDto {
    /// Discharge level: where both liners exist at every pose (m, base frame).
    pub discharge_level: f64,
    /// Top of the liners over the cycle (m).
    pub top_level: f64,
    /// Feed level (m).
    pub feed_level: f64,
    /// Closed side setting: smallest normal gap at the discharge level over the period (m).
    pub css: f64,
    /// Open side setting: largest normal gap at the discharge level over the period (m).
    pub oss: f64,
    /// Samples of the one-period grid the zones were built on.
    pub period_samples: usize,
    /// Azimuth sectors used.
    pub sectors: usize,
    pub zones: ChamberZonesDto,
    pub profile: GapProfileDto,
    pub capacity: CapacityDto,
    /// E.g. `chamber_falls_through`: the first free fall passes the discharge (one zone).
    pub warnings: Vec<Warning>,
}

impl ChamberReportDto {
    pub fn new(
        chamber: &Chamber,
        period: &ChamberPeriod,
        load: &CrushingLoad,
        capacity: &Capacity,
        bulk_density: f64,
    ) -> Self {
        let c = &period.cycle;
        let col = |f: &dyn Fn(&crate::model::chamber::Zone) -> f64| c.zones.iter().map(f).collect::<Vec<f64>>();
        let warnings = c
            .warnings
            .iter()
            .map(|w| match w {
                ChamberWarning::FallsThrough { fall, chamber_height } => Warning::remark(
                    WarningCode::ChamberFallsThrough,
                    format!(
                        "the material falls {fall:.3e} m while the gap opens, more than the chamber height {chamber_height:.3} m: \
                         it passes the chamber in one opening and the whole chamber is one zone (gyration too slow for a crusher)"
                    ),
                ),
            })
            .collect();
        Self {
            discharge_level: c.range.discharge,
            top_level: c.range.top,
            feed_level: chamber.feed_level,
            css: c.profile.css,
            oss: c.profile.oss,
            period_samples: period.motion.len(),
            sectors: chamber.sectors,
            zones: ChamberZonesDto {
                top: col(&|z| z.top),
                bottom: col(&|z| z.bottom),
                fall_time: col(&|z| z.fall_time),
                share: col(&|z| z.share),
                strokes: col(&|z| z.strokes),
                epsilon: col(&|z| z.epsilon),
                closed_gap: col(&|z| z.closed_gap),
                open_gap: col(&|z| z.open_gap),
                open_volume: col(&|z| z.open_volume),
                closed_volume: col(&|z| z.closed_volume),
                area: col(&|z| z.area),
                open_volume_per_area: col(&|z| z.open_volume_per_area()),
                energy: load.zone_energy.clone(),
            },
            profile: GapProfileDto {
                z: c.profile.levels.iter().map(|l| l.z).collect(),
                open_gap: c.profile.levels.iter().map(|l| l.mean_open()).collect(),
                closed_gap: c.profile.levels.iter().map(|l| l.mean_closed()).collect(),
            },
            capacity: CapacityDto {
                bulk_density,
                volume_per_cycle: capacity.volume_per_cycle,
                mass_flow: capacity.mass_flow,
                throughput_t_per_h: capacity.mass_flow * 3.6,
                specific_energy_kwh_per_t: capacity.specific_energy_kwh_per_t(),
            },
            warnings,
        }
    }

    /// Every number, for the finiteness check.
    pub fn numbers(&self) -> Vec<f64> {
        let z = &self.zones;
        let p = &self.profile;
        let k = &self.capacity;
        let mut out = vec![self.discharge_level, self.top_level, self.css, self.oss];
        out.extend([k.volume_per_cycle, k.mass_flow, k.specific_energy_kwh_per_t]);
        for c in [
            &z.top,
            &z.bottom,
            &z.fall_time,
            &z.share,
            &z.strokes,
            &z.epsilon,
            &z.closed_gap,
            &z.open_gap,
            &z.open_volume,
            &z.closed_volume,
            &z.area,
            &z.open_volume_per_area,
            &z.energy,
            &p.open_gap,
            &p.closed_gap,
        ] {
            out.extend_from_slice(c);
        }
        out
    }
}

/// Everything about one cycle (the dashboard endpoint): what `/v1/dynamics` returns, with the
/// forces loaded by the crushing section when one is given, plus the size reduction, the
/// chamber and the energy per cycle. A field is absent when `output.fields` leaves it out.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CycleResponse {
    #[serde(flatten)]
    pub series: CycleSeriesDto,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub energy: Option<CycleEnergyDto>,
    /// Extremes and warnings of the (loaded, with a crushing section) forces.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub summary: Option<DynamicsSummaryDto>,
    /// The size reduction of the `crushing` section (zones by hand or from the chamber).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub size_reduction: Option<SizeReductionResponse>,
    /// The chamber report of `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub chamber: Option<ChamberReportDto>,
}

impl CycleResponse {
    /// From the dynamics of the forces reported as `force` (loaded when `no_load` is given) and,
    /// with a crushing section, the no-load run; `period` is T (s) when periodic. `shape` says
    /// what is returned (the engine kept only the series it returns).
    pub fn new(main: DynamicsSeries, no_load: Option<DynamicsSeries>, period: Option<f64>, shape: &Shape) -> Self {
        let DynamicsSeries { kinematics, force, leg_power, power, force_valid, energy, summary } = main;
        let KinematicsSeries { t, pose, legs, jacobian_condition, summary: kinematics_summary } = kinematics;
        let (mut legs_no_load, mut power_no_load, mut loaded_energy, mut energy) = (None, None, None, energy);
        if let Some(n) = no_load {
            legs_no_load = Some(n.force.into_iter().zip(n.leg_power));
            power_no_load = Some(n.power);
            // The no-load fields report the no-load run; the loaded ones the main run.
            loaded_energy = Some(energy);
            energy = n.energy;
        }
        let legs = shape.keep("legs", || {
            let mut extra = legs_no_load;
            legs.into_iter()
                .zip(force.into_iter().zip(leg_power))
                .map(|(l, (force, power))| {
                    let (force_no_load, power_no_load) = match extra.as_mut().and_then(|it| it.next()) {
                        Some((f, p)) => (Some(f), Some(p)),
                        None => (None, None),
                    };
                    CycleLegDto { kinematics: l.into(), force, power, force_no_load, power_no_load }
                })
                .collect()
        });
        let energy = NoLoadEnergyDto::from(energy);
        let no_load_per_cycle =
            period.filter(|_| energy.integrated_time > 0.0).map(|t| energy.no_load * t / energy.integrated_time);
        let loaded_per_cycle = period
            .zip(loaded_energy.as_ref())
            .filter(|(_, e)| e.integrated_time > 0.0)
            .map(|(t, e)| e.no_load * t / e.integrated_time);
        Self {
            series: CycleSeriesDto {
                t: shape.keep("t", || t),
                pose: shape.keep("pose", || pose.into()),
                legs,
                jacobian_condition: shape.keep("jacobian_condition", || jacobian_condition),
                force_valid: shape.keep("force_valid", || force_valid),
                power: shape.keep("power", || power),
                power_no_load: power_no_load.filter(|_| shape.wants("power_no_load")),
                crushing_wrench: None,
            },
            energy: shape.keep("energy", || CycleEnergyDto {
                period,
                no_load_per_cycle,
                crushing: None,
                total: None,
                total_basis: None,
                crushing_plus_no_load: None,
                loaded_per_cycle,
                crushing_power: None,
                total_power: None,
                specific_energy: None,
                loaded_net: loaded_energy.as_ref().map(|e| e.net),
                loaded_motoring: loaded_energy.as_ref().map(|e| e.motoring),
                loaded_braking: loaded_energy.as_ref().map(|e| e.braking),
                loaded: loaded_energy.as_ref().map(|e| e.no_load),
                no_load: energy,
            }),
            summary: shape.keep("summary", || DynamicsSummaryDto::new(kinematics_summary.into(), summary)),
            size_reduction: None,
            chamber: None,
        }
    }

    /// The answer of `engine::run_cycle` in the shape asked for.
    pub fn from_report(report: CycleReport, shape: &Shape) -> Result<Self, RequestError> {
        let CycleReport { period, forces, no_load, crushing } = report;
        let mut response = Self::new(forces, no_load, period, shape);
        let Some(crushing) = crushing else { return Ok(response) };
        response.set_crushing_energy(crushing.crushing_energy, crushing.throughput);
        if let Some(c) = &crushing.chamber {
            if shape.wants("crushing_wrench") {
                response.set_wrench(&c.load, shape.every());
            }
            response.chamber = shape.keep("chamber", || {
                ChamberReportDto::new(&c.input.chamber, &c.period, &c.load, &c.capacity, c.input.bulk_density)
            });
        }
        let size_reduction = SizeReductionResponse::checked(&crushing.size_reduction)?;
        response.size_reduction = shape.keep("size_reduction", || size_reduction);
        Ok(response)
    }

    /// Add the crushing energy E1 per cycle (J) and what follows from it: total, powers and,
    /// with a throughput (kg/s), the specific energy.
    pub fn set_crushing_energy(&mut self, e1: f64, throughput: Option<f64>) {
        let Some(e) = self.energy.as_mut() else { return };
        e.crushing = Some(e1);
        e.crushing_plus_no_load = e.no_load_per_cycle.map(|e0| e1 + e0);
        // MODEL.md §5: the total is what the actuators draw under load, where there are loaded forces.
        (e.total, e.total_basis) = match e.loaded_per_cycle {
            Some(loaded) => (Some(loaded), Some(TotalBasis::LoadedActuators)),
            None => (e.crushing_plus_no_load, e.crushing_plus_no_load.map(|_| TotalBasis::CrushingPlusNoLoad)),
        };
        if let Some(t) = e.period {
            e.crushing_power = Some(e1 / t);
            e.total_power = e.total.map(|total| total / t);
            // J/kg / 3600 = kWh/t.
            e.specific_energy = throughput.map(|q| e1 / t / q / 3600.0);
        }
    }

    /// The crushing wrench series, every `every`-th sample.
    pub fn set_wrench(&mut self, load: &CrushingLoad, every: usize) {
        let c = |f: &dyn Fn(usize) -> f64| (0..load.force.len()).step_by(every.max(1)).map(f).collect::<Vec<f64>>();
        self.series.crushing_wrench = Some(WrenchSeriesDto {
            fx: c(&|k| load.force[k].x),
            fy: c(&|k| load.force[k].y),
            fz: c(&|k| load.force[k].z),
            nx: c(&|k| load.moment[k].x),
            ny: c(&|k| load.moment[k].y),
            nz: c(&|k| load.moment[k].z),
        });
    }

    /// Every number this module adds (energy, wrench, chamber), for the finiteness check.
    pub fn added_numbers(&self) -> Vec<f64> {
        let mut out: Vec<f64> = Vec::new();
        if let Some(e) = &self.energy {
            out.extend(
                [
                    e.period,
                    e.no_load_per_cycle,
                    e.crushing,
                    e.total,
                    e.crushing_plus_no_load,
                    e.loaded_per_cycle,
                    e.crushing_power,
                    e.total_power,
                    e.specific_energy,
                    e.loaded_net,
                    e.loaded_motoring,
                    e.loaded_braking,
                    e.loaded,
                ]
                .into_iter()
                .flatten(),
            );
        }
        if let Some(w) = &self.series.crushing_wrench {
            for c in [&w.fx, &w.fy, &w.fz, &w.nx, &w.ny, &w.nz] {
                out.extend_from_slice(c);
            }
        }
        if let Some(c) = &self.chamber {
            out.extend(c.numbers());
        }
        out
    }
}
