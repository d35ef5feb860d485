//! Driving forces, power and no-load energy of a whole cycle (MODEL.md §4–5), built on the
//! kinematics collector: the kinematic columns are collected once, by [`KinematicsCollector`].

use std::ops::Range;

use serde::Serialize;
use utoipa::ToSchema;

use super::batches::{for_each_batch, Batch};
use super::blocks::{for_each_block, OutputSpec};
use super::columns::{self, ColumnPool, Steps};
use super::cycle::LoadResolution;
use super::fields::Field;
use super::kinematics::{KinematicsBlock, KinematicsReducer, Occurrences};
use super::{check_finite, CycleInput, EngineError, KinematicsCollector, KinematicsSeries, Warning, WarningCode};
use super::{KinematicsSummary, LegSeries, PoseSeries};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::dynamics::{inverse_dynamics_lanes, LegModel, Wrench};
use crate::model::energy::{ActuatorEnergy, EnergyIntegrator};
use crate::model::kinematics::Kinematics;
use crate::model::lane::{with_widest_lanes, F64x4, Lane, Mask4, BATCH};
use crate::model::math::Vec3;
use crate::model::pose::PoseState;
use crate::model::validation::ValidationError;

/// One leg's columns: the kinematics plus the actuator force and power.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct LegDynamics {
    #[serde(flatten)]
    pub kinematics: LegSeries,
    /// Actuator force f_i (N), positive = pushing (extending); 0 where `force_valid` is false.
    pub force: Vec<f64>,
    /// Actuator power P_i = f_i l̇_i (W), positive = the actuator delivers work.
    pub power: Vec<f64>,
}

/// No-load energy of the actuators over the analysed interval (MODEL.md §5), trapezoid rule on
/// the sample grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct NoLoadEnergy {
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

impl From<ActuatorEnergy> for NoLoadEnergy {
    /// The integrals of the model (which has no serde) under their answer names.
    fn from(e: ActuatorEnergy) -> Self {
        Self {
            no_load_net: e.net,
            no_load_motoring: e.motoring,
            no_load_braking: e.braking,
            no_load: e.drawn,
            regeneration_efficiency: e.regeneration_efficiency,
            integrated_time: e.integrated_time,
        }
    }
}

/// `energy` of a run without load under its answer names.
fn as_no_load<S: serde::Serializer>(energy: &Option<ActuatorEnergy>, serializer: S) -> Result<S::Ok, S::Error> {
    energy.map(NoLoadEnergy::from).serialize(serializer)
}

/// Kinematic extremes and warnings plus force and power extremes (arrays of six, leg 1 first),
/// over the samples that carry forces.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct DynamicsSummary {
    #[serde(flatten)]
    pub kinematics: KinematicsSummary,
    /// Smallest actuator force of each leg (N), over the samples with forces.
    pub force_min: [f64; LEG_COUNT],
    /// Largest actuator force of each leg (N).
    pub force_max: [f64; LEG_COUNT],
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
    pub leg_power_max: [f64; LEG_COUNT],
    /// True when no |f_i| exceeds `design.actuator.max_force` (always true without a rating).
    pub force_within_rating: bool,
    /// The azimuth discretisation error of the loaded peak force; with a `crushing.chamber`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub load_resolution: Option<LoadResolution>,
}

/// The columns of a force analysis: every array has one value per returned sample of `t`, and
/// is absent (empty) when `output.fields` leaves it out. The legs' columns depend on the analysis.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ForceColumns<L> {
    /// Sample times (s).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub t: Vec<f64>,
    #[serde(skip_serializing_if = "PoseSeries::is_empty")]
    pub pose: PoseSeries,
    /// Six legs, leg 1 first.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub legs: Vec<L>,
    /// Condition number of the twist Jacobian J_x per sample (dimensionless; clamped at 1/ε ≈ 4.5e15 when singular).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub jacobian_condition: Vec<f64>,
    /// True where forces were computed; false where cond(J_x) exceeds `max_jacobian_condition`
    /// (force and power are 0 there and the energy integrals skip those intervals).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub force_valid: Vec<bool>,
    /// Total actuator power P = Σ P_i (W); loaded when a cycle has a crushing section.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub power: Vec<f64>,
}

