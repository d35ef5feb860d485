//! Constrained optimisation of numbers in boxes (`POST /v1/optimize` optimises a cycle
//! request's).
//!
//! An [`Optimization`] is numeric variables, each with its box, one goal's [`Sense`] and a
//! number of constraint margins. [`run`] minimises it with COBYLA (Powell 1994, the NLopt 2.10
//! code in the `cobyla` crate) on the variables scaled to the unit box, from `starts` fixed start
//! points that share the evaluations in a fixed split; the threads only schedule the starts, so
//! the answer does not depend on them. What a point is worth is the caller's: `evaluate` gets the
//! variables' values and returns a [`Measured`] (the goal, the margins, whether it is feasible,
//! and what to keep of it); `wire::optimize` sets them in a cycle request, evaluates it on the
//! `/v1/cycle` path and reads the result, so this module never sees JSON. Each start runs under
//! [`progress::track`] with the run's flag, so a timeout, a disconnect or the drain stops it at
//! its next check.

mod report;
#[cfg(test)]
mod tests;

pub use report::*;

use std::cell::RefCell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use super::progress::{self, CancelFlag};
use super::sweep::{Sense, Stopped};
use crate::model::validation::{FieldPath, ValidationError};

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

/// One optimised number in `[lower, upper]`, starting at `start`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    pub lower: f64,
    pub upper: f64,
    /// Default: the middle of the box.
    pub start: Option<f64>,
}

impl Variable {
    /// A finite box with lower < upper, and a start within it. Field paths: `bounds`, `start`.
    pub fn check(&self) -> Result<(), ValidationError> {
        let (lower, upper) = (self.lower, self.upper);
        if !(lower.is_finite() && upper.is_finite()) {
            return Err(ValidationError::new("bounds", "must be two finite numbers [lower, upper]"));
        }
        if lower >= upper {
            return Err(ValidationError::new("bounds", format!("must have lower < upper, got [{lower}, {upper}]")));
        }
        if self.start.is_some_and(|s| !(s.is_finite() && lower <= s && s <= upper)) {
            let reason = format!("must be a finite number within the bounds [{lower}, {upper}]");
            return Err(ValidationError::new("start", reason));
        }
        Ok(())
    }
}

/// Bounds on one optimisation (`config::Limits`).
#[derive(Debug, Clone, Copy)]
pub struct OptimizeLimits {
    /// Most evaluations (`--max-optimize-evaluations`).
    pub max_evaluations: usize,
}

/// A validated optimisation: the boxes are proper, the budget fits the limit and gives every
/// start its initial simplex.
#[derive(Debug, Clone)]
pub struct Optimization {
    variables: Vec<Variable>,
    sense: Sense,
    /// Margins `evaluate` returns for each point.
    margins: usize,
    /// Start points in the unit box, in order.
    starts: Vec<Vec<f64>>,
    /// Evaluations of each start (the fixed split of `max_evaluations`).
    budgets: Vec<usize>,
}

impl Optimization {
    /// Check the problem. Field paths: `variables`, `variables[k].bounds|start`,
    /// `max_evaluations`, `starts`.
    pub fn new(
        variables: Vec<Variable>,
        sense: Sense,
        margins: usize,
        max_evaluations: usize,
        starts: usize,
        limits: OptimizeLimits,
    ) -> Result<Self, ValidationError> {
        if variables.is_empty() || variables.len() > MAX_VARIABLES {
            return Err(ValidationError::new("variables", format!("give 1 to {MAX_VARIABLES} variables")));
        }
        for (k, v) in variables.iter().enumerate() {
            v.check().map_err(|e| e.at(FieldPath::name("variables").item(k)))?;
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
        Ok(Self { variables, sense, margins, starts: starts_at, budgets })
    }

    /// The first start point in the variables' units (their `start`s, else the middle of each box).
    pub fn first_start(&self) -> Vec<f64> {
        self.start_point(0)
    }

    /// Start point `start` in the variables' units.
    pub fn start_point(&self, start: usize) -> Vec<f64> {
        self.unscale(&self.starts[start])
    }

    /// Evaluations in all (the sum of the starts' shares).
    pub fn max_evaluations(&self) -> usize {
        self.budgets.iter().sum()
    }

    /// Number of start points.
    pub fn start_count(&self) -> usize {
        self.starts.len()
    }

    /// Constraints the method sees: the margins plus "the point answered a goal".
    fn constraint_count(&self) -> usize {
        self.margins + 1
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

/// What one point is worth, as the caller's `evaluate` measured it.
#[derive(Debug, Clone)]
pub struct Measured<R, F> {
    /// The goal's value (its unit), when the point answered a finite number.
    pub objective: Option<f64>,
    /// The constraints' margins (≥ 0 where they hold, each relative to its bound; every one
    /// −[`FAILED_VIOLATION`] for a point that failed), as many as the optimisation's `margins`.
    pub margins: Vec<f64>,
    /// Every constraint holds exactly (the point is feasible when, besides, `objective` is a number).
    pub feasible: bool,
    /// What to keep: the answer (kept for the best point of each start) or why it failed (kept
    /// in the history).
    pub outcome: Result<R, F>,
}

/// What one start produced.
struct StartRun<R, F> {
    history: Vec<Trial<F>>,
    /// The best feasible point of this start: (minimised goal, evaluation, its answer).
    best: Option<(f64, usize, R)>,
    termination: Termination,
    samples: u64,
}

/// The method's view of one start: evaluates a point once (the objective call) and answers the
/// constraint calls at the same point from the cache.
struct StartState<'a, E, S, R, F> {
    optimization: &'a Optimization,
    start: usize,
    evaluate: &'a E,
    send: S,
    cancel: &'a CancelFlag,
    /// The last point evaluated (unit box) and what the method is fed there.
    last: Option<(Vec<f64>, f64, Vec<f64>)>,
    /// Scale of the goal: |goal| at the first point that answered one.
    goal_scale: Option<f64>,
    /// Largest scaled goal so far: what a failed point is fed.
    worst: f64,
    run: StartRun<R, F>,
}

impl<E, S, R, F> StartState<'_, E, S, R, F>
where
    E: Fn(&[f64]) -> Option<Measured<R, F>>,
    S: FnMut(&Trial<F>) -> bool,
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
        let measured = (self.evaluate)(&values);
        let Some(measured) = measured.filter(|_| !self.cancel.is_cancelled()) else {
            self.cancel.cancel();
            return (self.worst, vec![-FAILED_VIOLATION; opt.constraint_count()]);
        };
        let Measured { objective, mut margins, feasible, outcome } = measured;
        margins.resize(opt.margins, -FAILED_VIOLATION);
        margins.push(if objective.is_some() { 0.0 } else { -FAILED_VIOLATION });
        let evaluation = self.run.history.len();
        let violation = margins.iter().fold(0.0_f64, |v, &c| v.max(-c));
        let feasible = feasible && objective.is_some();
        let (answer, failure) = match outcome {
            Ok(answer) => (Some(answer), None),
            Err(failure) => (None, Some(failure)),
        };
        let trial = Trial {
            start: self.start,
            evaluation,
            values,
            objective,
            feasible,
            violation: if feasible { 0.0 } else { violation },
            failure,
        };
        if !(self.send)(&trial) {
            self.cancel.cancel();
        }
        self.run.history.push(trial);
        let goal = objective.map(|x| self.optimization.sense.minimised(x));
        if let (true, Some(g), Some(answer)) = (feasible, goal, answer) {
            if self.run.best.as_ref().is_none_or(|(b, _, _)| g < *b) {
                self.run.best = Some((g, evaluation, answer));
            }
        }
        // The goal scaled by its first value keeps it commensurate with the constraints.
        let fed = match goal {
            Some(g) => {
                let s = *self.goal_scale.get_or_insert(if g != 0.0 { g.abs() } else { 1.0 });
                g / s
            }
            None => self.worst,
        };
        self.worst = self.worst.max(fed);
        (fed, margins)
    }
}

