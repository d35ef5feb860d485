//! Constrained optimisation of a cycle request's numbers (`POST /v1/optimize`).
//!
//! An [`Optimization`] is a base request (JSON) plus numeric variables, each a JSON Pointer
//! with its box, and one goal with the sweep's constraints ([`Objective`]). [`run`] minimises
//! it with COBYLA (Powell 1994, the NLopt 2.10 code in the `cobyla` crate) on the variables
//! scaled to the unit box, from `starts` fixed start points that share the evaluations in a
//! fixed split; the threads only schedule the starts, so the answer does not depend on them.
//! How a point is evaluated is the caller's (`wire::evaluator`, the `/v1/cycle` path), as for
//! the sweep: this module never parses a request. Each start runs under [`progress::track`]
//! with the run's flag, so a timeout, a disconnect or the drain stops it at its next check.

mod report;
#[cfg(test)]
mod tests;

pub use report::*;

use std::cell::RefCell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use serde_json::value::RawValue;
use serde_json::Value;

use super::progress::{self, CancelFlag};
use super::sweep::{pointer, AxisValues, Constraint, Objective, PointOutcome, Sense, Stopped};
use super::{Warning, WarningCode};
use crate::model::validation::ValidationError;

/// Most variables of one optimisation.
pub const MAX_VARIABLES: usize = 16;
/// Most start points of one optimisation.
pub const MAX_STARTS: usize = 64;
/// Violation fed to the method for every constraint of a point that failed (its own 422, or
/// no number at a pointer): as far outside as the whole bound (constraints are scaled by their
/// bound), so the method steps back from it.
pub const FAILED_VIOLATION: f64 = 1.0;
/// Initial step of the method (RHOBEG) in the unit box: a quarter of each variable's range.
pub const RHO_BEGIN: f64 = 0.25;
/// Final step (RHOEND) in the unit box: stop once the method resolves 1e-4 of each range.
pub const RHO_END: f64 = 1e-4;

/// One optimised request field: a number in `[lower, upper]`, starting at `start`.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub path: String,
    pub lower: f64,
    pub upper: f64,
    /// Default: the middle of the box.
    pub start: Option<f64>,
}

/// Bounds on one optimisation (`config::Limits`).
#[derive(Debug, Clone, Copy)]
pub struct OptimizeLimits {
    /// Most evaluations (`--max-optimize-evaluations`).
    pub max_evaluations: usize,
}

/// A validated optimisation: the variables' parents exist, the boxes are proper, the budget
/// fits the limit and gives every start its initial simplex.
#[derive(Debug, Clone)]
pub struct Optimization {
    base: Value,
    variables: Vec<Variable>,
    tokens: Vec<Vec<String>>,
    objective: Objective,
    /// Start points in the unit box, in order.
    starts: Vec<Vec<f64>>,
    /// Evaluations of each start (the fixed split of `max_evaluations`).
    budgets: Vec<usize>,
}

