//! Kinematics of a whole cycle (MODEL.md §3): columns, extremes and warnings.

use super::{check_finite, CycleInput, EngineError, Warning, WarningCode};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::kinematics::{inverse_kinematics_into, Kinematics};
use crate::model::math::{ConditionTracker, CONDITION_CAP};
use crate::model::pose::{PoseState, POSE_COORDINATES};

/// Tracks where a per-sample condition holds: count, first/last time and the worst value.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Occurrences {
    pub(super) count: usize,
    pub(super) first: f64,
    pub(super) last: f64,
    pub(super) worst: f64,
    pub(super) worst_time: f64,
}

impl Occurrences {
    /// `worse(a, b)`: `a` is worse than `b`.
    pub(super) fn record(&mut self, t: f64, value: f64, worse: fn(f64, f64) -> bool) {
        if self.count == 0 {
            self.first = t;
            self.worst = value;
            self.worst_time = t;
        } else if worse(value, self.worst) {
            self.worst = value;
            self.worst_time = t;
        }
        self.last = t;
        self.count += 1;
    }

    /// The warning reporting these occurrences (count and first/last time).
    pub(super) fn warning(&self, code: WarningCode, leg: Option<usize>, message: String) -> Warning {
        Warning { code, message, leg, count: self.count, first_time: Some(self.first), last_time: Some(self.last) }
    }
}

/// One leg's kinematic time series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LegSeries {
    /// `l_i` (m).
    pub length: Vec<f64>,
    /// `l̇_i` (m/s).
    pub velocity: Vec<f64>,
    /// `l̈_i` (m/s²).
    pub acceleration: Vec<f64>,
}

/// Per-leg extremes of the kinematics, over all samples.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicsSummary {
    pub length_min: [f64; LEG_COUNT],
    pub length_max: [f64; LEG_COUNT],
    pub velocity_max_abs: [f64; LEG_COUNT],
    pub acceleration_max_abs: [f64; LEG_COUNT],
    /// `(max l − min l)/(l_max − l_min)`: share of the available stroke the cycle travels.
    pub stroke_used: [f64; LEG_COUNT],
    /// Smallest distance of the leg to either stroke end (m), negative when exceeded.
    pub stroke_margin: [f64; LEG_COUNT],
    pub jacobian_condition_max: f64,
    pub jacobian_condition_max_time: f64,
    /// Whole cycle within stroke and away from singularities.
    pub feasible: bool,
    pub warnings: Vec<Warning>,
}

/// Columnar kinematics of a cycle: one vector per quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicsSeries {
    pub t: Vec<f64>,
    /// Pose columns x, y, z (m), α, β, γ (rad).
    pub pose: [Vec<f64>; 6],
    pub legs: [LegSeries; LEG_COUNT],
    pub jacobian_condition: Vec<f64>,
    pub summary: KinematicsSummary,
}

/// Accumulates the kinematic columns sample by sample (pre-sized, no reallocation).
pub struct KinematicsCollector<'d> {
    design: &'d Design,
    max_condition: f64,
    t: Vec<f64>,
    pose: [Vec<f64>; 6],
    legs: [LegSeries; LEG_COUNT],
    condition: Vec<f64>,
    /// Warm start of cond(J_x) from the previous sample (cold on the first).
    condition_tracker: ConditionTracker,
    below_min: [Occurrences; LEG_COUNT],
    above_max: [Occurrences; LEG_COUNT],
    near_singular: Occurrences,
    singular_count: usize,
}

impl<'d> KinematicsCollector<'d> {
    /// A collector for the input's design, condition bound and grid.
    pub fn for_input(input: &'d CycleInput) -> Self {
        let (design, max_condition) = (&input.design, input.max_condition);
        let column = || Vec::with_capacity(input.time.count);
        let leg = || LegSeries { length: column(), velocity: column(), acceleration: column() };
        Self {
            design,
            max_condition,
            t: column(),
            pose: std::array::from_fn(|_| column()),
            legs: std::array::from_fn(|_| leg()),
            condition: column(),
            condition_tracker: ConditionTracker::new(),
            below_min: Default::default(),
            above_max: Default::default(),
            near_singular: Occurrences::default(),
            singular_count: 0,
        }
    }

    /// Record one sample; returns its `cond(J_x)`.
    pub fn push(&mut self, t: f64, state: &PoseState, kin: &Kinematics) -> f64 {
        let actuator = &self.design.actuator;
        self.t.push(t);
        for (column, q) in self.pose.iter_mut().zip(state.q.iter()) {
            column.push(*q);
        }
        for (i, (series, leg)) in self.legs.iter_mut().zip(kin.legs.iter()).enumerate() {
            series.length.push(leg.length);
            series.velocity.push(leg.velocity);
            series.acceleration.push(leg.acceleration);
            if leg.length < actuator.stroke_min {
                self.below_min[i].record(t, leg.length, |a, b| a < b);
            }
            if leg.length > actuator.stroke_max {
                self.above_max[i].record(t, leg.length, |a, b| a > b);
            }
        }
        // Same value as `kin.condition()` (exact σ_max/σ_min), warm-started from the previous sample.
        let condition = self.condition_tracker.condition(&kin.twist_jacobian);
        self.condition.push(condition);
        if condition > self.max_condition {
            self.near_singular.record(t, condition, |a, b| a > b);
        }
        if condition >= CONDITION_CAP {
            self.singular_count += 1;
        }
        condition
    }