/// Run start `start` of `optimization` to its budget or tolerance.
fn run_start<E, S, R, F>(
    optimization: &Optimization,
    start: usize,
    cancel: &CancelFlag,
    evaluate: &E,
    send: S,
) -> StartRun<R, F>
where
    E: Fn(&[f64]) -> Option<Measured<R, F>>,
    S: FnMut(&Trial<F>) -> bool,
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
    let constraints: Vec<_> = (0..optimization.constraint_count())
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
/// how), calling `on_trial` on this thread for each evaluation as it finishes (returning
/// `false` stops the run). [`Stopped`] once `cancel` is raised. `evaluate` returns `None` when
/// it was cancelled. Returns the outcome and the time samples computed.
pub fn run<R, F, E, S>(
    optimization: &Optimization,
    threads: usize,
    cancel: &CancelFlag,
    evaluate: E,
    mut on_trial: S,
) -> Result<(Optimum<R, F>, u64), Stopped>
where
    R: Send,
    F: Clone + Send,
    E: Fn(&[f64]) -> Option<Measured<R, F>> + Sync,
    S: FnMut(&Trial<F>) -> bool,
{
    let count = optimization.start_count();
    let next = AtomicUsize::new(0);
    let mut runs: Vec<Option<StartRun<R, F>>> = (0..count).map(|_| None).collect();
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<Result<(usize, StartRun<R, F>), Trial<F>>>();
        let (next, evaluate) = (&next, &evaluate);
        for _ in 0..threads.clamp(1, count) {
            let tx = tx.clone();
            scope.spawn(move || {
                while !cancel.is_cancelled() {
                    let start = next.fetch_add(1, Ordering::Relaxed);
                    if start >= count {
                        break;
                    }
                    let send = |trial: &Trial<F>| tx.send(Err(trial.clone())).is_ok();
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
                Err(trial) => {
                    if listening && !cancel.is_cancelled() && !on_trial(&trial) {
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
    let runs: Vec<StartRun<R, F>> = runs.into_iter().collect::<Option<_>>().ok_or(Stopped)?;
    Ok(join(optimization, runs))
}

/// Join the starts: `best` is the lowest minimised goal, the earlier (start, evaluation) on a tie.
fn join<R, F>(optimization: &Optimization, runs: Vec<StartRun<R, F>>) -> (Optimum<R, F>, u64) {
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
        .map(|(s, r)| StartEnd {
            start: s,
            values: optimization.start_point(s),
            evaluations: r.history.len(),
            termination: r.termination,
        })
        .collect();
    let mut best = None;
    let mut history = Vec::with_capacity(runs.iter().map(|r| r.history.len()).sum());
    for (s, run) in runs.into_iter().enumerate() {
        if Some(s) == best_start {
            if let Some((_, evaluation, answer)) = run.best {
                let trial = &run.history[evaluation];
                best = Some(BestTrial {
                    values: trial.values.clone(),
                    objective: trial.objective.unwrap_or_default(),
                    start: s,
                    evaluation,
                    answer,
                });
            }
        }
        history.extend(run.history);
    }
    (Optimum { best, converged, termination, start_objective, starts, history }, samples)
}
