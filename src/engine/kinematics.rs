//! Kinematics of a whole cycle (MODEL.md §3): columns, extremes and warnings.

use super::columns::{self, Steps};
use super::{check_finite, CycleInput, EngineError, Warning, WarningCode};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::kinematics::{inverse_kinematics, inverse_kinematics_into, Kinematics};
use crate::model::lane::{with_widest_lanes, F64x4, BATCH};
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
    /// The samples `k`, in time order, where `value(k)` is `Some`, with `t` the sample times;
    /// `worse(a, b)`: `a` is worse than `b` (ties keep the earliest).
    pub(super) fn scan(t: &[f64], value: impl Fn(usize) -> Option<f64>, worse: fn(f64, f64) -> bool) -> Self {
        let mut seen = Occurrences::default();
        for (k, &tk) in t.iter().enumerate() {
            let Some(v) = value(k) else { continue };
            if seen.count == 0 {
                (seen.first, seen.worst, seen.worst_time) = (tk, v, tk);
            } else if worse(v, seen.worst) {
                (seen.worst, seen.worst_time) = (v, tk);
            }
            seen.last = tk;
            seen.count += 1;
        }
        seen
    }

    /// The warning reporting these occurrences (count and first/last time).
    pub(super) fn warning(&self, code: WarningCode, leg: Option<usize>, message: String) -> Warning {
        let (first_time, last_time) = (Some(self.first), Some(self.last));
        // Legs are numbered 1–6 in warnings.
        Warning { code, message, leg: leg.map(|i| i + 1), count: self.count, first_time, last_time, items: Vec::new() }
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

/// The kinematic columns of a cycle, appended batch by batch ([`for_each_batch`]) and put in
/// time order by [`Self::finish`]; extremes and warnings come from the finished columns.
pub struct KinematicsCollector<'d> {
    design: &'d Design,
    max_condition: f64,
    t: Vec<f64>,
    pose: [Steps<F64x4>; 6],
    /// Per leg: length, velocity, acceleration.
    legs: [[Steps<F64x4>; 3]; LEG_COUNT],
    condition: Steps<F64x4>,
    /// Warm start of cond(J_x) from the previous sample of the same lane (cold on its first).
    condition_tracker: ConditionTracker<F64x4>,
}

impl<'d> KinematicsCollector<'d> {
    /// A collector for the input's design, condition bound and grid.
    pub fn for_input(input: &'d CycleInput) -> Self {
        let (design, max_condition) = (&input.design, input.max_condition);
        let column = || Steps::with_capacity(input.time.count.div_ceil(BATCH));
        Self {
            design,
            max_condition,
            t: input.time.times().collect(),
            pose: std::array::from_fn(|_| column()),
            legs: std::array::from_fn(|_| std::array::from_fn(|_| column())),
            condition: column(),
            condition_tracker: ConditionTracker::new(),
        }
    }

    /// Record the next batch of [`for_each_batch`] (every lane: the repeats past the end of the
    /// grid are dropped by [`Self::finish`]); returns its lanes' `cond(J_x)`.
    #[inline(always)]
    pub fn push(&mut self, state: &PoseState<F64x4>, kin: &Kinematics<F64x4>) -> F64x4 {
        // Exact σ_max/σ_min (as `Kinematics::condition`), warm-started from each lane's previous sample.
        let condition = self.condition_tracker.condition(&kin.twist_jacobian);
        for (column, q) in self.pose.iter_mut().zip(state.q.iter()) {
            column.push(*q);
        }
        for (series, leg) in self.legs.iter_mut().zip(kin.legs.iter()) {
            series[0].push(leg.length);
            series[1].push(leg.velocity);
            series[2].push(leg.acceleration);
        }
        self.condition.push(condition);
        condition
    }