impl Optimization {
    /// Check the request. Field paths: `variables[k].path|bounds|start`, `variables`,
    /// `objective.minimize`, `max_evaluations`, `starts`.
    pub fn new(
        base: Value,
        variables: Vec<Variable>,
        objective: Objective,
        max_evaluations: usize,
        starts: usize,
        limits: OptimizeLimits,
    ) -> Result<Self, ValidationError> {
        if !base.is_object() {
            return Err(ValidationError::new("base", "must be a cycle request (a JSON object)"));
        }
        if variables.is_empty() || variables.len() > MAX_VARIABLES {
            return Err(ValidationError::new("variables", format!("give 1 to {MAX_VARIABLES} variables")));
        }
        let mut tokens = Vec::with_capacity(variables.len());
        for (k, v) in variables.iter().enumerate() {
            let at = |field: &str, reason: String| ValidationError::new(format!("variables[{k}].{field}"), reason);
            tokens.push(pointer::parse(&v.path).map_err(|r| at("path", r))?);
            if variables[..k].iter().any(|w| w.path == v.path) {
                return Err(at("path", format!("`{}` is an earlier variable", v.path)));
            }
            if !(v.lower.is_finite() && v.upper.is_finite()) {
                return Err(at("bounds", "must be two finite numbers [lower, upper]".into()));
            }
            if v.lower >= v.upper {
                return Err(at("bounds", format!("must have lower < upper, got [{}, {}]", v.lower, v.upper)));
            }
            if v.start.is_some_and(|s| !(s.is_finite() && v.lower <= s && s <= v.upper)) {
                return Err(at(
                    "start",
                    format!("must be a finite number within the bounds [{}, {}]", v.lower, v.upper),
                ));
            }
        }
        if objective.goals.len() != 1 {
            return Err(ValidationError::new("objective.minimize", "give one goal: `minimize` or `maximize`"));
        }
        if max_evaluations > limits.max_evaluations {
            return Err(ValidationError::new(
                "max_evaluations",
                format!(
                    "{max_evaluations} is over the limit of {} (--max-optimize-evaluations)",
                    limits.max_evaluations
                ),
            ));
        }
        if starts == 0 || starts > MAX_STARTS {
            return Err(ValidationError::new("starts", format!("give 1 to {MAX_STARTS} start points")));
        }
        // COBYLA evaluates its initial simplex (n + 1 points) before its first step.
        let least = starts * (variables.len() + 2);
        if max_evaluations < least {
            return Err(ValidationError::new(
                "max_evaluations",
                format!(
                    "{max_evaluations} is too few: each of the {starts} starts needs its initial simplex and one step \
                     ({} evaluations), {least} in all",
                    variables.len() + 2
                ),
            ));
        }
        let first: Vec<f64> =
            variables.iter().map(|v| v.start.map_or(0.5, |s| (s - v.lower) / (v.upper - v.lower))).collect();
        let starts_at: Vec<Vec<f64>> =
            std::iter::once(first).chain((1..starts).map(|s| halton(s, variables.len()))).collect();
        let budgets =
            (0..starts).map(|s| max_evaluations / starts + usize::from(s < max_evaluations % starts)).collect();
        let optimization = Self { base, variables, tokens, objective, starts: starts_at, budgets };
        // Every parent must exist (set in order: an earlier variable may add a later one's parent).
        optimization.request(&optimization.unscale(&optimization.starts[0]))?;
        Ok(optimization)
    }

    pub fn objective(&self) -> &Objective {
        &self.objective
    }

    /// The variables' JSON Pointers, in order.
    pub fn paths(&self) -> impl Iterator<Item = &str> {
        self.variables.iter().map(|v| v.path.as_str())
    }

    /// The first start point in the request's units (its `start`s, else the middle of each box).
    pub fn first_start(&self) -> Vec<f64> {
        self.unscale(&self.starts[0])
    }

    /// Evaluations in all (the sum of the starts' shares).
    pub fn max_evaluations(&self) -> usize {
        self.budgets.iter().sum()
    }

    /// Number of start points.
    pub fn start_count(&self) -> usize {
        self.starts.len()
    }

    /// The cycle request at `values` (in the variables' units): the base with them set in order.
    pub fn request(&self, values: &[f64]) -> Result<Value, ValidationError> {
        let mut request = self.base.clone();
        for (k, (tokens, &x)) in self.tokens.iter().zip(values).enumerate() {
            pointer::set(&mut request, tokens, Value::from(x))
                .map_err(|reason| ValidationError::new(format!("variables[{k}].path"), reason))?;
        }
        Ok(request)
    }

    /// `{pointer: value}` of a point, in variable order.
    pub fn values(&self, values: &[f64]) -> AxisValues {
        AxisValues(self.variables.iter().zip(values).map(|(v, &x)| (v.path.clone(), Value::from(x))).collect())
    }

    /// From the unit box to the variables' units; the ends map exactly to the bounds.
    fn unscale(&self, u: &[f64]) -> Vec<f64> {
        self.variables
            .iter()
            .zip(u)
            .map(|(v, &u)| match u {
                u if u <= 0.0 => v.lower,
                u if u >= 1.0 => v.upper,
                u => (v.lower + u * (v.upper - v.lower)).clamp(v.lower, v.upper),
            })
            .collect()
    }
}

/// Point `index` (≥ 1) of the Halton sequence in `dims` dimensions, bases the first primes
/// (2, 3, 5, …): the low-discrepancy start points after the first.
fn halton(index: usize, dims: usize) -> Vec<f64> {
    const PRIMES: [usize; MAX_VARIABLES] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    PRIMES[..dims]
        .iter()
        .map(|&base| {
            let (mut i, mut f, mut r) = (index, 1.0, 0.0);
            while i > 0 {
                f /= base as f64;
                r += f * (i % base) as f64;
                i /= base;
            }
            r
        })
        .collect()
}

