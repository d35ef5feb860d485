//! Kinematics of a whole cycle (MODEL.md §3): columns, extremes and warnings.

use std::ops::Range;

use serde::Serialize;
use utoipa::ToSchema;

use super::batches::for_each_batch;
use super::blocks::{for_each_block, OutputSpec};
use super::columns::{self, ColumnPool, Steps};
use super::fields::Field;
use super::{check_finite, CycleInput, EngineError, PoseSeries, Warning, WarningCode};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::kinematics::Kinematics;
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

    /// These occurrences followed by `later` ones (from samples after all of these).
    pub(super) fn then(self, later: Self, worse: fn(f64, f64) -> bool) -> Self {
        if later.count == 0 {
            return self;
        }
        if self.count == 0 {
            return later;
        }
        let (worst, worst_time) = if worse(later.worst, self.worst) {
            (later.worst, later.worst_time)
        } else {
            (self.worst, self.worst_time)
        };
        Self { count: self.count + later.count, first: self.first, last: later.last, worst, worst_time }
    }

    /// The warning reporting these occurrences (count and first/last time).
    pub(super) fn warning(&self, code: WarningCode, leg: Option<usize>, message: String) -> Warning {
        let (first_time, last_time) = (Some(self.first), Some(self.last));
        // Legs are numbered 1–6 in warnings.
        Warning { code, message, leg: leg.map(|i| i + 1), count: self.count, first_time, last_time, items: Vec::new() }
    }
}

/// One leg's kinematic columns.
#[derive(Debug, Clone, Default, PartialEq, Serialize, ToSchema)]
#[schema(as = LegKinematics)]
pub struct LegSeries {
    /// Leg length l_i between the joint centres (m).
    pub length: Vec<f64>,
    /// Extension rate l̇_i (m/s), positive = extending.
    pub velocity: Vec<f64>,
    /// Extension acceleration l̈_i (m/s²).
    pub acceleration: Vec<f64>,
}

/// Per-leg extremes (arrays of six, leg 1 first) and warnings, over all samples.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct KinematicsSummary {
    /// Shortest length of each leg over the cycle (m).
    pub length_min: [f64; LEG_COUNT],
    /// Longest length of each leg over the cycle (m).
    pub length_max: [f64; LEG_COUNT],
    /// Largest |l̇_i| of each leg (m/s).
    pub velocity_max_abs: [f64; LEG_COUNT],
    /// Largest |l̈_i| of each leg (m/s²).
    pub acceleration_max_abs: [f64; LEG_COUNT],
    /// Share of the available stroke each leg travels, (max l − min l)/(l_max − l_min) (dimensionless, 1 = all of it).
    pub stroke_used: [f64; LEG_COUNT],
    /// Smallest distance of each leg to either stroke end (m); negative where the stroke is exceeded.
    pub stroke_margin: [f64; LEG_COUNT],
    /// Worst Jacobian condition number cond(J_x) over the cycle (dimensionless).
    pub jacobian_condition_max: f64,
    /// Time of the worst condition number (s).
    pub jacobian_condition_max_time: f64,
    /// The pose (x, y, z in m; α, β, γ in rad) at `jacobian_condition_max_time`.
    #[serde(skip)]
    pub jacobian_condition_max_pose: [f64; 6],
    /// Samples analysed (all of them, whatever the series keep).
    #[serde(skip)]
    pub samples: usize,
    /// True when every sample is inside the stroke and below the condition bound.
    pub feasible: bool,
    /// Stroke, singularity and request warnings.
    pub warnings: Vec<Warning>,
}

/// Kinematics of a cycle, columnar (the answer of `/v1/kinematics`): every array has one value
/// per returned sample of `t`. A field is absent when `output.fields` leaves it out (all are
/// returned by default); the summary covers every sample.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = KinematicsResponse)]
pub struct KinematicsSeries {
    /// Sample times (s).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub t: Vec<f64>,
    #[serde(skip_serializing_if = "PoseSeries::is_empty")]
    pub pose: PoseSeries,
    /// Six legs, leg 1 first.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub legs: Vec<LegSeries>,
    /// Condition number of the twist Jacobian J_x per sample (dimensionless; clamped at 1/ε ≈ 4.5e15 when singular).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub jacobian_condition: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub summary: Option<KinematicsSummary>,
    /// Warnings about the request itself (`unknown_field`: a field the service does not read),
    /// whatever `output.fields` asks; absent when there are none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<Warning>,
}