    pub fn finish(self) -> Result<KinematicsSeries, EngineError> {
        let count = self.t.len();
        let pose = self.pose.map(|c| c.into_column(count));
        let legs = self.legs.map(|[length, velocity, acceleration]| LegSeries {
            length: length.into_column(count),
            velocity: velocity.into_column(count),
            acceleration: acceleration.into_column(count),
        });
        let condition = self.condition.into_column(count);
        if condition.iter().all(|c| *c >= CONDITION_CAP) {
            return Err(EngineError::Singular { max_condition: CONDITION_CAP });
        }
        for (k, column) in pose.iter().enumerate() {
            check_finite(&format!("pose.{}", POSE_COORDINATES[k]), column, &self.t)?;
        }
        for (i, leg) in legs.iter().enumerate() {
            check_finite(&format!("legs[{i}].length"), &leg.length, &self.t)?;
            check_finite(&format!("legs[{i}].velocity"), &leg.velocity, &self.t)?;
            check_finite(&format!("legs[{i}].acceleration"), &leg.acceleration, &self.t)?;
        }
        let actuator = &self.design.actuator;
        let length_min = std::array::from_fn(|i| columns::min(&legs[i].length));
        let length_max = std::array::from_fn(|i| columns::max(&legs[i].length));
        let velocity_max_abs = std::array::from_fn(|i| columns::max_abs(&legs[i].velocity));
        let acceleration_max_abs = std::array::from_fn(|i| columns::max_abs(&legs[i].acceleration));
        let range = actuator.stroke_max - actuator.stroke_min;
        let stroke_used = std::array::from_fn(|i: usize| (length_max[i] - length_min[i]) / range);
        let stroke_margin = std::array::from_fn(|i: usize| {
            (length_min[i] - actuator.stroke_min).min(actuator.stroke_max - length_max[i])
        });
        let jacobian_condition_max = columns::max(&condition);
        let worst_index = condition.iter().position(|c| *c == jacobian_condition_max).unwrap_or(0);

        let mut warnings = Vec::new();
        for i in 0..LEG_COUNT {
            let length = &legs[i].length;
            // The scans only run when the extremes show there is something to report.
            let below_min = if length_min[i] < actuator.stroke_min {
                Occurrences::scan(&self.t, |k| (length[k] < actuator.stroke_min).then_some(length[k]), |a, b| a < b)
            } else {
                Occurrences::default()
            };
            let above_max = if length_max[i] > actuator.stroke_max {
                Occurrences::scan(&self.t, |k| (length[k] > actuator.stroke_max).then_some(length[k]), |a, b| a > b)
            } else {
                Occurrences::default()
            };
            let sides = [
                (
                    &below_min,
                    WarningCode::StrokeBelowMin,
                    "shorter than the stroke minimum",
                    actuator.stroke_min,
                    "shortest",
                ),
                (
                    &above_max,
                    WarningCode::StrokeAboveMax,
                    "longer than the stroke maximum",
                    actuator.stroke_max,
                    "longest",
                ),
            ];
            for (seen, code, what, bound, extreme) in sides.into_iter().filter(|side| side.0.count > 0) {
                let message =
                    format!(
                    "leg {} is {what} {bound} m at {} samples from t = {} s to t = {} s; {extreme} {:.6} m at t = {} s",
                    i + 1, seen.count, seen.first, seen.last, seen.worst, seen.worst_time
                );
                warnings.push(seen.warning(code, Some(i), message));
            }
        }
        let ns = &if jacobian_condition_max > self.max_condition {
            Occurrences::scan(&self.t, |k| (condition[k] > self.max_condition).then_some(condition[k]), |a, b| a > b)
        } else {
            Occurrences::default()
        };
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
            pose,
            legs,
            jacobian_condition: condition,
        })
    }
}

/// Kinematics of the whole cycle (MODEL.md §3) on the request's time grid.
pub fn run_kinematics(input: &CycleInput) -> Result<KinematicsSeries, EngineError> {
    let mut collector = KinematicsCollector::for_input(input);
    with_widest_lanes(
        #[inline(always)]
        || {
            for_each_batch(
                input,
                #[inline(always)]
                |_, state, kin| {
                    collector.push(state, kin);
                },
            )
        },
    )?;
    collector.finish()
}

/// [`BATCH`] samples of the grid computed in lockstep (one lane each).
///
/// Lane `j` walks the `j`-th of [`BATCH`] contiguous runs of the grid, so each lane's samples
/// are one step apart (the cond(J_x) warm start stays warm). Past the end of the grid a lane
/// repeats the last sample and is inactive: its results are not recorded.
#[derive(Debug, Clone, Copy)]
pub struct Batch {
    /// Sample index of each lane.
    pub index: [usize; BATCH],
    /// The lane holds a sample of its own (not a repeat past the end of the grid).
    pub active: [bool; BATCH],
}

impl Batch {
    /// Step `step` of a grid of `count` samples walked in runs of `run` samples.
    #[inline(always)]
    fn at(step: usize, run: usize, count: usize) -> Self {
        let own = |j: usize| j * run + step;
        Self { index: std::array::from_fn(|j| own(j).min(count - 1)), active: std::array::from_fn(|j| own(j) < count) }
    }

    /// `(lane, sample index)` of the active lanes.
    #[inline(always)]
    pub fn samples(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..BATCH).filter(|j| self.active[*j]).map(|j| (j, self.index[j]))
    }
}

/// Visit every sample of the request's grid once, [`BATCH`] at a time in lockstep, as
/// `(batch, pose states, kinematics)`, with one kinematics workspace reused throughout; every
/// sample goes through [`super::progress::samples`] (accounting and cooperative cancellation).
#[inline(always)]
pub(super) fn for_each_batch(
    input: &CycleInput,
    mut visit: impl FnMut(&Batch, &PoseState<F64x4>, &Kinematics<F64x4>),
) -> Result<(), EngineError> {
    let count = input.time.count;
    let run = count.div_ceil(BATCH);
    let mut kin = Kinematics::<F64x4>::default();
    for step in 0..run {
        let batch = Batch::at(step, run, count);
        let t = batch.index.map(|k| input.time.time(k));
        super::progress::samples(batch.samples().count() as u64, t[0])?;
        let state = input.trajectory.state_batch(F64x4(t));
        if inverse_kinematics_into(&input.design, &state, &mut kin).is_err() {
            return Err(first_degenerate_leg(input));
        }
        visit(&batch, &state, &kin);
    }
    Ok(())
}

/// The earliest sample with a degenerate leg, in time order (the lanes of a batch are not).
fn first_degenerate_leg(input: &CycleInput) -> EngineError {
    input
        .time
        .times()
        .find_map(|t| inverse_kinematics(&input.design, &input.trajectory.state(t)).err().map(|d| (t, d.leg)))
        .map_or(EngineError::DegenerateLeg { t: input.time.start, leg: 0 }, |(t, leg)| EngineError::DegenerateLeg {
            t,
            leg,
        })
}