/// What the method sees of one point: the goal (to minimise, scaled) and the constraints
/// (≥ 0 where they hold, each relative to its bound), the last one "the point answered".
struct Measured {
    goal: Option<f64>,
    constraints: Vec<f64>,
    feasible: bool,
}

/// Scale of a bound: the margin `bound − value` is divided by it (1 for a zero bound).
fn scale(bound: f64) -> f64 {
    if bound != 0.0 {
        bound.abs()
    } else {
        1.0
    }
}

/// The margins of constraint `c` in `result` (≥ 0 where it holds): one per numeric bound, and
/// for `equals` 0 when it holds, −[`FAILED_VIOLATION`] when not (a hard feasibility test).
fn margins(c: &Constraint, result: &Value, out: &mut Vec<f64>) {
    let number = result.pointer(&c.pointer).and_then(Value::as_f64).filter(|x| x.is_finite());
    for (bound, sign) in [(c.min, 1.0), (c.max, -1.0)] {
        if let Some(b) = bound {
            out.push(number.map_or(-FAILED_VIOLATION, |x| sign * (x - b) / scale(b)));
        }
    }
    if c.equals.is_some() {
        let only_equals = Constraint { min: None, max: None, ..c.clone() };
        out.push(if only_equals.holds(result) { 0.0 } else { -FAILED_VIOLATION });
    }
}

impl Objective {
    /// Constraints the method sees for this objective (margins plus the "answered" one).
    fn constraint_count(&self) -> usize {
        let per = |c: &Constraint| {
            usize::from(c.min.is_some()) + usize::from(c.max.is_some()) + usize::from(c.equals.is_some())
        };
        self.subject_to.iter().map(per).sum::<usize>() + 1
    }

    fn measure(&self, outcome: &PointOutcome) -> (Measured, Option<f64>) {
        let failed =
            || Measured { goal: None, constraints: vec![-FAILED_VIOLATION; self.constraint_count()], feasible: false };
        if outcome.status != 200 {
            return (failed(), None);
        }
        let Ok(result) = serde_json::from_str::<Value>(outcome.body.get()) else { return (failed(), None) };
        let goal = &self.goals[0];
        let value = result.pointer(&goal.pointer).and_then(Value::as_f64).filter(|x| x.is_finite());
        let mut constraints = Vec::with_capacity(self.constraint_count());
        for c in &self.subject_to {
            margins(c, &result, &mut constraints);
        }
        constraints.push(if value.is_some() { 0.0 } else { -FAILED_VIOLATION });
        let feasible = value.is_some() && self.subject_to.iter().all(|c| c.holds(&result));
        let minimised = value.map(|x| if goal.sense == Sense::Maximize { -x } else { x });
        (Measured { goal: minimised, constraints, feasible }, value)
    }
}

/// What one start produced.
struct StartRun {
    history: Vec<Evaluation>,
    /// The best feasible point of this start: (minimised goal, evaluation, raw result).
    best: Option<(f64, usize, Box<RawValue>)>,
    termination: Termination,
    samples: u64,
}

/// The method's view of one start: evaluates a point once (the objective call) and answers the
/// constraint calls at the same point from the cache.
struct StartState<'a, E, F> {
    optimization: &'a Optimization,
    start: usize,
    evaluate: &'a E,
    send: F,
    cancel: &'a CancelFlag,
    /// The last point evaluated (unit box) and what the method is fed there.
    last: Option<(Vec<f64>, f64, Vec<f64>)>,
    /// Scale of the goal: |goal| at the first point that answered one.
    goal_scale: Option<f64>,
    /// Largest scaled goal so far: what a failed point is fed.
    worst: f64,
    run: StartRun,
}

