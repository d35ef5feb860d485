//! Unit tests of the optimiser on test functions (no HTTP, no request parsing).

use super::*;
use crate::engine::sweep::Goal;
use serde_json::json;

const LIMITS: OptimizeLimits = OptimizeLimits { max_evaluations: 1000 };
/// COBYLA stops once its step is below RHO_END of the box; the optimum is then known to
/// about that step (here in units of a box of width 4).
const FOUND_WITHIN: f64 = 4.0 * 10.0 * RHO_END;

fn variable(path: &str, lower: f64, upper: f64) -> Variable {
    Variable { path: path.into(), lower, upper, start: None }
}

fn minimize(pointer: &str, subject_to: Vec<Constraint>) -> Objective {
    Objective { goals: vec![Goal { pointer: pointer.into(), sense: Sense::Minimize }], subject_to }
}

fn limit(pointer: &str, min: Option<f64>, max: Option<f64>) -> Constraint {
    Constraint { pointer: pointer.into(), min, max, equals: None }
}

/// A smooth test problem: f = (x − 1)² + 2(y + 0.5)², g = x + y, answered as a result.
fn paraboloid(request: Result<Value, ValidationError>) -> Option<PointOutcome> {
    let request = request.ok()?;
    let (x, y) = (request["x"].as_f64()?, request["y"].as_f64()?);
    progress::samples(1, 0.0).ok()?;
    let status = if x > 2.9 { 422 } else { 200 };
    let body = json!({"f": (x - 1.0).powi(2) + 2.0 * (y + 0.5).powi(2), "g": x + y, "x": x, "ok": x <= 2.8});
    Some(PointOutcome { status, body: RawValue::from_string(body.to_string()).ok()? })
}

fn problem(objective: Objective, evaluations: usize, starts: usize) -> Optimization {
    let variables = vec![variable("/x", -1.0, 3.0), variable("/y", -2.0, 2.0)];
    Optimization::new(json!({"x": 0, "y": 0}), variables, objective, evaluations, starts, LIMITS).unwrap()
}

fn best_xy(report: &OptimizeReport) -> (f64, f64) {
    let v = &report.best.as_ref().unwrap().values.0;
    (v[0].1.as_f64().unwrap(), v[1].1.as_f64().unwrap())
}

#[test]
fn finds_a_known_unconstrained_optimum() {
    let (report, samples) =
        run(&problem(minimize("/f", vec![]), 200, 1), 1, &CancelFlag::new(), paraboloid, |_| true).unwrap();
    let (x, y) = best_xy(&report);
    assert!((x - 1.0).abs() < FOUND_WITHIN && (y + 0.5).abs() < FOUND_WITHIN, "({x}, {y})");
    assert!(report.converged, "{:?}", report.termination);
    assert_eq!(samples, report.evaluations as u64);
}

/// min f subject to x + y ≥ 1: the optimum is on the line, where ∇f ∥ (1, 1):
/// 2(x − 1) = 4(y + 0.5) and x + y = 1 give x = 4/3, y = −1/3.
#[test]
fn respects_a_constraint_and_finds_the_constrained_optimum() {
    let objective = minimize("/f", vec![limit("/g", Some(1.0), None)]);
    let (report, _) = run(&problem(objective, 200, 1), 1, &CancelFlag::new(), paraboloid, |_| true).unwrap();
    let (x, y) = best_xy(&report);
    assert!(x + y >= 1.0, "the best point is feasible: {x} + {y}");
    assert!((x - 4.0 / 3.0).abs() < FOUND_WITHIN && (y + 1.0 / 3.0).abs() < FOUND_WITHIN, "({x}, {y})");
    assert!(report.history.iter().all(|e| e.feasible == (e.violation == 0.0)));
}

