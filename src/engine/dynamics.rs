//! Driving forces, power and no-load energy of a whole cycle (MODEL.md §4–5), built on the
//! kinematics collector: the kinematic columns are collected once, by [`KinematicsCollector`].

use super::kinematics::{for_each_sample, Occurrences};
use super::{check_finite, CycleInput, EngineError, KinematicsCollector, KinematicsSeries, WarningCode};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::dynamics::{inverse_dynamics, LegModel, Wrench};
use crate::model::energy::{no_load_energy, NoLoadEnergy};
use crate::model::kinematics::Kinematics;
use crate::model::math::Vec3;
use crate::model::pose::PoseState;
use crate::model::validation::ValidationError;

/// Force and power extremes over the samples that carry forces.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicsSummary {
    /// Smallest `f_i` per leg (N).
    pub force_min: [f64; LEG_COUNT],
    /// Largest `f_i` per leg (N).
    pub force_max: [f64; LEG_COUNT],
    /// Largest `|f_i|` over all legs (N), its leg (0-based) and time (s).
    pub force_peak: f64,
    pub force_peak_leg: usize,
    pub force_peak_time: f64,
    /// Largest total power `P = Σ P_i` (W) and its time (s).
    pub power_peak: f64,
    pub power_peak_time: f64,
    /// Largest `P_i` per leg (W).
    pub leg_power_max: [f64; LEG_COUNT],
    /// No force exceeds `design.actuator.max_force` (true when no rating is given).
    pub force_within_rating: bool,
}

/// Columnar dynamics of a cycle: the kinematics plus forces, power and energy.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicsSeries {
    /// The kinematic columns; dynamics warnings are appended to `kinematics.summary.warnings`.
    pub kinematics: KinematicsSeries,
    /// `f_i` per leg (N), positive = pushing; 0 where `force_valid` is false.
    pub force: [Vec<f64>; LEG_COUNT],
    /// `P_i = f_i l̇_i` per leg (W).
    pub leg_power: [Vec<f64>; LEG_COUNT],
    /// `P = Σ P_i` (W).
    pub power: Vec<f64>,
    /// The sample is below the condition bound and its forces were computed.
    pub force_valid: Vec<bool>,
    pub energy: NoLoadEnergy,
    pub summary: DynamicsSummary,
}

/// Accumulates the kinematics, forces and power of a cycle sample by sample.
pub struct DynamicsCollector<'d> {
    kinematics: KinematicsCollector<'d>,
    forces: ForceCollector<'d>,
}

impl<'d> DynamicsCollector<'d> {
    pub fn new(input: &'d CycleInput) -> Self {
        Self {
            kinematics: KinematicsCollector::for_input(input),
            forces: ForceCollector::new(input),
        }
    }

    /// Record one sample under the external wrench `external` (zero for the no-load cycle).
    /// Poses above the condition bound, or with a singular `J_x`, get no forces.
    pub fn push(&mut self, t: f64, state: &PoseState, kin: &Kinematics, external: &Wrench) {
        let condition = self.kinematics.push(t, state, kin);
        self.forces.push(t, state, kin, condition, external);
    }

    pub fn finish(self) -> Result<DynamicsSeries, EngineError> {
        self.forces.finish(self.kinematics.finish()?)
    }
}

/// Accumulates forces and power sample by sample, given each sample's `cond(J_x)` from a
/// [`KinematicsCollector`]: several force runs (loaded, no-load) can share one kinematics pass.
struct ForceCollector<'d> {
    design: &'d Design,
    model: LegModel,
    gravity: Vec3,
    max_condition: f64,
    regeneration_efficiency: f64,
    force: [Vec<f64>; LEG_COUNT],
    leg_power: [Vec<f64>; LEG_COUNT],
    power: Vec<f64>,
    valid: Vec<bool>,
    above_rating: [Occurrences; LEG_COUNT],
    omitted: Occurrences,
}

impl<'d> ForceCollector<'d> {
    fn new(input: &'d CycleInput) -> Self {
        let capacity = input.time.count;
        let column = || Vec::with_capacity(capacity);
        Self {
            design: &input.design,
            model: input.leg_model,
            gravity: input.gravity,
            max_condition: input.max_condition,
            regeneration_efficiency: input.regeneration_efficiency,
            force: std::array::from_fn(|_| column()),
            leg_power: std::array::from_fn(|_| column()),
            power: column(),
            valid: Vec::with_capacity(capacity),
            above_rating: Default::default(),
            omitted: Occurrences::default(),
        }
    }

    fn push(&mut self, t: f64, state: &PoseState, kin: &Kinematics, condition: f64, external: &Wrench) {
        let forces = if condition <= self.max_condition {
            inverse_dynamics(self.model, self.design, state, kin, &self.gravity, external).ok()
        } else {
            None
        };
        let Some(forces) = forces else {
            self.omitted.record(t, condition, |a, b| a > b);
            for i in 0..LEG_COUNT {
                self.force[i].push(0.0);
                self.leg_power[i].push(0.0);
            }
            self.power.push(0.0);
            self.valid.push(false);
            return;
        };
        let leg_power = forces.power(kin);
        for i in 0..LEG_COUNT {
            let f = forces.force[i];
            self.force[i].push(f);
            self.leg_power[i].push(leg_power[i]);
            if let Some(rating) = self.design.actuator.max_force {
                if f.abs() > rating {
                    self.above_rating[i].record(t, f.abs(), |a, b| a > b);
                }
            }
        }
        self.power.push(leg_power.sum());
        self.valid.push(true);
    }