impl<E, F> StartState<'_, E, F>
where
    E: Fn(Result<Value, ValidationError>) -> Option<PointOutcome>,
    F: FnMut(&Evaluation) -> bool,
{
    /// The scaled goal and the constraints at `u` (unit box), evaluating the point unless it is
    /// the last one. After a stop, nothing more is computed: the method is fed the last values
    /// and soon ends on its budget.
    fn at(&mut self, u: &[f64]) -> (f64, &[f64]) {
        let cached = self.last.as_ref().is_some_and(|(x, _, _)| x.as_slice() == u);
        if !cached && !self.cancel.is_cancelled() && self.run.history.len() < self.optimization.budgets[self.start] {
            let (f, c) = self.evaluate_point(u);
            self.last = Some((u.to_vec(), f, c));
        }
        match &self.last {
            Some((_, f, c)) => (*f, c),
            None => (0.0, &[]),
        }
    }

    fn evaluate_point(&mut self, u: &[f64]) -> (f64, Vec<f64>) {
        let opt = self.optimization;
        let values = opt.unscale(u);
        let outcome = (self.evaluate)(opt.request(&values));
        let Some(outcome) = outcome.filter(|_| !self.cancel.is_cancelled()) else {
            self.cancel.cancel();
            return (self.worst, vec![-FAILED_VIOLATION; opt.objective.constraint_count()]);
        };
        let (measured, value) = opt.objective.measure(&outcome);
        let evaluation = self.run.history.len();
        let violation = measured.constraints.iter().fold(0.0_f64, |v, &c| v.max(-c));
        let (status, problem) = match outcome.status {
            200 => (None, None),
            s => (Some(s), Some(outcome.body.clone())),
        };
        let entry = Evaluation {
            start: self.start,
            evaluation,
            values: opt.values(&values),
            objective: value,
            feasible: measured.feasible,
            violation: if measured.feasible { 0.0 } else { violation },
            status,
            problem,
        };
        if !(self.send)(&entry) {
            self.cancel.cancel();
        }
        self.run.history.push(entry);
        if let (true, Some(g)) = (measured.feasible, measured.goal) {
            if self.run.best.as_ref().is_none_or(|(b, _, _)| g < *b) {
                self.run.best = Some((g, evaluation, outcome.body));
            }
        }
        // The goal scaled by its first value keeps it commensurate with the constraints.
        let fed = match measured.goal {
            Some(g) => {
                let s = *self.goal_scale.get_or_insert(if g != 0.0 { g.abs() } else { 1.0 });
                g / s
            }
            None => self.worst,
        };
        self.worst = self.worst.max(fed);
        (fed, measured.constraints)
    }
}

/// Run start `start` of `optimization` to its budget or tolerance.
fn run_start<E, F>(optimization: &Optimization, start: usize, cancel: &CancelFlag, evaluate: &E, send: F) -> StartRun
where
    E: Fn(Result<Value, ValidationError>) -> Option<PointOutcome>,
    F: FnMut(&Evaluation) -> bool,
{
    let state = RefCell::new(StartState {
        optimization,
        start,
        evaluate,
        send,
        cancel,
        last: None,
        goal_scale: None,
        worst: 0.0,
        run: StartRun { history: Vec::new(), best: None, termination: Termination::Failure, samples: 0 },
    });
    let objective = |u: &[f64], _: &mut ()| state.borrow_mut().at(u).0;
    let constraint_count = optimization.objective.constraint_count();
    let constraints: Vec<_> = (0..constraint_count)
        .map(|i| {
            let state = &state;
            move |u: &[f64], _: &mut ()| state.borrow_mut().at(u).1.get(i).copied().unwrap_or(-FAILED_VIOLATION)
        })
        .collect();
    let n = optimization.variables.len();
    let budget = optimization.budgets[start];
    let tolerances = cobyla::StopTols { xtol_abs: vec![RHO_END; n], ..cobyla::StopTols::default() };
    let outcome = cobyla::minimize(
        objective,
        &optimization.starts[start],
        &vec![(0.0, 1.0); n],
        &constraints,
        (),
        budget,
        cobyla::RhoBeg::All(RHO_BEGIN),
        Some(tolerances),
    );
    let termination = match outcome {
        Ok((cobyla::SuccessStatus::MaxEvalReached, _, _)) => Termination::MaxEvaluations,
        Ok(_) => Termination::StepTolerance,
        Err((cobyla::FailStatus::RoundoffLimited, _, _)) => Termination::RoundoffLimited,
        Err(_) => Termination::Failure,
    };
    let mut run = state.into_inner().run;
    run.termination = termination;
    run
}