/// max x + y subject to x ≤ 2.5 (a numeric bound) and `ok` (x ≤ 2.8, a hard test): the
/// corner (2.5, 2); points past x = 2.9 fail (their own 422) and are infeasible, not errors.
#[test]
fn maximising_with_a_hard_test_and_failed_points() {
    let ok = Constraint { pointer: "/ok".into(), min: None, max: None, equals: Some(json!(true)) };
    let mut objective = minimize("/g", vec![limit("/x", None, Some(2.5)), ok]);
    objective.goals[0].sense = Sense::Maximize;
    let (report, _) = run(&problem(objective, 120, 1), 1, &CancelFlag::new(), paraboloid, |_| true).unwrap();
    let best = report.best.as_ref().unwrap();
    let (x, y) = best_xy(&report);
    assert!(x <= 2.5 && best.objective == x + y, "({x}, {y})");
    assert!((best.objective - 4.5).abs() < FOUND_WITHIN, "{}", best.objective);
    for e in report.history.iter().filter(|e| e.status.is_some()) {
        assert!(!e.feasible && e.violation == FAILED_VIOLATION && e.problem.is_some());
    }
}

#[test]
fn the_answer_does_not_depend_on_the_threads() {
    let objective = minimize("/f", vec![limit("/g", Some(1.0), None)]);
    let opt = problem(objective, 90, 3);
    let (one, _) = run(&opt, 1, &CancelFlag::new(), paraboloid, |_| true).unwrap();
    let mut streamed = 0;
    let (three, _) = run(&opt, 3, &CancelFlag::new(), paraboloid, |_| {
        streamed += 1;
        true
    })
    .unwrap();
    assert_eq!(serde_json::to_string(&one).unwrap(), serde_json::to_string(&three).unwrap());
    assert_eq!(streamed, three.evaluations);
    let order: Vec<(usize, usize)> = three.history.iter().map(|e| (e.start, e.evaluation)).collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]));
    // The fixed split: 30 each, and the starts are the mid-box then Halton points.
    assert!(three.starts.iter().all(|s| s.evaluations <= 30));
    let at = |s: usize, k: usize| three.starts[s].values.0[k].1.as_f64().unwrap();
    assert_eq!((at(0, 0), at(0, 1)), (1.0, 0.0));
    assert!((at(1, 0) - 1.0).abs() < 1e-12 && (at(1, 1) - (-2.0 + 4.0 / 3.0)).abs() < 1e-12);
    assert!((at(2, 0) - 0.0).abs() < 1e-12 && (at(2, 1) - (-2.0 + 8.0 / 3.0)).abs() < 1e-12);
}

#[test]
fn no_feasible_point_names_the_least_violating() {
    let objective = minimize("/f", vec![limit("/g", Some(100.0), None)]);
    let (report, _) = run(&problem(objective, 40, 1), 1, &CancelFlag::new(), paraboloid, |_| true).unwrap();
    assert!(report.best.is_none());
    assert_eq!(report.warnings[0].code, WarningCode::NoFeasiblePoint);
    assert!(!report.warnings[0].items.is_empty());
}

#[test]
fn stops_when_the_consumer_goes_away() {
    let opt = problem(minimize("/f", vec![]), 200, 2);
    let mut seen = 0;
    let stopped = run(&opt, 1, &CancelFlag::new(), paraboloid, |_| {
        seen += 1;
        seen < 5
    });
    assert!(stopped.is_err());
    assert_eq!(seen, 5);
}

#[test]
fn validation_names_the_field() {
    let base = json!({"x": 0, "a": {}});
    let objective = minimize("/f", vec![]);
    let check = |variables: Vec<Variable>, evaluations: usize, starts: usize| {
        Optimization::new(base.clone(), variables, objective.clone(), evaluations, starts, LIMITS).unwrap_err().field
    };
    assert_eq!(check(vec![variable("/b/c", 0.0, 1.0)], 10, 1), "variables[0].path");
    assert_eq!(check(vec![variable("/x", 0.0, 1.0), variable("/a/z", 2.0, 1.0)], 10, 1), "variables[1].bounds");
    assert_eq!(check(vec![variable("/x", 0.0, f64::NAN)], 10, 1), "variables[0].bounds");
    let start = Variable { start: Some(2.0), ..variable("/x", 0.0, 1.0) };
    assert_eq!(check(vec![start], 10, 1), "variables[0].start");
    assert_eq!(check(vec![variable("/x", 0.0, 1.0)], 1001, 1), "max_evaluations");
    assert_eq!(check(vec![variable("/x", 0.0, 1.0)], 5, 2), "max_evaluations");
    assert_eq!(check(vec![variable("/x", 0.0, 1.0)], 10, 0), "starts");
    assert_eq!(check(vec![], 10, 1), "variables");
}