/// The kinematic columns of one block of the grid, appended batch by batch ([`for_each_batch`])
/// and put in time order by [`Self::finish`].
pub struct KinematicsCollector {
    samples: Range<usize>,
    t: Vec<f64>,
    pose: [Steps<F64x4>; 6],
    /// Per leg: length, velocity, acceleration.
    legs: [[Steps<F64x4>; 3]; LEG_COUNT],
    condition: Steps<F64x4>,
    /// Warm start of cond(J_x) from the previous sample of the same lane (cold on its first).
    condition_tracker: ConditionTracker<F64x4>,
}

/// One block's kinematic columns, in time order.
pub(super) struct KinematicsBlock {
    /// Grid index of the first sample.
    pub(super) start: usize,
    pub(super) t: Vec<f64>,
    pub(super) pose: [Vec<f64>; 6],
    pub(super) legs: [LegSeries; LEG_COUNT],
    pub(super) condition: Vec<f64>,
}

impl KinematicsCollector {
    /// A collector for the samples `samples` of the input's grid, its columns from `pool`.
    pub(super) fn for_block(input: &CycleInput, samples: Range<usize>, pool: &ColumnPool) -> Self {
        let steps = samples.len().div_ceil(BATCH);
        let column = || pool.steps(steps);
        let mut t = pool.column(samples.len());
        t.extend(samples.clone().map(|k| input.time.time(k)));
        Self {
            t,
            samples,
            pose: std::array::from_fn(|_| column()),
            legs: std::array::from_fn(|_| std::array::from_fn(|_| column())),
            condition: column(),
            condition_tracker: ConditionTracker::new(),
        }
    }

    /// Record the next batch of [`for_each_batch`] (every lane: the repeats past the end of the
    /// block are dropped by [`Self::finish`]); returns its lanes' `cond(J_x)`.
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

    pub(super) fn finish(self, pool: &ColumnPool) -> KinematicsBlock {
        let count = self.samples.len();
        KinematicsBlock {
            start: self.samples.start,
            t: self.t,
            pose: self.pose.map(|c| c.into_column(count, pool)),
            legs: self.legs.map(|[length, velocity, acceleration]| LegSeries {
                length: length.into_column(count, pool),
                velocity: velocity.into_column(count, pool),
                acceleration: acceleration.into_column(count, pool),
            }),
            condition: self.condition.into_column(count, pool),
        }
    }
}

/// The kinematics summary and the kept series, from the blocks fed in time order: extremes are
/// exact whatever the blocking, occurrences keep the earliest sample on ties.
pub(super) struct KinematicsReducer<'d> {
    design: &'d Design,
    max_condition: f64,
    spec: OutputSpec,
    samples: usize,
    length_min: [f64; LEG_COUNT],
    length_max: [f64; LEG_COUNT],
    velocity_max_abs: [f64; LEG_COUNT],
    acceleration_max_abs: [f64; LEG_COUNT],
    condition_max: f64,
    condition_max_time: f64,
    condition_max_pose: [f64; 6],
    /// Every sample so far at the numerical cap of cond(J_x).
    all_capped: bool,
    /// The first non-finite column found (reported after the all-singular case, as one pass would).
    non_finite: Option<EngineError>,
    below_min: [Occurrences; LEG_COUNT],
    above_max: [Occurrences; LEG_COUNT],
    near_singular: Occurrences,
    kept: KinematicsSeriesColumns,
}

/// The kept columns of [`KinematicsSeries`].
#[derive(Default)]
struct KinematicsSeriesColumns {
    t: Vec<f64>,
    pose: [Vec<f64>; 6],
    legs: [LegSeries; LEG_COUNT],
    condition: Vec<f64>,
}