    /// The dynamics series over `kinematics`, the finished columns of the same samples; the
    /// dynamics warnings are appended to its summary's.
    fn finish(self, mut kinematics: KinematicsSeries) -> Result<DynamicsSeries, EngineError> {
        if !self.valid.iter().any(|v| *v) {
            return Err(EngineError::Singular { max_condition: self.max_condition });
        }
        let t = &kinematics.t;
        for i in 0..LEG_COUNT {
            check_finite(&format!("legs[{i}].force"), &self.force[i], t)?;
            check_finite(&format!("legs[{i}].power"), &self.leg_power[i], t)?;
        }
        check_finite("power", &self.power, t)?;
        let energy = no_load_energy(t, &self.valid, &self.leg_power, self.regeneration_efficiency);
        let last = t.last().copied().unwrap_or(0.0);
        check_finite("energy", &[energy.net, energy.motoring, energy.braking, energy.no_load], &[last])?;

        let valid = |k: &usize| self.valid[*k];
        let samples = || (0..t.len()).filter(valid);
        let force_min = std::array::from_fn(|i| samples().map(|k| self.force[i][k]).fold(f64::INFINITY, f64::min));
        let force_max = std::array::from_fn(|i| samples().map(|k| self.force[i][k]).fold(f64::NEG_INFINITY, f64::max));
        let leg_power_max =
            std::array::from_fn(|i| samples().map(|k| self.leg_power[i][k]).fold(f64::NEG_INFINITY, f64::max));
        // (value, leg, sample) of the largest |f|, then of the largest P.
        let (force_peak, force_peak_leg, force_peak_sample) = samples()
            .flat_map(|k| (0..LEG_COUNT).map(move |i| (k, i)))
            .fold((f64::NEG_INFINITY, 0, 0), |best, (k, i)| {
                let f = self.force[i][k].abs();
                if f > best.0 { (f, i, k) } else { best }
            });
        let (power_peak, power_peak_sample) = samples()
            .fold((f64::NEG_INFINITY, 0), |best, k| if self.power[k] > best.0 { (self.power[k], k) } else { best });

        let warnings = &mut kinematics.summary.warnings;
        let rating = self.design.actuator.max_force.unwrap_or(f64::INFINITY);
        for (i, over) in self.above_rating.iter().enumerate().filter(|(_, o)| o.count > 0) {
            warnings.push(over.warning(
                WarningCode::ForceAboveMax,
                Some(i),
                format!(
                    "leg {} force exceeds the actuator rating {rating} N at {} samples from t = {} s to t = {} s; largest |f| = {:.3} N at t = {} s",
                    i + 1, over.count, over.first, over.last, over.worst, over.worst_time
                ),
            ));
        }
        let omitted = &self.omitted;
        if omitted.count > 0 {
            warnings.push(omitted.warning(
                WarningCode::ForcesOmitted,
                None,
                format!(
                    "no forces at {} samples from t = {} s to t = {} s where cond(J_x) > {:e} (worst {:.3e} at t = {} s): force and power are 0 there (force_valid = false) and the energy integrals skip those intervals",
                    omitted.count, omitted.first, omitted.last, self.max_condition, omitted.worst, omitted.worst_time
                ),
            ));
        }
        let summary = DynamicsSummary {
            force_min,
            force_max,
            force_peak,
            force_peak_leg,
            force_peak_time: t[force_peak_sample],
            power_peak,
            power_peak_time: t[power_peak_sample],
            leg_power_max,
            force_within_rating: self.above_rating.iter().all(|o| o.count == 0),
        };
        Ok(DynamicsSeries {
            kinematics,
            force: self.force,
            leg_power: self.leg_power,
            power: self.power,
            force_valid: self.valid,
            energy,
            summary,
        })
    }
}

/// Dynamics of the whole cycle on the request's grid. `external` is the wrench on the mantle
/// per sample (one per time sample, e.g. the crushing load of MODEL.md §7); `None` = no load.
pub fn run_dynamics(input: &CycleInput, external: Option<&[Wrench]>) -> Result<DynamicsSeries, EngineError> {
    if let Some(w) = external {
        check_wrench_count(input, w)?;
    }
    let mut collector = DynamicsCollector::new(input);
    for_each_sample(input, |k, t, state, kin| {
        let wrench = external.and_then(|w| w.get(k)).unwrap_or(&Wrench::ZERO);
        collector.push(t, state, kin, wrench);
    })?;
    collector.finish()
}

/// Loaded and no-load dynamics of the cycle in one pass over the grid: the kinematics and
/// cond(J_x) are computed once, the forces twice, with the crushing wrench `load` (one per
/// sample) and without it. Both series carry the same kinematic columns.
pub fn run_loaded_dynamics(input: &CycleInput, load: &[Wrench]) -> Result<(DynamicsSeries, DynamicsSeries), EngineError> {
    check_wrench_count(input, load)?;
    let mut kinematics = KinematicsCollector::for_input(input);
    let (mut loaded, mut no_load) = (ForceCollector::new(input), ForceCollector::new(input));
    for_each_sample(input, |k, t, state, kin| {
        let condition = kinematics.push(t, state, kin);
        loaded.push(t, state, kin, condition, &load[k]);
        no_load.push(t, state, kin, condition, &Wrench::ZERO);
    })?;
    let kinematics = kinematics.finish()?;
    Ok((loaded.finish(kinematics.clone())?, no_load.finish(kinematics)?))
}

fn check_wrench_count(input: &CycleInput, wrenches: &[Wrench]) -> Result<(), EngineError> {
    if wrenches.len() == input.time.count {
        return Ok(());
    }
    Err(ValidationError::new(
        "external_wrench",
        format!("needs one wrench per sample ({}), got {}", input.time.count, wrenches.len()),
    )
    .into())
}
