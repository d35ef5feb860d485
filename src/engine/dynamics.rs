//! Driving forces, power and no-load energy of a whole cycle (MODEL.md §4–5), built on the
//! kinematics collector: the kinematic columns are collected once, by [`KinematicsCollector`].

use super::columns::{self, Steps};
use super::kinematics::{for_each_batch, Batch, Occurrences};
use super::{check_finite, CycleInput, EngineError, KinematicsCollector, KinematicsSeries, WarningCode};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::dynamics::{inverse_dynamics_lanes, LegModel, Wrench};
use crate::model::energy::{no_load_energy, NoLoadEnergy};
use crate::model::kinematics::Kinematics;
use crate::model::lane::{with_widest_lanes, F64x4, Lane, Mask4, BATCH};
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

/// Accumulates the kinematics, forces and power of a cycle batch by batch.
pub struct DynamicsCollector<'d> {
    kinematics: KinematicsCollector<'d>,
    forces: ForceCollector<'d>,
}

impl<'d> DynamicsCollector<'d> {
    pub fn new(input: &'d CycleInput) -> Self {
        Self { kinematics: KinematicsCollector::for_input(input), forces: ForceCollector::new(input) }
    }

    /// Record one batch under the external wrenches `external` (zero for the no-load cycle).
    /// Poses above the condition bound, or with a singular `J_x`, get no forces.
    #[inline(always)]
    pub fn push(&mut self, state: &PoseState<F64x4>, kin: &Kinematics<F64x4>, external: &Wrench<F64x4>) {
        let condition = self.kinematics.push(state, kin);
        self.forces.push(state, kin, condition, external);
    }

    pub fn finish(self) -> Result<DynamicsSeries, EngineError> {
        self.forces.finish(self.kinematics.finish()?)
    }
}

/// Accumulates forces and power batch by batch, given each sample's `cond(J_x)` from a
/// [`KinematicsCollector`]: several force runs (loaded, no-load) can share one kinematics pass.
struct ForceCollector<'d> {
    design: &'d Design,
    model: LegModel,
    gravity: Vec3,
    max_condition: f64,
    regeneration_efficiency: f64,
    force: [Steps<F64x4>; LEG_COUNT],
    leg_power: [Steps<F64x4>; LEG_COUNT],
    power: Steps<F64x4>,
    valid: Steps<Mask4>,
}

impl<'d> ForceCollector<'d> {
    fn new(input: &'d CycleInput) -> Self {
        let column = || Steps::with_capacity(input.time.count.div_ceil(BATCH));
        Self {
            design: &input.design,
            model: input.leg_model,
            gravity: input.gravity,
            max_condition: input.max_condition,
            regeneration_efficiency: input.regeneration_efficiency,
            force: std::array::from_fn(|_| column()),
            leg_power: std::array::from_fn(|_| column()),
            power: column(),
            valid: Steps::with_capacity(input.time.count.div_ceil(BATCH)),
        }
    }

    /// Forces where `condition` is within the bound and `J_x` regular; elsewhere force and
    /// power stay 0 and the sample is not valid.
    #[inline(always)]
    fn push(&mut self, state: &PoseState<F64x4>, kin: &Kinematics<F64x4>, condition: F64x4, external: &Wrench<F64x4>) {
        let forces = inverse_dynamics_lanes(self.model, self.design, state, kin, &self.gravity, external);
        let leg_power = forces.power(kin);
        // cond(J_x) is never NaN: within the bound ⇔ not above it.
        let within = F64x4::mask_not(condition.gt(F64x4::splat(self.max_condition)));
        let valid = F64x4::mask_and(within, forces.regular);
        let zero = F64x4::splat(0.0);
        let mut power = zero;
        for i in 0..LEG_COUNT {
            let p = F64x4::select(valid, leg_power[i], zero);
            self.force[i].push(F64x4::select(valid, forces.force[i], zero));
            self.leg_power[i].push(p);
            power += p;
        }
        self.power.push(power);
        self.valid.push(valid);
    }