impl<'d> KinematicsReducer<'d> {
    pub(super) fn new(input: &'d CycleInput, spec: &OutputSpec) -> Self {
        Self {
            design: &input.design,
            max_condition: input.max_condition,
            spec: *spec,
            samples: 0,
            length_min: [f64::INFINITY; LEG_COUNT],
            length_max: [f64::NEG_INFINITY; LEG_COUNT],
            velocity_max_abs: [0.0; LEG_COUNT],
            acceleration_max_abs: [0.0; LEG_COUNT],
            condition_max: f64::NEG_INFINITY,
            condition_max_time: input.time.start,
            condition_max_pose: [0.0; 6],
            all_capped: true,
            non_finite: None,
            below_min: [Occurrences::default(); LEG_COUNT],
            above_max: [Occurrences::default(); LEG_COUNT],
            near_singular: Occurrences::default(),
            kept: KinematicsSeriesColumns::default(),
        }
    }

    /// Reduce the next block (the one after those fed before) and keep what the spec returns;
    /// the other columns go back to `pool`.
    pub(super) fn add(&mut self, block: KinematicsBlock, pool: &ColumnPool) {
        let KinematicsBlock { start, t, pose, legs, condition } = block;
        self.samples += t.len();
        self.all_capped &= condition.iter().all(|c| *c >= CONDITION_CAP);
        if self.non_finite.is_none() {
            let columns = pose.iter().enumerate().map(|(k, c)| (format!("pose.{}", POSE_COORDINATES[k]), c)).chain(
                legs.iter().enumerate().flat_map(|(i, leg)| {
                    [
                        (format!("legs[{i}].length"), &leg.length),
                        (format!("legs[{i}].velocity"), &leg.velocity),
                        (format!("legs[{i}].acceleration"), &leg.acceleration),
                    ]
                }),
            );
            self.non_finite = columns.map(|(name, c)| check_finite(&name, c, &t)).find_map(Result::err);
        }
        let actuator = &self.design.actuator;
        for (i, leg) in legs.iter().enumerate() {
            let (lo, hi) = (columns::min(&leg.length), columns::max(&leg.length));
            self.length_min[i] = self.length_min[i].min(lo);
            self.length_max[i] = self.length_max[i].max(hi);
            self.velocity_max_abs[i] = self.velocity_max_abs[i].max(columns::max_abs(&leg.velocity));
            self.acceleration_max_abs[i] = self.acceleration_max_abs[i].max(columns::max_abs(&leg.acceleration));
            let length = &leg.length;
            // The scans only run when the extremes show there is something to report.
            if lo < actuator.stroke_min {
                let seen =
                    Occurrences::scan(&t, |k| (length[k] < actuator.stroke_min).then_some(length[k]), |a, b| a < b);
                self.below_min[i] = self.below_min[i].then(seen, |a, b| a < b);
            }
            if hi > actuator.stroke_max {
                let seen =
                    Occurrences::scan(&t, |k| (length[k] > actuator.stroke_max).then_some(length[k]), |a, b| a > b);
                self.above_max[i] = self.above_max[i].then(seen, |a, b| a > b);
            }
        }
        let worst = columns::max(&condition);
        if worst > self.condition_max {
            let k = condition.iter().position(|c| *c == worst).unwrap_or(0);
            self.condition_max = worst;
            self.condition_max_time = t[k];
            self.condition_max_pose = std::array::from_fn(|j| pose[j][k]);
        }
        if worst > self.max_condition {
            let limit = self.max_condition;
            let seen = Occurrences::scan(&t, |k| (condition[k] > limit).then_some(condition[k]), |a, b| a > b);
            self.near_singular = self.near_singular.then(seen, |a, b| a > b);
        }
        let (spec, kept) = (self.spec, &mut self.kept);
        spec.keep_column(spec.wants(Field::T), &mut kept.t, t, start, pool);
        for (kept, column) in kept.pose.iter_mut().zip(pose) {
            spec.keep_column(spec.wants(Field::Pose), kept, column, start, pool);
        }
        for (kept, leg) in kept.legs.iter_mut().zip(legs) {
            spec.keep_column(spec.wants(Field::Legs), &mut kept.length, leg.length, start, pool);
            spec.keep_column(spec.wants(Field::Legs), &mut kept.velocity, leg.velocity, start, pool);
            spec.keep_column(spec.wants(Field::Legs), &mut kept.acceleration, leg.acceleration, start, pool);
        }
        spec.keep_column(spec.wants(Field::JacobianCondition), &mut kept.condition, condition, start, pool);
    }

