//! Long grids on several threads (issue 18, engine/blocks.rs): the blocks of a grid are
//! independent, so an answer computed on four threads (granted whatever the machine's cores, so
//! the comparison is the same everywhere) equals the one-thread answer byte for byte, every
//! series included (cond(J_x) too: each block starts its own tracker whatever the thread), for
//! harmonic, sampled and gyration trajectories and the loaded cycle; cancellation
//! stops the worker threads as well.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use crusher_cycle::api::routes::{LOADED_EXAMPLE, PAPER_EXAMPLE};
use crusher_cycle::config::Limits;
use crusher_cycle::engine::{run_kinematics, EngineError, OutputSpec, BLOCK_SAMPLES};
use crusher_cycle::model::progress::{self, CancelFlag, ThreadBudget};
use crusher_cycle::wire::analysis;
use crusher_cycle::wire::output::to_json;
use crusher_cycle::wire::CycleRequest;
use serde_json::{json, Value};

/// A budget granting up to `extra` threads, recording the most it was asked for.
fn budget(extra: usize, asked: Arc<AtomicUsize>) -> ThreadBudget {
    Arc::new(move |wanted: usize| {
        asked.fetch_max(wanted, Ordering::Relaxed);
        (wanted.min(extra), Box::new(()))
    })
}

/// The `/v1/cycle` answer (JSON bytes) of `request` with `extra` threads granted beside this one,
/// and the most threads the engine asked for.
fn cycle_bytes(request: &Value, extra: usize) -> (Vec<u8>, usize) {
    let request: CycleRequest = serde_json::from_value(request.clone()).expect("request parses");
    let asked = Arc::new(AtomicUsize::new(0));
    let (answer, _) = progress::track_with_budget(CancelFlag::new(), budget(extra, asked.clone()), || {
        analysis::cycle(&request, &Default::default(), &Limits::default()).expect("analysable")
    });
    (to_json(&answer, false).expect("serialises"), asked.load(Ordering::Relaxed))
}

/// `request` over `blocks` engine blocks of its own step (a partial last block).
fn long(mut request: Value, blocks: f64) -> Value {
    let (start, step) = (request["time"]["start"].as_f64().unwrap_or(0.0), request["time"]["step"].as_f64().unwrap());
    let samples = (blocks * BLOCK_SAMPLES as f64) as usize;
    request["time"] = json!({"start": start, "end": start + step * (samples - 1) as f64, "step": step});
    request
}

fn assert_threads_change_nothing(name: &str, request: &Value) {
    let (one, asked_one) = cycle_bytes(request, 0);
    let (four, asked_four) = cycle_bytes(request, 3);
    assert!(asked_one >= 1 && asked_four >= 1, "{name}: the engine did not ask for threads");
    assert!(one == four, "{name}: the four-thread answer differs from the one-thread answer");
}

#[test]
fn harmonic_trajectory_on_four_threads_equals_one_thread() {
    let paper: Value = serde_json::from_str(PAPER_EXAMPLE).unwrap();
    assert_threads_change_nothing("harmonic", &long(paper, 4.3));
}

#[test]
fn sampled_trajectory_on_four_threads_equals_one_thread() {
    // The paper trajectory sampled at 400 points of one period, as a periodic spline.
    let paper: Value = serde_json::from_str(PAPER_EXAMPLE).unwrap();
    let request: CycleRequest = serde_json::from_value(paper.clone()).unwrap();
    let input = request.to_model(Limits::default().max_samples).unwrap();
    let period = std::f64::consts::TAU / 1.483;
    let t: Vec<f64> = (0..=400).map(|k| period * k as f64 / 400.0).collect();
    let pose: Vec<[f64; 6]> = t.iter().map(|&t| std::array::from_fn(|j| input.trajectory.state(t).q[j])).collect();
    let mut sampled = paper;
    sampled["trajectory"] = json!({"samples": {"t": t, "pose": pose, "periodic": true}});
    sampled["time"] = json!({"start": 0.0, "end": period, "step": period / (3.6 * BLOCK_SAMPLES as f64)});
    assert_threads_change_nothing("sampled", &sampled);
}

#[test]
fn gyration_and_the_loaded_cycle_on_four_threads_equal_one_thread() {
    let loaded: Value = serde_json::from_str(LOADED_EXAMPLE).unwrap();
    let mut gyration = loaded.clone();
    gyration.as_object_mut().unwrap().remove("crushing");
    assert_threads_change_nothing("gyration", &long(gyration, 2.7));
    // 2.2 blocks: the chamber's work cap (samples × sectors × zones × bands) allows no more.
    assert_threads_change_nothing("loaded cycle", &long(loaded, 2.2));
}

/// A raised flag stops every thread: the run ends (the worker threads are joined before it
/// returns) with `Cancelled`, having computed at most a few check intervals per thread.
#[test]
fn cancellation_stops_the_worker_threads() {
    let paper: Value = serde_json::from_str(PAPER_EXAMPLE).unwrap();
    let request: CycleRequest = serde_json::from_value(long(paper, 6.0)).unwrap();
    let input = request.to_model(Limits::default().max_samples).unwrap();
    let raised = CancelFlag::new();
    raised.cancel();
    let asked = Arc::new(AtomicUsize::new(0));
    let (result, counts) =
        progress::track_with_budget(raised, budget(3, asked.clone()), || run_kinematics(&input, &OutputSpec::NONE));
    assert!(matches!(result, Err(EngineError::Cancelled { .. })), "{result:?}");
    assert!(asked.load(Ordering::Relaxed) >= 1, "the run did not ask for threads");
    // Each of the four threads (this one and the three granted) stopped at its first check,
    // after one interval (the workers' own flag checks: engine/blocks.rs); their samples are
    // credited here.
    assert!(counts.samples <= 4 * progress::CHECK_EVERY, "{counts:?}");
    let whole = progress::track(CancelFlag::new(), || run_kinematics(&input, &OutputSpec::NONE)).1;
    assert!(whole.samples >= 6 * BLOCK_SAMPLES as u64 - 1, "{whole:?}");
}
