//! The energy of a cycle (MODEL.md §5, §7; seed eq. 53 E = E1 + E0): the no-load integrals, the
//! crushing energy per cycle and the per-tonne figures with where their throughput comes from.

use serde::Serialize;
use utoipa::ToSchema;

use super::NoLoadEnergy;
use crate::model::energy::ActuatorEnergy;

/// Energy of a cycle (MODEL.md §5, §7; seed eq. 53 E = E1 + E0). The `no_load_*` fields are
/// integrals over the analysed interval of the no-load forces; `no_load_per_cycle`, `crushing`
/// and `total` are per cycle (one period T = 2π/ω).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CycleEnergy {
    #[serde(flatten)]
    pub no_load: NoLoadEnergy,
    /// Period T = 2π/ω of the trajectory (s); absent when it is not periodic.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub period: Option<f64>,
    /// E0 per cycle (J): `no_load × period / integrated_time`; absent when the trajectory is not periodic or nothing was integrated.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub no_load_per_cycle: Option<f64>,
    /// Crushing energy E1 per cycle (J): from the chamber's pressure integral with a `crushing.chamber`, else `size_reduction.energy.crushing_per_cycle`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing: Option<f64>,
    /// Total energy per cycle (J): what the actuators draw, per `total_basis`. With a `crushing.chamber`
    /// (`loaded_actuators`): ∫ Σ (P_i⁺ − η P_i⁻) dt per cycle with the loaded forces (MODEL.md §5), which
    /// exceeds E1 + E0 when η < 1; with zones by hand there are no loaded forces (`crushing_plus_no_load`): E1 + E0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub total: Option<f64>,
    /// What `total` holds: `loaded_actuators` or `crushing_plus_no_load`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub total_basis: Option<TotalBasis>,
    /// E1 + E0 per cycle (J) = `crushing + no_load_per_cycle`, the seed's decomposition (eq. 53).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_plus_no_load: Option<f64>,
    /// Loaded actuator energy per cycle (J): `loaded × period / integrated_time`; with a `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub loaded_per_cycle: Option<f64>,
    /// Crushing power E1/T (W).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_power: Option<f64>,
    /// Total power `total`/T (W).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub total_power: Option<f64>,
    /// Specific crushing energy E1/T / throughput (kWh/t), the throughput per `throughput_basis`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub specific_energy: Option<f64>,
    /// Which throughput `specific_energy` divides by: `request` (`crushing.throughput`) or `capacity` (`chamber.capacity.mass_flow`, a chamber without a throughput); absent without either.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub throughput_basis: Option<ThroughputBasis>,
    /// Net work of the actuators with the crushing load over the analysed interval, ∫ Σ P_i dt (J); with a crushing section.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub loaded_net: Option<f64>,
    /// Loaded work of actuators that cannot regenerate, ∫ Σ max(P_i, 0) dt (J).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub loaded_motoring: Option<f64>,
    /// Loaded work the actuators absorb, ∫ Σ max(−P_i, 0) dt (J).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub loaded_braking: Option<f64>,
    /// Loaded energy ∫ Σ (P_i⁺ − η P_i⁻) dt over the analysed interval (J), η = `regeneration_efficiency`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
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

/// Where the throughput of the per-tonne figures comes from (MODEL.md §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ThroughputBasis {
    /// The request's `crushing.throughput`.
    Request,
    /// The chamber's capacity, `chamber.capacity.mass_flow` (no throughput in the request).
    Capacity,
}

impl CycleEnergy {
    /// The no-load energy `no_load` and, beside loaded forces, the `loaded` one over the analysed
    /// interval, with their per-cycle values for a period `period` (s).
    pub(super) fn new(no_load: NoLoadEnergy, loaded: Option<ActuatorEnergy>, period: Option<f64>) -> Self {
        let per_cycle = |drawn: f64, time: f64| period.filter(|_| time > 0.0).map(|t| drawn * t / time);
        Self {
            period,
            no_load_per_cycle: per_cycle(no_load.no_load, no_load.integrated_time),
            crushing: None,
            total: None,
            total_basis: None,
            crushing_plus_no_load: None,
            loaded_per_cycle: loaded.and_then(|e| per_cycle(e.drawn, e.integrated_time)),
            crushing_power: None,
            total_power: None,
            specific_energy: None,
            throughput_basis: None,
            loaded_net: loaded.map(|e| e.net),
            loaded_motoring: loaded.map(|e| e.motoring),
            loaded_braking: loaded.map(|e| e.braking),
            loaded: loaded.map(|e| e.drawn),
            no_load,
        }
    }

    /// Add the crushing energy E1 per cycle (J) and what follows from it: total, powers and,
    /// with a throughput (kg/s) and where it comes from, the specific energy.
    pub(super) fn with_crushing(mut self, e1: f64, throughput: Option<(f64, ThroughputBasis)>) -> Self {
        self.crushing = Some(e1);
        self.crushing_plus_no_load = self.no_load_per_cycle.map(|e0| e1 + e0);
        // MODEL.md §5: the total is what the actuators draw under load, where there are loaded forces.
        (self.total, self.total_basis) = match self.loaded_per_cycle {
            Some(loaded) => (Some(loaded), Some(TotalBasis::LoadedActuators)),
            None => (self.crushing_plus_no_load, self.crushing_plus_no_load.map(|_| TotalBasis::CrushingPlusNoLoad)),
        };
        if let Some(t) = self.period {
            self.crushing_power = Some(e1 / t);
            self.total_power = self.total.map(|total| total / t);
            // J/kg / 3600 = kWh/t.
            self.specific_energy = throughput.map(|(q, _)| e1 / t / q / 3600.0);
            self.throughput_basis = throughput.map(|(_, basis)| basis);
        }
        self
    }

    /// Every number, for the finiteness check.
    pub(super) fn numbers(&self) -> impl Iterator<Item = f64> {
        [
            self.period,
            self.no_load_per_cycle,
            self.crushing,
            self.total,
            self.crushing_plus_no_load,
            self.loaded_per_cycle,
            self.crushing_power,
            self.total_power,
            self.specific_energy,
            self.loaded_net,
            self.loaded_motoring,
            self.loaded_braking,
            self.loaded,
        ]
        .into_iter()
        .flatten()
    }
}