/// Driving forces of a cycle (the answer of `/v1/dynamics`): everything `/v1/kinematics`
/// returns plus forces, power and energy. A field is absent when `output.fields` leaves it out;
/// summary and energy cover every sample.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = DynamicsResponse)]
pub struct DynamicsSeries {
    #[serde(flatten)]
    pub columns: ForceColumns<LegDynamics>,
    // The actuators' work under the run's load (not a schema description): `/v1/dynamics` runs
    // without one and answers it as the no-load energy; a crushing cycle's loaded run carries its
    // loaded energy here.
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "as_no_load")]
    #[schema(nullable = false, value_type = Option<NoLoadEnergy>)]
    pub energy: Option<ActuatorEnergy>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub summary: Option<DynamicsSummary>,
    /// Warnings about the request itself (`unknown_field`: a field the service does not read),
    /// whatever `output.fields` asks; absent when there are none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<Warning>,
}

/// Accumulates forces and power of one block batch by batch, given each sample's `cond(J_x)`
/// from a [`KinematicsCollector`]: several force runs (loaded, no-load) can share one
/// kinematics pass.
struct ForceCollector<'d> {
    design: &'d Design,
    model: LegModel,
    gravity: Vec3,
    max_condition: f64,
    samples: usize,
    force: [Steps<F64x4>; LEG_COUNT],
    leg_power: [Steps<F64x4>; LEG_COUNT],
    power: Steps<F64x4>,
    valid: Steps<Mask4>,
    /// Some pose within the condition bound got no finite forces: they overflowed (MODEL.md §4;
    /// a regular `J_x` solves every finite right-hand side), which is not a singular pose.
    overflowed: bool,
}

/// One block's force columns, in time order.
struct ForceBlock {
    force: [Vec<f64>; LEG_COUNT],
    leg_power: [Vec<f64>; LEG_COUNT],
    power: Vec<f64>,
    valid: Vec<bool>,
    overflowed: bool,
}

impl<'d> ForceCollector<'d> {
    fn new(input: &'d CycleInput, samples: usize, pool: &ColumnPool) -> Self {
        let column = || pool.steps(samples.div_ceil(BATCH));
        Self {
            design: &input.design,
            model: input.leg_model,
            gravity: input.gravity,
            max_condition: input.max_condition,
            samples,
            force: std::array::from_fn(|_| column()),
            leg_power: std::array::from_fn(|_| column()),
            power: column(),
            valid: Steps::with_capacity(samples.div_ceil(BATCH)),
            overflowed: false,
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
        self.overflowed |= F64x4::any(F64x4::mask_and(within, F64x4::mask_not(forces.regular)));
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

    fn finish(self, pool: &ColumnPool) -> ForceBlock {
        let count = self.samples;
        ForceBlock {
            force: self.force.map(|c| c.into_column(count, pool)),
            leg_power: self.leg_power.map(|c| c.into_column(count, pool)),
            power: self.power.into_column(count, pool),
            valid: self.valid.into_column(count),
            overflowed: self.overflowed,
        }
    }
}

/// The force summary, warnings, energy and kept columns from the blocks fed in time order.
struct ForceReducer<'d> {
    design: &'d Design,
    max_condition: f64,
    regeneration_efficiency: f64,
    spec: OutputSpec,
    /// Keep the total power column (`power` or `power_no_load` of the spec).
    keep_power: bool,
    any_valid: bool,
    /// Some block's forces overflowed ([`ForceCollector::overflowed`]).
    overflowed: bool,
    non_finite: Option<EngineError>,
    last_time: f64,
    energy: EnergyIntegrator,
    force_min: [f64; LEG_COUNT],
    force_max: [f64; LEG_COUNT],
    leg_power_max: [f64; LEG_COUNT],
    /// Per leg: the largest |f| and the time of its first sample.
    leg_peak: [(f64, f64); LEG_COUNT],
    /// The largest total power and the time of its first sample.
    power_peak: (f64, f64),
    above_rating: [Occurrences; LEG_COUNT],
    omitted: Occurrences,
    force: [Vec<f64>; LEG_COUNT],
    leg_power: [Vec<f64>; LEG_COUNT],
    power: Vec<f64>,
    valid: Vec<bool>,
}

impl<'d> ForceReducer<'d> {
    fn new(input: &'d CycleInput, spec: &OutputSpec, keep_power: bool) -> Self {
        let start = input.time.start;
        Self {
            design: &input.design,
            max_condition: input.max_condition,
            regeneration_efficiency: input.regeneration_efficiency,
            spec: *spec,
            keep_power,
            any_valid: false,
            overflowed: false,
            non_finite: None,
            last_time: start,
            energy: EnergyIntegrator::default(),
            force_min: [f64::INFINITY; LEG_COUNT],
            force_max: [f64::NEG_INFINITY; LEG_COUNT],
            leg_power_max: [f64::NEG_INFINITY; LEG_COUNT],
            leg_peak: [(f64::NEG_INFINITY, start); LEG_COUNT],
            power_peak: (f64::NEG_INFINITY, start),
            above_rating: [Occurrences::default(); LEG_COUNT],
            omitted: Occurrences::default(),
            force: Default::default(),
            leg_power: Default::default(),
            power: Vec::new(),
            valid: Vec::new(),
        }
    }

