//! A sweep's objective over its points' results: goals and limits as JSON Pointers into each
//! point's `/v1/cycle` answer, read into the scores `engine::sweep::choose` ranks.

use serde_json::value::RawValue;
use serde_json::Value;

use crate::engine::sweep::Sense;

/// One objective: a JSON Pointer into a point's result (e.g. `/summary/peak_force`) and its sense.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    pub pointer: String,
    pub sense: Sense,
}

/// A limit on a number (or, with `equals`, any value) read from a point's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    pub pointer: String,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub equals: Option<Value>,
}

/// One or two goals (the first decides `best`) and the constraints a feasible point meets.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub goals: Vec<Goal>,
    pub subject_to: Vec<Constraint>,
}

impl Constraint {
    /// The limit holds in `result` (a missing or non-numeric value fails a bound).
    pub fn holds(&self, result: &Value) -> bool {
        let Some(found) = result.pointer(&self.pointer) else { return false };
        let number = found.as_f64();
        let bound_ok = |bound: Option<f64>, ok: fn(f64, f64) -> bool| match bound {
            None => true,
            Some(b) => number.is_some_and(|x| ok(x, b)),
        };
        // `equals` is exact; numbers compare as numbers (1 equals 1.0).
        let equal = match (&self.equals, number) {
            (None, _) => true,
            (Some(want), Some(x)) if want.is_number() => want.as_f64() == Some(x),
            (Some(want), _) => want == found,
        };
        bound_ok(self.min, |x, b| x >= b) && bound_ok(self.max, |x, b| x <= b) && equal
    }
}

impl Objective {
    /// The goals of a feasible point (its answer `result`) as numbers to minimise (maximised ones negated); `None`
    /// when the point failed, a goal is not a finite number there, or a constraint does not hold.
    pub fn score(&self, result: Option<&RawValue>) -> Option<Vec<f64>> {
        let result: Value = serde_json::from_str(result?.get()).ok()?;
        if !self.subject_to.iter().all(|c| c.holds(&result)) {
            return None;
        }
        self.goals
            .iter()
            .map(|g| Some(g.sense.minimised(result.pointer(&g.pointer)?.as_f64().filter(|x| x.is_finite())?)))
            .collect()
    }
}