    pub fn finish(self) -> Result<KinematicsSeries, EngineError> {
        if self.t.is_empty() || self.singular_count == self.t.len() {
            return Err(EngineError::Singular { max_condition: CONDITION_CAP });
        }
        for (k, column) in self.pose.iter().enumerate() {
            check_finite(&format!("pose.{}", POSE_COORDINATES[k]), column, &self.t)?;
        }
        for (i, leg) in self.legs.iter().enumerate() {
            check_finite(&format!("legs[{i}].length"), &leg.length, &self.t)?;
            check_finite(&format!("legs[{i}].velocity"), &leg.velocity, &self.t)?;
            check_finite(&format!("legs[{i}].acceleration"), &leg.acceleration, &self.t)?;
        }
        let actuator = &self.design.actuator;
        let extreme = |xs: &[f64], f: fn(f64, f64) -> f64, init: f64| xs.iter().copied().fold(init, f);
        let length_min = std::array::from_fn(|i| extreme(&self.legs[i].length, f64::min, f64::INFINITY));
        let length_max = std::array::from_fn(|i| extreme(&self.legs[i].length, f64::max, f64::NEG_INFINITY));
        let abs_max = |xs: &[f64]| xs.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let velocity_max_abs = std::array::from_fn(|i| abs_max(&self.legs[i].velocity));
        let acceleration_max_abs = std::array::from_fn(|i| abs_max(&self.legs[i].acceleration));
        let range = actuator.stroke_max - actuator.stroke_min;
        let stroke_used = std::array::from_fn(|i: usize| (length_max[i] - length_min[i]) / range);
        let stroke_margin = std::array::from_fn(|i: usize| {
            (length_min[i] - actuator.stroke_min).min(actuator.stroke_max - length_max[i])
        });
        let (worst_index, jacobian_condition_max) = self
            .condition
            .iter()
            .copied()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |best, (k, c)| if c > best.1 { (k, c) } else { best });

        let mut warnings = Vec::new();
        for i in 0..LEG_COUNT {
            let sides = [
                (&self.below_min[i], WarningCode::StrokeBelowMin, "shorter than the stroke minimum", actuator.stroke_min, "shortest"),
                (&self.above_max[i], WarningCode::StrokeAboveMax, "longer than the stroke maximum", actuator.stroke_max, "longest"),
            ];
            for (seen, code, what, bound, extreme) in sides.into_iter().filter(|side| side.0.count > 0) {
                let message = format!(
                    "leg {} is {what} {bound} m at {} samples from t = {} s to t = {} s; {extreme} {:.6} m at t = {} s",
                    i + 1, seen.count, seen.first, seen.last, seen.worst, seen.worst_time
                );
                warnings.push(seen.warning(code, Some(i), message));
            }
        }
        let ns = &self.near_singular;
        if ns.count > 0 {
            let message = format!(
                "near-singular pose (cond(J_x) > {:e}) at {} samples from t = {} s to t = {} s; worst {:.3e} at t = {} s: forces there are unreliable",
                self.max_condition, ns.count, ns.first, ns.last, ns.worst, ns.worst_time
            );
            warnings.push(ns.warning(WarningCode::NearSingular, None, message));
        }
        let feasible = warnings.is_empty();
        Ok(KinematicsSeries {
            summary: KinematicsSummary {
                length_min,
                length_max,
                velocity_max_abs,
                acceleration_max_abs,
                stroke_used,
                stroke_margin,
                jacobian_condition_max,
                jacobian_condition_max_time: self.t[worst_index],
                feasible,
                warnings,
            },
            t: self.t,
            pose: self.pose,
            legs: self.legs,
            jacobian_condition: self.condition,
        })
    }
}

/// Kinematics of the whole cycle (MODEL.md §3) on the request's time grid.
pub fn run_kinematics(input: &CycleInput) -> Result<KinematicsSeries, EngineError> {
    let mut collector = KinematicsCollector::for_input(input);
    for_each_sample(input, |_, t, state, kin| {
        collector.push(t, state, kin);
    })?;
    collector.finish()
}

/// Visit every sample of the request's grid, in order, as `(index, t, pose state, kinematics)`,
/// with one kinematics workspace reused throughout; every sample goes through
/// [`super::progress::sample`] (accounting and cooperative cancellation).
pub(super) fn for_each_sample(
    input: &CycleInput,
    mut visit: impl FnMut(usize, f64, &PoseState, &Kinematics),
) -> Result<(), EngineError> {
    let mut kin = Kinematics::default();
    for (k, t) in input.time.times().enumerate() {
        super::progress::sample(t)?;
        let state = input.trajectory.state(t);
        inverse_kinematics_into(&input.design, &state, &mut kin)
            .map_err(|d| EngineError::DegenerateLeg { t, leg: d.leg })?;
        visit(k, t, &state, &kin);
    }
    Ok(())
}