    /// Reduce the next block; `kinematics` is the same block's kinematic columns. The columns
    /// not kept go back to `pool`.
    fn add(&mut self, block: ForceBlock, kinematics: &KinematicsBlock, pool: &ColumnPool) {
        let ForceBlock { force, leg_power, power, valid, overflowed } = block;
        let t = &kinematics.t;
        self.overflowed |= overflowed;
        self.any_valid |= valid.iter().any(|v| *v);
        if self.non_finite.is_none() {
            let columns = (0..LEG_COUNT)
                .flat_map(|i| [(format!("legs[{i}].force"), &force[i]), (format!("legs[{i}].power"), &leg_power[i])])
                .chain([("power".to_string(), &power)]);
            self.non_finite = columns.map(|(name, c)| check_finite(&name, c, t)).find_map(Result::err);
        }
        self.last_time = t.last().copied().unwrap_or(self.last_time);
        self.energy.add(t, &valid, &leg_power);
        let rating = self.design.actuator.max_force.unwrap_or(f64::INFINITY);
        for i in 0..LEG_COUNT {
            let (lo, hi) = (columns::min_where(&force[i], &valid), columns::max_where(&force[i], &valid));
            self.force_min[i] = self.force_min[i].min(lo);
            self.force_max[i] = self.force_max[i].max(hi);
            self.leg_power_max[i] = self.leg_power_max[i].max(columns::max_where(&leg_power[i], &valid));
            let peak = columns::max_abs_where(&force[i], &valid);
            if peak > self.leg_peak[i].0 {
                let k = columns::first_index_of(&force[i], &valid, peak, f64::abs).unwrap_or(0);
                self.leg_peak[i] = (peak, t[k]);
            }
            // The scan only runs when an extreme shows there is something to report.
            if lo.abs().max(hi.abs()) > rating {
                let f = &force[i];
                let seen =
                    Occurrences::scan(t, |k| (valid[k] && f[k].abs() > rating).then_some(f[k].abs()), |a, b| a > b);
                self.above_rating[i] = self.above_rating[i].then(seen, |a, b| a > b);
            }
        }
        let peak = columns::max_where(&power, &valid);
        if peak > self.power_peak.0 {
            let k = columns::first_index_of(&power, &valid, peak, |p| p).unwrap_or(0);
            self.power_peak = (peak, t[k]);
        }
        if !valid.iter().all(|v| *v) {
            let condition = &kinematics.condition;
            let seen = Occurrences::scan(t, |k| (!valid[k]).then_some(condition[k]), |a, b| a > b);
            self.omitted = self.omitted.then(seen, |a, b| a > b);
        }
        let (spec, start) = (self.spec, kinematics.start);
        for (kept, column) in self.force.iter_mut().zip(force).chain(self.leg_power.iter_mut().zip(leg_power)) {
            spec.keep_column(spec.wants(Field::Legs), kept, column, start, pool);
        }
        spec.keep_column(self.keep_power, &mut self.power, power, start, pool);
        if spec.wants(Field::ForceValid) {
            let _ = spec.keep(&mut self.valid, valid, start);
        }
    }

