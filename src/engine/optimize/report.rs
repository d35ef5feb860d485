//! What an optimisation produced, in the variables' own numbers: every trial, each start's end,
//! and the best feasible point with the answer its evaluator kept.

use serde::Serialize;
use utoipa::ToSchema;

/// One evaluation of the method.
#[derive(Debug, Clone)]
pub struct Trial<F> {
    /// Which start point (0 is the given `start`s or the middle of the box).
    pub start: usize,
    /// Its place within its start (0-based).
    pub evaluation: usize,
    /// The variables' values (their units), in order.
    pub values: Vec<f64>,
    /// The goal's value at this point (its unit), when the point answered a number there.
    pub objective: Option<f64>,
    /// Every constraint holds exactly and the goal is a number.
    pub feasible: bool,
    /// Largest constraint violation, each relative to its bound (0 when feasible;
    /// `FAILED_VIOLATION` for a point that failed).
    pub violation: f64,
    /// Why the point failed, as its evaluator said.
    pub failure: Option<F>,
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

/// How one start ended.
#[derive(Debug, Clone, PartialEq)]
pub struct StartEnd {
    /// Which start.
    pub start: usize,
    /// Its first point (the variables' units).
    pub values: Vec<f64>,
    /// Evaluations it made (at most its share of `max_evaluations`).
    pub evaluations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

/// The best feasible point.
#[derive(Debug, Clone)]
pub struct BestTrial<R> {
    /// The variables' values there.
    pub values: Vec<f64>,
    /// The goal's value there (its unit).
    pub objective: f64,
    /// Which start found it.
    pub start: usize,
    /// Its evaluation within that start.
    pub evaluation: usize,
    /// What the evaluator kept of its answer.
    pub answer: R,
}

/// The whole run.
#[derive(Debug, Clone)]
pub struct Optimum<R, F> {
    /// The best feasible point over every start (absent when none was feasible).
    pub best: Option<BestTrial<R>>,
    /// Every start stopped on the step tolerance.
    pub converged: bool,
    /// Why the start that found `best` stopped (else the first start).
    pub termination: Termination,
    /// The goal's value at the first start point, when it answered a number there.
    pub start_objective: Option<f64>,
    /// Each start's end.
    pub starts: Vec<StartEnd>,
    /// Every trial, ordered by (start, evaluation).
    pub history: Vec<Trial<F>>,
}

impl<R, F> Optimum<R, F> {
    /// The least-violating trial (the first on a tie), for a run with no feasible point.
    pub fn least_violating(&self) -> Option<&Trial<F>> {
        self.history.iter().min_by(|a, b| a.violation.total_cmp(&b.violation))
    }
}