/// Optimise on `threads` threads (the starts are shared out; the answer does not depend on
/// how), calling `on_evaluation` on this thread for each evaluation as it finishes (returning
/// `false` stops the run). [`Stopped`] once `cancel` is raised. `evaluate` gets a point's
/// request (or why it could not be built) and returns `None` when it was cancelled. Returns the
/// report and the time samples computed.
pub fn run<E, F>(
    optimization: &Optimization,
    threads: usize,
    cancel: &CancelFlag,
    evaluate: E,
    mut on_evaluation: F,
) -> Result<(OptimizeReport, u64), Stopped>
where
    E: Fn(Result<Value, ValidationError>) -> Option<PointOutcome> + Sync,
    F: FnMut(&Evaluation) -> bool,
{
    let count = optimization.start_count();
    let next = AtomicUsize::new(0);
    let mut runs: Vec<Option<StartRun>> = (0..count).map(|_| None).collect();
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<Result<(usize, StartRun), Evaluation>>();
        let (next, evaluate) = (&next, &evaluate);
        for _ in 0..threads.clamp(1, count) {
            let tx = tx.clone();
            scope.spawn(move || {
                while !cancel.is_cancelled() {
                    let start = next.fetch_add(1, Ordering::Relaxed);
                    if start >= count {
                        break;
                    }
                    let send = |e: &Evaluation| tx.send(Err(e.clone())).is_ok();
                    let (mut run, counts) =
                        progress::track(cancel.clone(), || run_start(optimization, start, cancel, evaluate, send));
                    run.samples = counts.samples;
                    if tx.send(Ok((start, run))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        // Evaluations already queued when the consumer goes away are drained unseen: it is
        // called again neither after `false` nor once the run is cancelled.
        let mut listening = true;
        for message in rx {
            match message {
                Err(evaluation) => {
                    if listening && !cancel.is_cancelled() && !on_evaluation(&evaluation) {
                        listening = false;
                        cancel.cancel();
                    }
                }
                Ok((start, run)) => runs[start] = Some(run),
            }
        }
    });
    if cancel.is_cancelled() {
        return Err(Stopped);
    }
    let runs: Vec<StartRun> = runs.into_iter().collect::<Option<_>>().ok_or(Stopped)?;
    Ok(report(optimization, runs))
}

/// Join the starts: `best` is the lowest minimised goal, the earlier (start, evaluation) on a tie.
fn report(optimization: &Optimization, runs: Vec<StartRun>) -> (OptimizeReport, u64) {
    let samples = runs.iter().map(|r| r.samples).sum();
    let best_start = runs
        .iter()
        .enumerate()
        .filter_map(|(s, r)| r.best.as_ref().map(|(g, e, _)| (s, *g, *e)))
        .min_by(|a, b| a.1.total_cmp(&b.1).then((a.0, a.2).cmp(&(b.0, b.2))))
        .map(|(s, _, _)| s);
    let converged = runs.iter().all(|r| r.termination.converged());
    let termination = runs[best_start.unwrap_or(0)].termination;
    let start_objective = runs[0].history.first().and_then(|e| e.objective);
    let starts = runs
        .iter()
        .enumerate()
        .map(|(s, r)| StartReport {
            start: s,
            values: optimization.values(&optimization.unscale(&optimization.starts[s])),
            evaluations: r.history.len(),
            termination: r.termination,
        })
        .collect();
    let mut best = None;
    let mut history = Vec::with_capacity(runs.iter().map(|r| r.history.len()).sum());
    for (s, run) in runs.into_iter().enumerate() {
        if Some(s) == best_start {
            if let Some((_, evaluation, result)) = run.best {
                let entry = &run.history[evaluation];
                best = Some(OptimumPoint {
                    values: entry.values.clone(),
                    objective: entry.objective.unwrap_or_default(),
                    feasible: true,
                    start: s,
                    evaluation,
                    result,
                });
            }
        }
        history.extend(run.history);
    }
    let mut warnings = Vec::new();
    if best.is_none() {
        warnings.push(no_feasible_point(&history));
    }
    let report = OptimizeReport {
        best,
        evaluations: history.len(),
        converged,
        termination,
        start_objective,
        starts,
        warnings,
        history,
    };
    (report, samples)
}

/// The `no_feasible_point` warning, naming the least-violating point (the first on a tie).
fn no_feasible_point(history: &[Evaluation]) -> Warning {
    let least = history.iter().min_by(|a, b| a.violation.total_cmp(&b.violation));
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
