//! What an optimisation answers: the history of evaluations, each start's end, the optimum
//! with its `/v1/cycle` answer, and the stream's last line; the engine's run in the request's
//! terms (each point `{pointer: value}`, a failed point's status and problem).

use serde::Serialize;
use serde_json::value::RawValue;
use utoipa::ToSchema;

use super::super::sweep::{AxisValues, PointOutcome};
use crate::engine::optimize::{Optimum, Termination, Trial};
use crate::engine::{Warning, WarningCode};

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

/// A point of the run, `{pointer: value}` in variable order.
pub(super) fn point(paths: &[String], values: &[f64]) -> AxisValues {
    AxisValues(paths.iter().zip(values).map(|(p, &x)| (p.clone(), x.into())).collect())
}

impl Evaluation {
    /// The trial of the variables at `paths`.
    pub(super) fn new(paths: &[String], trial: &Trial<PointOutcome>) -> Self {
        Self {
            start: trial.start,
            evaluation: trial.evaluation,
            values: point(paths, &trial.values),
            objective: trial.objective,
            feasible: trial.feasible,
            violation: trial.violation,
            status: trial.failure.as_ref().map(|f| f.status),
            problem: trial.failure.as_ref().map(|f| f.body.clone()),
        }
    }
}

impl OptimizeReport {
    /// The engine's run over the variables at `paths`; the best point's answer is its body.
    pub(super) fn new(paths: &[String], optimum: Optimum<Box<RawValue>, PointOutcome>) -> Self {
        let mut warnings = Vec::new();
        if optimum.best.is_none() {
            let least = optimum.least_violating().map(|t| Evaluation::new(paths, t));
            warnings.push(no_feasible_point(least.as_ref()));
        }
        let history: Vec<Evaluation> = optimum.history.iter().map(|t| Evaluation::new(paths, t)).collect();
        let starts = optimum
            .starts
            .iter()
            .map(|s| StartReport {
                start: s.start,
                values: point(paths, &s.values),
                evaluations: s.evaluations,
                termination: s.termination,
            })
            .collect();
        let best = optimum.best.map(|b| OptimumPoint {
            values: point(paths, &b.values),
            objective: b.objective,
            feasible: true,
            start: b.start,
            evaluation: b.evaluation,
            result: b.answer,
        });
        Self {
            best,
            evaluations: history.len(),
            converged: optimum.converged,
            termination: optimum.termination,
            start_objective: optimum.start_objective,
            starts,
            warnings,
            history,
        }
    }
}

/// The `no_feasible_point` warning, naming the least-violating point (the first on a tie).
fn no_feasible_point(least: Option<&Evaluation>) -> Warning {
    let message = match least {
        Some(e) => format!(
            "no evaluated point is feasible; the least violating is start {} evaluation {} (violation {:.3e}, relative to the bounds) at {}",
            e.start,
            e.evaluation,
            e.violation,
            serde_json::to_string(&e.values).unwrap_or_default()
        ),
        None => "no point was evaluated".to_string(),
    };
    let items =
        least.map(|e| e.values.0.iter().map(|(p, v)| format!("{p}={v}")).collect::<Vec<_>>()).unwrap_or_default();
    Warning::remark(WarningCode::NoFeasiblePoint, message).about(items)
}
