//! Response of `POST /v1/dynamics` (and the parts `POST /v1/cycle` shares, see `cycle.rs`): the
//! kinematics response's columns (same names, built by the same conversion) plus forces, power
//! and energy (MODEL.md §4–5).

use serde::Serialize;
use utoipa::ToSchema;

use super::kinematics::{KinematicsSummaryDto, LegKinematicsDto, PoseSeriesDto};
use super::output::Shape;
use crate::engine::{DynamicsSeries, DynamicsSummary, KinematicsSeries};
use crate::model::energy::NoLoadEnergy;

/// One leg's columns: the kinematics plus the actuator force and power.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = LegDynamics)]
pub struct LegDynamicsDto {
    #[serde(flatten)]
    pub kinematics: LegKinematicsDto,
    /// Actuator force f_i (N), positive = pushing (extending); 0 where `force_valid` is false.
    pub force: Vec<f64>,
    /// Actuator power P_i = f_i l̇_i (W), positive = the actuator delivers work.
    pub power: Vec<f64>,
}

/// The time series of a dynamics analysis; every array has one value per returned sample of
/// `t`. A field is absent when `output.fields` leaves it out.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = DynamicsSeries)]
pub struct DynamicsSeriesDto {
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
    pub legs: Option<Vec<LegDynamicsDto>>,
    /// Condition number of the twist Jacobian J_x per sample (dimensionless; clamped at 1/ε ≈ 4.5e15 when singular).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub jacobian_condition: Option<Vec<f64>>,
    /// True where forces were computed; false where cond(J_x) exceeds `max_jacobian_condition`
    /// (force and power are 0 there and the energy integrals skip those intervals).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub force_valid: Option<Vec<bool>>,
    /// Total actuator power P = Σ P_i (W).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub power: Option<Vec<f64>>,
}

/// No-load energy of the actuators over the analysed interval (MODEL.md §5), trapezoid rule on
/// the sample grid.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = NoLoadEnergy)]
pub struct NoLoadEnergyDto {
    /// Net work of the actuators ∫ Σ P_i dt (J); ≈ 0 over whole periods (conservative no-load system).
    pub no_load_net: f64,
    /// Work of actuators that cannot regenerate, ∫ Σ max(P_i, 0) dt (J).
    pub no_load_motoring: f64,
    /// Work the actuators absorb, ∫ Σ max(−P_i, 0) dt (J); no_load_net = no_load_motoring − no_load_braking.
    pub no_load_braking: f64,
    /// No-load energy E0 = ∫ Σ (P_i⁺ − η P_i⁻) dt (J) with η = `regeneration_efficiency`.
    pub no_load: f64,
    /// Regeneration efficiency η used for `no_load` (dimensionless, 0–1).
    pub regeneration_efficiency: f64,
    /// Time integrated (s): the analysed span minus intervals touching a sample without forces.
    pub integrated_time: f64,
}

/// Kinematic extremes and warnings plus force and power extremes (arrays of six, leg 1 first).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = DynamicsSummary)]
pub struct DynamicsSummaryDto {
    #[serde(flatten)]
    pub kinematics: KinematicsSummaryDto,
    /// Smallest actuator force of each leg (N), over the samples with forces.
    pub force_min: [f64; 6],
    /// Largest actuator force of each leg (N).
    pub force_max: [f64; 6],
    /// Largest |f_i| over all legs and samples (N).
    pub force_peak_abs: f64,
    /// Leg number 1–6 of `force_peak_abs`.
    pub force_peak_leg: usize,
    /// Time of `force_peak_abs` (s).
    pub force_peak_time: f64,
    /// Largest total power P (W).
    pub power_peak: f64,
    /// Time of `power_peak` (s).
    pub power_peak_time: f64,
    /// Largest power P_i of each leg (W).
    pub leg_power_max: [f64; 6],
    /// True when no |f_i| exceeds `design.actuator.max_force` (always true without a rating).
    pub force_within_rating: bool,
}

/// Driving forces of a cycle: everything `/v1/kinematics` returns plus forces, power and energy.
/// A field is absent when `output.fields` leaves it out.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct DynamicsResponse {
    #[serde(flatten)]
    pub series: DynamicsSeriesDto,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub energy: Option<NoLoadEnergyDto>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub summary: Option<DynamicsSummaryDto>,
}

impl From<NoLoadEnergy> for NoLoadEnergyDto {
    fn from(e: NoLoadEnergy) -> Self {
        Self {
            no_load_net: e.net,
            no_load_motoring: e.motoring,
            no_load_braking: e.braking,
            no_load: e.no_load,
            regeneration_efficiency: e.regeneration_efficiency,
            integrated_time: e.integrated_time,
        }
    }
}

impl DynamicsSummaryDto {
    pub(super) fn new(kinematics: KinematicsSummaryDto, s: DynamicsSummary) -> Self {
        Self {
            kinematics,
            force_min: s.force_min,
            force_max: s.force_max,
            force_peak_abs: s.force_peak,
            force_peak_leg: s.force_peak_leg + 1,
            force_peak_time: s.force_peak_time,
            power_peak: s.power_peak,
            power_peak_time: s.power_peak_time,
            leg_power_max: s.leg_power_max,
            force_within_rating: s.force_within_rating,
        }
    }
}

impl DynamicsResponse {
    /// The response `shape` asks for (the engine kept only the series it returns).
    pub fn new(d: DynamicsSeries, shape: &Shape) -> Self {
        let DynamicsSeries { kinematics, force, leg_power, power, force_valid, energy, summary } = d;
        let KinematicsSeries { t, pose, legs, jacobian_condition, summary: kinematics_summary } = kinematics;
        Self {
            series: DynamicsSeriesDto {
                t: shape.keep("t", || t),
                pose: shape.keep("pose", || pose.into()),
                legs: shape.keep("legs", || {
                    let legs = legs.into_iter().zip(force).zip(leg_power);
                    legs.map(|((kinematics, force), power)| LegDynamicsDto {
                        kinematics: kinematics.into(),
                        force,
                        power,
                    })
                    .collect()
                }),
                jacobian_condition: shape.keep("jacobian_condition", || jacobian_condition),
                force_valid: shape.keep("force_valid", || force_valid),
                power: shape.keep("power", || power),
            },
            energy: shape.keep("energy", || energy.into()),
            summary: shape.keep("summary", || DynamicsSummaryDto::new(kinematics_summary.into(), summary)),
        }
    }
}