    /// The largest |f_i| over all legs and samples so far (N).
    fn force_peak(&self) -> f64 {
        self.leg_peak.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
    }

    /// The dynamics series over `kinematics` (the reduced kinematics of the same samples); the
    /// dynamics warnings are appended to its summary's.
    fn finish(
        self,
        (kinematics, mut kinematics_summary): (KinematicsSeries, KinematicsSummary),
    ) -> Result<DynamicsSeries, EngineError> {
        if self.overflowed {
            return Err(EngineError::NonFinite { quantity: "legs.force".to_string(), t: None });
        }
        if !self.any_valid {
            return Err(EngineError::Singular { max_condition: self.max_condition });
        }
        if let Some(e) = self.non_finite {
            return Err(e);
        }
        let energy = self.energy.finish(self.regeneration_efficiency);
        let integrals = [energy.net, energy.motoring, energy.braking, energy.drawn];
        check_finite("energy", &integrals, &[self.last_time])?;
        // The largest |f| over all legs, at its earliest sample (on ties there, the lowest leg).
        let force_peak = self.force_peak();
        let (force_peak_time, force_peak_leg) = (0..LEG_COUNT)
            .filter(|&i| self.leg_peak[i].0 == force_peak)
            .map(|i| (self.leg_peak[i].1, i))
            .fold(None, |best: Option<(f64, usize)>, c| match best {
                Some(b) if b.0 <= c.0 => Some(b),
                _ => Some(c),
            })
            .unwrap_or((0.0, 0));

        let KinematicsSeries { t, pose, legs, jacobian_condition, .. } = kinematics;
        let warnings = &mut kinematics_summary.warnings;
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
            kinematics: kinematics_summary,
            force_min: self.force_min,
            force_max: self.force_max,
            force_peak_abs: force_peak,
            // Legs are numbered 1–6 in answers.
            force_peak_leg: force_peak_leg + 1,
            force_peak_time,
            power_peak: self.power_peak.0,
            power_peak_time: self.power_peak.1,
            leg_power_max: self.leg_power_max,
            force_within_rating: self.above_rating.iter().all(|o| o.count == 0),
            load_resolution: None,
        };
        let legs = legs.into_iter().zip(self.force.into_iter().zip(self.leg_power));
        Ok(DynamicsSeries {
            columns: ForceColumns {
                t,
                pose,
                legs: legs.map(|(kinematics, (force, power))| LegDynamics { kinematics, force, power }).collect(),
                jacobian_condition,
                force_valid: self.valid,
                power: self.power,
            },
            energy: self.spec.wants(Field::Energy).then_some(energy),
            summary: self.spec.wants(Field::Summary).then_some(summary),
            warnings: Vec::new(),
        })
    }
}

/// Dynamics of the whole cycle on the request's grid, block by block, keeping the series `spec`
/// selects. `external` is the wrench on the mantle per sample (one per time sample, e.g. the
/// crushing load of MODEL.md §7); `None` = no load.
pub fn run_dynamics(
    input: &CycleInput,
    external: Option<&[Wrench]>,
    spec: &OutputSpec,
) -> Result<DynamicsSeries, EngineError> {
    if let Some(w) = external {
        check_wrench_count(input, w)?;
    }
    let ([forces], []) = run_force_passes(input, [external], [spec.wants(Field::Power)], [], spec)?;
    Ok(forces)
}

/// Loaded and no-load dynamics of the cycle in one pass over the grid: the kinematics and
/// cond(J_x) are computed once, the forces twice, with the crushing wrench `load` (one per
/// sample) and without it. Both series carry the same kinematic columns; the no-load one keeps
/// its total power as `spec.wants(Field::PowerNoLoad)` says.
pub fn run_loaded_dynamics(
    input: &CycleInput,
    load: &[Wrench],
    spec: &OutputSpec,
) -> Result<(DynamicsSeries, DynamicsSeries), EngineError> {
    check_wrench_count(input, load)?;
    let ([loaded, no_load], []) = run_force_passes(
        input,
        [Some(load), None],
        [spec.wants(Field::Power), spec.wants(Field::PowerNoLoad)],
        [],
        spec,
    )?;
    Ok((loaded, no_load))
}

