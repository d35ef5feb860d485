//! Unit tests of the optimiser on test functions of the variables themselves (no request, no JSON).

use super::*;

const LIMITS: OptimizeLimits = OptimizeLimits { max_evaluations: 1000 };
/// COBYLA stops once its step is below RHO_END of the box; the optimum is then known to
/// about that step (here in units of a box of width 4).
const FOUND_WITHIN: f64 = 4.0 * 10.0 * RHO_END;

/// A smooth test problem on x ∈ [−1, 3], y ∈ [−2, 2]: f = (x − 1)² + 2(y + 0.5)², g = x + y.
/// Points past x = 2.9 fail (a 422, say); the answer kept is (x, y).
#[derive(Clone, Copy)]
enum Goal {
    MinimizeF,
    MaximizeG,
}

/// The evaluator for `goal` under `limits`: each limit a margin (≥ 0 where it holds) of (x, y),
/// and `hard` a test that must hold exactly for feasibility.
fn paraboloid(
    goal: Goal,
    limits: Vec<fn(f64, f64) -> f64>,
    hard: Option<fn(f64, f64) -> bool>,
) -> impl Fn(&[f64]) -> Option<Measured<(f64, f64), u16>> + Sync {
    move |v: &[f64]| {
        let (x, y) = (v[0], v[1]);
        progress::samples(1, 0.0).ok()?;
        let count = limits.len() + usize::from(hard.is_some());
        if x > 2.9 {
            return Some(Measured {
                objective: None,
                margins: vec![-FAILED_VIOLATION; count],
                feasible: false,
                outcome: Err(422),
            });
        }
        let mut margins: Vec<f64> = limits.iter().map(|m| m(x, y)).collect();
        let hard_holds = hard.is_none_or(|h| h(x, y));
        if hard.is_some() {
            margins.push(if hard_holds { 0.0 } else { -FAILED_VIOLATION });
        }
        let feasible = hard_holds && margins.iter().all(|&m| m >= 0.0);
        let objective = match goal {
            Goal::MinimizeF => (x - 1.0).powi(2) + 2.0 * (y + 0.5).powi(2),
            Goal::MaximizeG => x + y,
        };
        Some(Measured { objective: Some(objective), margins, feasible, outcome: Ok((x, y)) })
    }
}

fn problem(goal: Goal, margins: usize, evaluations: usize, starts: usize) -> Optimization {
    let box_ = |lower, upper| Variable { lower, upper, start: None };
    let sense = match goal {
        Goal::MinimizeF => Sense::Minimize,
        Goal::MaximizeG => Sense::Maximize,
    };
    Optimization::new(vec![box_(-1.0, 3.0), box_(-2.0, 2.0)], sense, margins, evaluations, starts, LIMITS).unwrap()
}

fn best_xy(optimum: &Optimum<(f64, f64), u16>) -> (f64, f64) {
    let best = optimum.best.as_ref().unwrap();
    assert_eq!(best.values, vec![best.answer.0, best.answer.1], "the answer kept is the best point's");
    best.answer
}

#[test]
fn finds_a_known_unconstrained_optimum() {
    let evaluate = paraboloid(Goal::MinimizeF, vec![], None);
    let (optimum, samples) =
        run(&problem(Goal::MinimizeF, 0, 200, 1), 1, &CancelFlag::new(), evaluate, |_| true).unwrap();
    let (x, y) = best_xy(&optimum);
    assert!((x - 1.0).abs() < FOUND_WITHIN && (y + 0.5).abs() < FOUND_WITHIN, "({x}, {y})");
    assert!(optimum.converged, "{:?}", optimum.termination);
    assert_eq!(samples, optimum.history.len() as u64);
}

/// min f subject to x + y ≥ 1: the optimum is on the line, where ∇f ∥ (1, 1):
/// 2(x − 1) = 4(y + 0.5) and x + y = 1 give x = 4/3, y = −1/3.
#[test]
fn respects_a_constraint_and_finds_the_constrained_optimum() {
    let evaluate = paraboloid(Goal::MinimizeF, vec![|x, y| x + y - 1.0], None);
    let (optimum, _) = run(&problem(Goal::MinimizeF, 1, 200, 1), 1, &CancelFlag::new(), evaluate, |_| true).unwrap();
    let (x, y) = best_xy(&optimum);
    assert!(x + y >= 1.0, "the best point is feasible: {x} + {y}");
    assert!((x - 4.0 / 3.0).abs() < FOUND_WITHIN && (y + 1.0 / 3.0).abs() < FOUND_WITHIN, "({x}, {y})");
    assert!(optimum.history.iter().all(|e| e.feasible == (e.violation == 0.0)));
}

