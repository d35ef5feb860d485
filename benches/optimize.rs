//! The optimiser's own overhead (issue #32: below 1 % of the run): the worked example of
//! docs/API.md#optimisation (48 evaluations) against the same 48 points as sequential single
//! calls (`wire::evaluate_point`, the `/v1/cycle` path), in alternating rounds so both see the
//! same machine load; prints the medians and the overhead (run − cycles) / run.
//! `cargo bench --bench optimize [-- ROUNDS]`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use crusher_cycle::api::routes::LOADED_EXAMPLE;
use crusher_cycle::config::Limits;
use crusher_cycle::engine::progress::CancelFlag;
use crusher_cycle::wire::{evaluate_point, evaluator, OptimizeRequest};
use serde_json::{json, Value};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a bare number sets the rounds.
    let rounds: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(5);
    let limits = Limits::default();
    let mut base: Value = serde_json::from_str(LOADED_EXAMPLE).expect("example parses");
    base["time"] = json!({"periods": 1, "samples_per_period": 400});
    let request: OptimizeRequest = serde_json::from_value(json!({
        "base": base,
        "variables": [{"path": "/trajectory/gyration/eccentric_angle", "bounds": [0.0015, 0.005]},
                      {"path": "/trajectory/gyration/omega", "bounds": [20.0, 40.0]}],
        "objective": {"minimize": "/energy/specific_energy",
                      "subject_to": [{"pointer": "/size_reduction/p80", "max": 0.026},
                                     {"pointer": "/summary/force_within_rating", "equals": true}]},
        "max_evaluations": 48
    }))
    .expect("request parses");
    let problem = request.to_model(&limits).expect("request is valid");
    let flag = CancelFlag::new();
    let optimised = || problem.run(1, &flag, evaluator(&limits, None), |_| true).expect("not stopped").0;
    let report = optimised();
    // The same points, built as the optimiser builds them.
    let points: Vec<Value> = report
        .history
        .iter()
        .map(|e| {
            let values: Vec<f64> = e.values.0.iter().map(|(_, v)| v.as_f64().expect("a number")).collect();
            problem.request(&values).expect("point")
        })
        .collect();
    let cycles = || {
        for p in &points {
            black_box(evaluate_point(black_box(p), &limits).expect("not cancelled"));
        }
    };
    // Everything but the cycles: the same run with each point's answer looked up (the method,
    // the requests, the result parsing and the report), so its time is the optimiser's own.
    let answers: Vec<(Vec<u64>, _)> = report
        .history
        .iter()
        .zip(&points)
        .map(|(e, p)| {
            let key: Vec<u64> = e.values.0.iter().map(|(_, v)| v.as_f64().expect("a number").to_bits()).collect();
            (key, evaluate_point(p, &limits).expect("not cancelled"))
        })
        .collect();
    let paths: Vec<String> = report.history[0].values.0.iter().map(|(p, _)| p.clone()).collect();
    let replay = |request: Result<Value, _>| {
        let request: Value = request.ok()?;
        let key: Vec<u64> = paths
            .iter()
            .map(|p| request.pointer(p).and_then(Value::as_f64).map(f64::to_bits))
            .collect::<Option<_>>()?;
        answers.iter().find(|(k, _)| *k == key).map(|(_, outcome)| outcome.clone())
    };
    let mut own = Vec::new();
    for _ in 0..rounds * 20 {
        let t = Instant::now();
        let replayed = problem.run(1, &flag, replay, |_| true).expect("not stopped").0;
        own.push(t.elapsed());
        assert_eq!(replayed.evaluations, report.evaluations);
    }
    let (mut run, mut seq) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let t = Instant::now();
        black_box(optimised());
        run.push(t.elapsed());
        let t = Instant::now();
        cycles();
        seq.push(t.elapsed());
    }
    let (r, s) = (median(run), median(seq));
    println!("worked example, {} evaluations, {rounds} alternating rounds", points.len());
    println!("optimisation:            median {:.1} ms", r.as_secs_f64() * 1e3);
    println!("the same cycles alone:   median {:.1} ms", s.as_secs_f64() * 1e3);
    println!("overhead (run - cycles) / run: {:.2} %", 100.0 * (r.as_secs_f64() - s.as_secs_f64()) / r.as_secs_f64());
    let o = median(own);
    println!("the run with the answers looked up (the optimiser's own work): median {:.3} ms", o.as_secs_f64() * 1e3);
    println!("own work / run: {:.3} %", 100.0 * o.as_secs_f64() / r.as_secs_f64());
}