    /// The kept series (without their summary) and the summary.
    pub(super) fn finish(self) -> Result<(KinematicsSeries, KinematicsSummary), EngineError> {
        if self.all_capped {
            return Err(EngineError::Singular { max_condition: CONDITION_CAP });
        }
        if let Some(e) = self.non_finite {
            return Err(e);
        }
        let actuator = &self.design.actuator;
        let (length_min, length_max) = (self.length_min, self.length_max);
        let range = actuator.stroke_max - actuator.stroke_min;
        let stroke_used = std::array::from_fn(|i: usize| (length_max[i] - length_min[i]) / range);
        let stroke_margin = std::array::from_fn(|i: usize| {
            (length_min[i] - actuator.stroke_min).min(actuator.stroke_max - length_max[i])
        });
        let mut warnings = Vec::new();
        for i in 0..LEG_COUNT {
            let sides = [
                (
                    &self.below_min[i],
                    WarningCode::StrokeBelowMin,
                    "shorter than the stroke minimum",
                    actuator.stroke_min,
                    "shortest",
                ),
                (
                    &self.above_max[i],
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
        let ns = &self.near_singular;
        if ns.count > 0 {
            let message = format!(
                "near-singular pose (cond(J_x) > {:e}) at {} samples from t = {} s to t = {} s; worst {:.3e} at t = {} s: forces there are unreliable",
                self.max_condition, ns.count, ns.first, ns.last, ns.worst, ns.worst_time
            );
            warnings.push(ns.warning(WarningCode::NearSingular, None, message));
        }
        let feasible = warnings.is_empty();
        let kept = self.kept;
        let summary = KinematicsSummary {
            length_min,
            length_max,
            velocity_max_abs: self.velocity_max_abs,
            acceleration_max_abs: self.acceleration_max_abs,
            stroke_used,
            stroke_margin,
            jacobian_condition_max: self.condition_max,
            jacobian_condition_max_time: self.condition_max_time,
            jacobian_condition_max_pose: self.condition_max_pose,
            samples: self.samples,
            feasible,
            warnings,
        };
        let series = KinematicsSeries {
            t: kept.t,
            pose: PoseSeries::from_columns(kept.pose),
            legs: if self.spec.wants(Field::Legs) { kept.legs.into() } else { Vec::new() },
            jacobian_condition: kept.condition,
            summary: None,
            warnings: Vec::new(),
        };
        Ok((series, summary))
    }
}

/// Kinematics of the whole cycle (MODEL.md §3) on the request's time grid, block by block:
/// the series `spec` selects, and the summary over every sample.
pub fn run_kinematics(input: &CycleInput, spec: &OutputSpec) -> Result<KinematicsSeries, EngineError> {
    let (series, summary) = kinematics_pass(input, spec)?;
    Ok(KinematicsSeries { summary: spec.wants(Field::Summary).then_some(summary), ..series })
}

/// The series `spec` keeps (without their summary) and the summary, in one pass over the grid.
pub(super) fn kinematics_pass(
    input: &CycleInput,
    spec: &OutputSpec,
) -> Result<(KinematicsSeries, KinematicsSummary), EngineError> {
    let mut reducer = KinematicsReducer::new(input, spec);
    let compute = |samples: Range<usize>, pool: &ColumnPool| {
        let mut collector = KinematicsCollector::for_block(input, samples.clone(), pool);
        with_widest_lanes(
            #[inline(always)]
            || {
                for_each_batch(
                    input,
                    samples.clone(),
                    #[inline(always)]
                    |_, state, kin| {
                        collector.push(state, kin);
                    },
                )
            },
        )?;
        Ok(collector.finish(pool))
    };
    for_each_block(input.time.count, compute, |block, pool| reducer.add(block, pool))?;
    reducer.finish()
}