    /// The dynamics series over `kinematics`, the finished columns of the same samples; the
    /// dynamics warnings are appended to its summary's.
    fn finish(self, mut kinematics: KinematicsSeries) -> Result<DynamicsSeries, EngineError> {
        let count = kinematics.t.len();
        let force = self.force.map(|c| c.into_column(count));
        let leg_power = self.leg_power.map(|c| c.into_column(count));
        let power = self.power.into_column(count);
        let valid = self.valid.into_column(count);
        if !valid.iter().any(|v| *v) {
            return Err(EngineError::Singular { max_condition: self.max_condition });
        }
        let t = &kinematics.t;
        for i in 0..LEG_COUNT {
            check_finite(&format!("legs[{i}].force"), &force[i], t)?;
            check_finite(&format!("legs[{i}].power"), &leg_power[i], t)?;
        }
        check_finite("power", &power, t)?;
        let energy = no_load_energy(t, &valid, &leg_power, self.regeneration_efficiency);
        let last = t.last().copied().unwrap_or(0.0);
        check_finite("energy", &[energy.net, energy.motoring, energy.braking, energy.no_load], &[last])?;

        let force_min = std::array::from_fn(|i| columns::min_where(&force[i], &valid));
        let force_max = std::array::from_fn(|i| columns::max_where(&force[i], &valid));
        let leg_power_max = std::array::from_fn(|i| columns::max_where(&leg_power[i], &valid));
        // The largest |f| over all legs, at its earliest sample (on ties there, the lowest leg);
        // then the largest P, at its earliest sample. Some sample is valid (checked above).
        let leg_peak: [f64; LEG_COUNT] = std::array::from_fn(|i| columns::max_abs_where(&force[i], &valid));
        let force_peak = leg_peak.into_iter().fold(f64::NEG_INFINITY, f64::max);
        let (force_peak_sample, force_peak_leg) = (0..LEG_COUNT)
            .filter(|&i| leg_peak[i] == force_peak)
            .filter_map(|i| Some((columns::first_index_of(&force[i], &valid, force_peak, f64::abs)?, i)))
            .min()
            .unwrap_or((0, 0));
        let power_peak = columns::max_where(&power, &valid);
        let power_peak_sample = columns::first_index_of(&power, &valid, power_peak, |p| p).unwrap_or(0);

        let warnings = &mut kinematics.summary.warnings;
        let rating = self.design.actuator.max_force.unwrap_or(f64::INFINITY);
        // The scans only run when an extreme shows there is something to report.
        let above_rating: [Occurrences; LEG_COUNT] = std::array::from_fn(|i| {
            let force = &force[i];
            if force_min[i].abs().max(force_max[i].abs()) <= rating {
                return Occurrences::default();
            }
            Occurrences::scan(t, |k| (valid[k] && force[k].abs() > rating).then_some(force[k].abs()), |a, b| a > b)
        });
        for (i, over) in above_rating.iter().enumerate().filter(|(_, o)| o.count > 0) {
            warnings.push(over.warning(
                WarningCode::ForceAboveMax,
                Some(i),
                format!(
                    "leg {} force exceeds the actuator rating {rating} N at {} samples from t = {} s to t = {} s; largest |f| = {:.3} N at t = {} s",
                    i + 1, over.count, over.first, over.last, over.worst, over.worst_time
                ),
            ));
        }
        let omitted = &if valid.iter().all(|v| *v) {
            Occurrences::default()
        } else {
            Occurrences::scan(t, |k| (!valid[k]).then_some(kinematics.jacobian_condition[k]), |a, b| a > b)
        };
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
            force_within_rating: above_rating.iter().all(|o| o.count == 0),
        };
        Ok(DynamicsSeries { kinematics, force, leg_power, power, force_valid: valid, energy, summary })
    }
}

/// Dynamics of the whole cycle on the request's grid. `external` is the wrench on the mantle
/// per sample (one per time sample, e.g. the crushing load of MODEL.md §7); `None` = no load.
pub fn run_dynamics(input: &CycleInput, external: Option<&[Wrench]>) -> Result<DynamicsSeries, EngineError> {
    if let Some(w) = external {
        check_wrench_count(input, w)?;
    }
    let mut collector = DynamicsCollector::new(input);
    with_widest_lanes(
        #[inline(always)]
        || {
            for_each_batch(
                input,
                #[inline(always)]
                |batch, state, kin| {
                    collector.push(state, kin, &batch_wrench(batch, external));
                },
            )
        },
    )?;
    collector.finish()
}

/// Loaded and no-load dynamics of the cycle in one pass over the grid: the kinematics and
/// cond(J_x) are computed once, the forces twice, with the crushing wrench `load` (one per
/// sample) and without it. Both series carry the same kinematic columns.
pub fn run_loaded_dynamics(
    input: &CycleInput,
    load: &[Wrench],
) -> Result<(DynamicsSeries, DynamicsSeries), EngineError> {
    check_wrench_count(input, load)?;
    let mut kinematics = KinematicsCollector::for_input(input);
    let (mut loaded, mut no_load) = (ForceCollector::new(input), ForceCollector::new(input));
    with_widest_lanes(
        #[inline(always)]
        || {
            for_each_batch(
                input,
                #[inline(always)]
                |batch, state, kin| {
                    let condition = kinematics.push(state, kin);
                    loaded.push(state, kin, condition, &batch_wrench(batch, Some(load)));
                    no_load.push(state, kin, condition, &Wrench::default());
                },
            )
        },
    )?;
    let kinematics = kinematics.finish()?;
    Ok((loaded.finish(kinematics.clone())?, no_load.finish(kinematics)?))
}

/// The batch's wrenches from one per sample (`None` = no load).
#[inline(always)]
fn batch_wrench(batch: &Batch, per_sample: Option<&[Wrench]>) -> Wrench<F64x4> {
    match per_sample {
        Some(w) => Wrench::gather(&batch.index.map(|k| &w[k])),
        None => Wrench::default(),
    }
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
