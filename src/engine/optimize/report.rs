//! What an optimisation answers: the history of evaluations, each start's end, the optimum
//! re-evaluated, and the stream's last line.

use serde::Serialize;
use serde_json::value::RawValue;
use utoipa::ToSchema;

use crate::engine::sweep::AxisValues;
use crate::engine::Warning;

/// One evaluation (a history entry and an NDJSON line).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Evaluation {
    /// Which start point (0 is the given `start`s or the middle of the box).
    pub start: usize,
    /// Its place within its start (0-based).
    pub evaluation: usize,
    /// The point: JSON Pointer → value (the variables' units).
    pub values: AxisValues,
    /// The goal's value at this point (its unit), when the point answered a number there.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objective: Option<f64>,
    /// Every constraint holds (exactly, as the sweep's `best`) and the goal is a number.
    pub feasible: bool,
    /// Largest constraint violation, each relative to its bound (dimensionless, 0 when they hold;
    /// `FAILED_VIOLATION` = 1 for a point that failed).
    pub violation: f64,
    /// The HTTP status of the point's own `POST /v1/cycle` call, when it is not 200.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub status: Option<u16>,
    /// That call's RFC 9457 problem, when the status is not 200.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub problem: Option<Box<RawValue>>,
}

/// Why a start stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The method's step fell below its final size (1e-4 of each range): converged.
    StepTolerance,
    /// The start used its share of `max_evaluations`.
    MaxEvaluations,
    /// Rounding errors stopped the method's progress.
    RoundoffLimited,
    /// The method stopped for another reason (reported by the optimiser).
    Failure,
}

impl Termination {
    pub(super) fn converged(self) -> bool {
        self == Termination::StepTolerance
    }
}

/// How one start went.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StartReport {
    /// Which start.
    pub start: usize,
    /// Its first point: JSON Pointer → value.
    pub values: AxisValues,
    /// Evaluations it made (at most its share of `max_evaluations`).
    pub evaluations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

/// The best feasible point.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct OptimumPoint {
    /// JSON Pointer → value: set them in the base and `POST /v1/cycle` answers `result`.
    pub values: AxisValues,
    /// The goal's value there (its unit), read from `result`.
    pub objective: f64,
    /// Always true: only a feasible point is `best`.
    pub feasible: bool,
    /// Which start found it and when.
    pub start: usize,
    /// Its evaluation within that start.
    pub evaluation: usize,
    /// Exactly the point's `/v1/cycle` answer, shaped by `base.output`.
    #[schema(value_type = Object)]
    pub result: Box<RawValue>,
}

/// The answer of an optimisation.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct OptimizeReport {
    /// The best feasible point (absent when no point was feasible: see `warnings`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best: Option<OptimumPoint>,
    /// Evaluations made in all.
    pub evaluations: usize,
    /// Every start stopped on the step tolerance.
    pub converged: bool,
    /// Why the start that found `best` stopped (else the first start).
    pub termination: Termination,
    /// The goal's value at the first start point, when it answered a number there.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_objective: Option<f64>,
    /// Each start: its first point, evaluations and termination.
    pub starts: Vec<StartReport>,
    /// `no_feasible_point` (with the least-violating point in its message and `items`).
    pub warnings: Vec<Warning>,
    /// Every evaluation, ordered by (start, evaluation).
    pub history: Vec<Evaluation>,
}

/// The final NDJSON line of an optimisation's stream.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct OptimizeEnd {
    /// `true` when the optimisation finished; `false` when cut short (see `problem`).
    pub done: bool,
    /// As in the JSON answer.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best: Option<OptimumPoint>,
    /// Evaluations streamed.
    pub evaluations: usize,
    /// As in the JSON answer (with `done: true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub converged: Option<bool>,
    /// As in the JSON answer (with `done: true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub termination: Option<Termination>,
    /// As in the JSON answer (with `done: true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_objective: Option<f64>,
    /// As in the JSON answer (with `done: true`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub starts: Vec<StartReport>,
    /// As in the JSON answer (with `done: true`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<Warning>,
    /// Wall time of the optimisation (s).
    pub elapsed_s: f64,
    /// Why it was cut short (RFC 9457), with `done: false`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub problem: Option<Box<RawValue>>,
}

impl OptimizeEnd {
    /// The final line of a finished run (everything of `report` but its history).
    pub fn finished(elapsed_s: f64, report: OptimizeReport) -> Self {
        Self {
            done: true,
            best: report.best,
            evaluations: report.evaluations,
            converged: Some(report.converged),
            termination: Some(report.termination),
            start_objective: report.start_objective,
            starts: report.starts,
            warnings: report.warnings,
            elapsed_s,
            problem: None,
        }
    }

    /// The final line of a run cut short after `evaluations`.
    pub fn cut_short(evaluations: usize, elapsed_s: f64, problem: Box<RawValue>) -> Self {
        Self {
            done: false,
            best: None,
            evaluations,
            converged: None,
            termination: None,
            start_objective: None,
            starts: Vec::new(),
            warnings: Vec::new(),
            elapsed_s,
            problem: Some(problem),
        }
    }
}