/// max x + y subject to x ≤ 2.5 (a margin scaled by its bound) and x ≤ 2.8 (a hard test): the
/// corner (2.5, 2); points past x = 2.9 fail and are infeasible, not errors.
#[test]
fn maximising_with_a_hard_test_and_failed_points() {
    let evaluate = paraboloid(Goal::MaximizeG, vec![|x, _| -(x - 2.5) / 2.5], Some(|x, _| x <= 2.8));
    let (optimum, _) = run(&problem(Goal::MaximizeG, 2, 120, 1), 1, &CancelFlag::new(), evaluate, |_| true).unwrap();
    let best = optimum.best.as_ref().unwrap();
    let (x, y) = best_xy(&optimum);
    assert!(x <= 2.5 && best.objective == x + y, "({x}, {y})");
    assert!((best.objective - 4.5).abs() < FOUND_WITHIN, "{}", best.objective);
    let failed: Vec<_> = optimum.history.iter().filter(|e| e.failure.is_some()).collect();
    for e in &failed {
        assert!(!e.feasible && e.violation == FAILED_VIOLATION && e.objective.is_none() && e.failure == Some(422));
    }
}

#[test]
fn the_answer_does_not_depend_on_the_threads() {
    let evaluate = paraboloid(Goal::MinimizeF, vec![|x, y| x + y - 1.0], None);
    let opt = problem(Goal::MinimizeF, 1, 90, 3);
    let (one, _) = run(&opt, 1, &CancelFlag::new(), &evaluate, |_| true).unwrap();
    let mut streamed = 0;
    let (three, _) = run(&opt, 3, &CancelFlag::new(), &evaluate, |_| {
        streamed += 1;
        true
    })
    .unwrap();
    let trials = |o: &Optimum<(f64, f64), u16>| {
        o.history
            .iter()
            .map(|t| format!("{} {} {:?} {:?} {}", t.start, t.evaluation, t.values, t.objective, t.violation))
            .collect::<Vec<_>>()
    };
    assert_eq!(trials(&one), trials(&three));
    assert_eq!(
        (one.starts.clone(), one.converged, one.termination),
        (three.starts.clone(), three.converged, three.termination)
    );
    assert_eq!(
        one.best.as_ref().map(|b| (b.start, b.evaluation)),
        three.best.as_ref().map(|b| (b.start, b.evaluation))
    );
    assert_eq!(streamed, three.history.len());
    let order: Vec<(usize, usize)> = three.history.iter().map(|e| (e.start, e.evaluation)).collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]));
    // The fixed split: 30 each, and the starts are the mid-box then Halton points.
    assert!(three.starts.iter().all(|s| s.evaluations <= 30));
    let at = |s: usize, k: usize| three.starts[s].values[k];
    assert_eq!((at(0, 0), at(0, 1)), (1.0, 0.0));
    assert!((at(1, 0) - 1.0).abs() < 1e-12 && (at(1, 1) - (-2.0 + 4.0 / 3.0)).abs() < 1e-12);
    assert!((at(2, 0) - 0.0).abs() < 1e-12 && (at(2, 1) - (-2.0 + 8.0 / 3.0)).abs() < 1e-12);
}

#[test]
fn no_feasible_point_leaves_the_least_violating() {
    let evaluate = paraboloid(Goal::MinimizeF, vec![|x, y| (x + y - 100.0) / 100.0], None);
    let (optimum, _) = run(&problem(Goal::MinimizeF, 1, 40, 1), 1, &CancelFlag::new(), evaluate, |_| true).unwrap();
    assert!(optimum.best.is_none());
    let least = optimum.least_violating().unwrap();
    assert!(optimum.history.iter().all(|t| t.violation >= least.violation));
}

#[test]
fn stops_when_the_consumer_goes_away() {
    let opt = problem(Goal::MinimizeF, 0, 200, 2);
    let mut seen = 0;
    let stopped = run(&opt, 1, &CancelFlag::new(), paraboloid(Goal::MinimizeF, vec![], None), |_| {
        seen += 1;
        seen < 5
    });
    assert!(stopped.is_err());
    assert_eq!(seen, 5);
}

#[test]
fn validation_names_the_field() {
    let check = |variables: Vec<Variable>, evaluations: usize, starts: usize| {
        Optimization::new(variables, Sense::Minimize, 0, evaluations, starts, LIMITS).unwrap_err().field
    };
    let box_ = |lower, upper| Variable { lower, upper, start: None };
    assert_eq!(check(vec![box_(0.0, 1.0), box_(2.0, 1.0)], 10, 1), "variables[1].bounds");
    assert_eq!(check(vec![box_(0.0, f64::NAN)], 10, 1), "variables[0].bounds");
    assert_eq!(check(vec![Variable { start: Some(2.0), ..box_(0.0, 1.0) }], 10, 1), "variables[0].start");
    assert_eq!(check(vec![box_(0.0, 1.0)], 1001, 1), "max_evaluations");
    assert_eq!(check(vec![box_(0.0, 1.0)], 5, 2), "max_evaluations");
    assert_eq!(check(vec![box_(0.0, 1.0)], 10, 0), "starts");
    assert_eq!(check(vec![], 10, 1), "variables");
}
