//! A sweep of 8 loaded-example points against the same 8 points as sequential single calls
//! (`wire::evaluate_point`, the `/v1/cycle` path), in alternating rounds so both see the
//! same machine load; prints the median of each and the ratio (issue #16: ≤ 0.75 on 2 cores).
//! `cargo bench --bench sweep [-- ROUNDS]`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use crusher_cycle::api::routes::LOADED_EXAMPLE;
use crusher_cycle::config::Limits;
use crusher_cycle::engine::progress::CancelFlag;
use crusher_cycle::wire::{evaluate_point, evaluator, SweepRequest};
use serde_json::{json, Value};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a bare number sets the rounds.
    let rounds: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(15);
    let limits = Limits::default();
    let base: Value = serde_json::from_str(LOADED_EXAMPLE).expect("example parses");
    let omegas: Vec<f64> = (0..8).map(|k| 26.0 + k as f64).collect();
    let body = json!({"base": base, "axes": [{"path": "/trajectory/gyration/omega", "values": omegas}]});
    let request: SweepRequest = serde_json::from_str(&body.to_string()).expect("sweep parses");
    let study = request.to_model(&limits).expect("sweep is valid");
    let points: Vec<Value> = (0..8).map(|i| study.request(i).expect("point")).collect();
    let indices: Vec<usize> = (0..8).collect();
    let threads = limits.sweep_threads();
    let flag = CancelFlag::new();
    let sequential = || {
        for p in &points {
            let outcome = evaluate_point(black_box(p), &limits).expect("not cancelled");
            assert_eq!(outcome.status, 200);
        }
    };
    let swept = || {
        let (done, _) = study.run(&indices, threads, &flag, evaluator(&limits, None), |_| true).expect("not stopped");
        assert!(done.iter().all(|p| p.status == 200));
    };
    sequential();
    swept();
    let (mut seq, mut par) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let t = Instant::now();
        sequential();
        seq.push(t.elapsed());
        let t = Instant::now();
        swept();
        par.push(t.elapsed());
    }
    let (s, p) = (median(seq), median(par));
    println!("8 loaded-example points, {rounds} alternating rounds, {threads} sweep threads");
    println!("sequential single calls: median {:.2} ms", s.as_secs_f64() * 1e3);
    println!("sweep:                   median {:.2} ms", p.as_secs_f64() * 1e3);
    println!("ratio sweep / sequential: {:.3}", p.as_secs_f64() / s.as_secs_f64());
}