/// [`run_loaded_dynamics`] and the largest |f_i| (N) under each of two more wrench series
/// `reference` (the crushing load at half and a quarter of the sectors, for the azimuth error of
/// the peak, MODEL.md §7): force runs in the same pass that keep nothing but their peak.
pub fn run_loaded_dynamics_with_reference(
    input: &CycleInput,
    load: &[Wrench],
    reference: [&[Wrench]; 2],
    spec: &OutputSpec,
) -> Result<(DynamicsSeries, DynamicsSeries, [f64; 2]), EngineError> {
    check_wrench_count(input, load)?;
    for r in reference {
        check_wrench_count(input, r)?;
    }
    let ([loaded, no_load], peaks) = run_force_passes(
        input,
        [Some(load), None],
        [spec.wants(Field::Power), spec.wants(Field::PowerNoLoad)],
        reference,
        spec,
    )?;
    Ok((loaded, no_load, peaks))
}

/// The grid block by block: the kinematics and cond(J_x) once per sample, then `N` force runs,
/// run `i` under the wrenches `external[i]` (one per sample; `None` = no load), keeping its total
/// power where `keep_power[i]`. Every run carries the same kinematic columns. The `R` runs under
/// `reference[j]` keep only their largest |f_i| (N), returned beside.
fn run_force_passes<const N: usize, const R: usize>(
    input: &CycleInput,
    external: [Option<&[Wrench]>; N],
    keep_power: [bool; N],
    reference: [&[Wrench]; R],
    spec: &OutputSpec,
) -> Result<([DynamicsSeries; N], [f64; R]), EngineError> {
    let mut kinematics = KinematicsReducer::new(input, spec);
    let mut forces = keep_power.map(|keep| ForceReducer::new(input, spec, keep));
    let peak_only = OutputSpec::NONE;
    let mut references = reference.map(|_| ForceReducer::new(input, &peak_only, false));
    let compute = |samples: Range<usize>, pool: &ColumnPool| {
        let mut kin_block = KinematicsCollector::for_block(input, samples.clone(), pool);
        let mut force_blocks: [ForceCollector; N] =
            std::array::from_fn(|_| ForceCollector::new(input, samples.len(), pool));
        let mut reference_blocks: [ForceCollector; R] =
            std::array::from_fn(|_| ForceCollector::new(input, samples.len(), pool));
        with_widest_lanes(
            #[inline(always)]
            || {
                for_each_batch(
                    input,
                    samples.clone(),
                    #[inline(always)]
                    |batch, state, kin| {
                        let condition = kin_block.push(state, kin);
                        for (block, external) in force_blocks.iter_mut().zip(external) {
                            block.push(state, kin, condition, &batch_wrench(batch, external));
                        }
                        for (block, external) in reference_blocks.iter_mut().zip(reference) {
                            block.push(state, kin, condition, &batch_wrench(batch, Some(external)));
                        }
                    },
                )
            },
        )?;
        Ok((
            kin_block.finish(pool),
            force_blocks.map(|block| block.finish(pool)),
            reference_blocks.map(|block| block.finish(pool)),
        ))
    };
    for_each_block(input.time.count, compute, |(kin_block, force_blocks, reference_blocks), pool| {
        for (reducer, block) in forces.iter_mut().zip(force_blocks) {
            reducer.add(block, &kin_block, pool);
        }
        for (reducer, block) in references.iter_mut().zip(reference_blocks) {
            reducer.add(block, &kin_block, pool);
        }
        kinematics.add(kin_block, pool);
    })?;
    let kinematics = kinematics.finish()?;
    // Every run but the last gets a copy of the kinematic columns; the last takes them.
    let mut series = Vec::with_capacity(N);
    let mut reducers = forces.into_iter();
    let last = reducers.next_back();
    for reducer in reducers {
        series.push(reducer.finish(kinematics.clone())?);
    }
    if let Some(reducer) = last {
        series.push(reducer.finish(kinematics)?);
    }
    let series = series.try_into().unwrap_or_else(|_| unreachable!("one series per force run"));
    Ok((series, references.map(|r| r.force_peak())))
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
