//! The speed-ups change no result: the warm-started cond(J_x) of the cycle collector equals the
//! SVD's, and shaped output (`output.fields`, `output.every`) equals the full response filtered.

use crusher_cycle::api::routes::{LOADED_EXAMPLE, PAPER_EXAMPLE};
use crusher_cycle::config::Limits;
use crusher_cycle::engine::BLOCK_SAMPLES;
use crusher_cycle::engine::{run_dynamics, run_kinematics, run_loaded_dynamics, OutputSpec};
use crusher_cycle::model::dynamics::{inverse_dynamics, LegModel, Wrench};
use crusher_cycle::model::kinematics::inverse_kinematics;
use crusher_cycle::model::lane::BATCH;
use crusher_cycle::model::math::Vec3;
use crusher_cycle::model::math::{condition_number_svd, ConditionTracker};
use crusher_cycle::wire::analysis;
use crusher_cycle::wire::output::to_json;
use crusher_cycle::wire::CycleRequest;
use serde_json::{json, Map, Value};

/// cond(J_x) of the paper cycle is moderate (≈ 10), where ~1e-10 relative is asked; the SVD is
/// itself accurate to a few ε·cond there.
const CONDITION_TOLERANCE: f64 = 1e-10;

fn paper_request() -> CycleRequest {
    serde_json::from_str(PAPER_EXAMPLE).expect("example parses")
}

#[test]
fn collector_condition_equals_the_svd_over_the_paper_cycle() {
    let input = paper_request().to_model(1_000_000).expect("example is valid");
    let series = run_kinematics(&input, &OutputSpec::ALL).expect("analysable");
    // The engine walks the grid in BATCH contiguous runs, one lockstep lane each: every lane
    // must equal a scalar tracker walking the same run, bit for bit.
    let run = input.time.count.div_ceil(BATCH);
    let mut tracker = ConditionTracker::new();
    for (k, (t, cond)) in input.time.times().zip(&series.jacobian_condition).enumerate() {
        if k % run == 0 {
            tracker = ConditionTracker::new();
        }
        let kin = inverse_kinematics(&input.design, &input.trajectory.state(t)).expect("regular");
        let svd = condition_number_svd(&kin.twist_jacobian);
        assert!((cond - svd).abs() <= CONDITION_TOLERANCE * svd, "t = {t}: collector {cond} vs SVD {svd}");
        assert_eq!(
            tracker.condition(&kin.twist_jacobian).to_bits(),
            cond.to_bits(),
            "t = {t}: the lane equals the scalar tracker"
        );
        // Cold on the first sample of a run; along the smooth paper trajectory every later one
        // is certified from the warm start (the fast path is the one in use).
        assert_eq!(tracker.warm_started(), k % run > 0, "t = {t}");
    }
}

/// The engine computes four samples in lockstep (AVX2 where the CPU has it): every sample's
/// kinematics and forces equal the one-sample kernels', bit for bit, for every leg model.
#[test]
fn lockstep_cycle_equals_the_one_sample_kernels_bit_for_bit() {
    for model in [LegModel::Full, LegModel::Paper, LegModel::Massless] {
        let mut input = paper_request().to_model(1_000_000).expect("example is valid");
        input.leg_model = model;
        let series = run_dynamics(&input, None, &OutputSpec::ALL).expect("analysable");
        for (k, t) in input.time.times().enumerate() {
            let state = input.trajectory.state(t);
            let kin = inverse_kinematics(&input.design, &state).expect("regular");
            let forces =
                inverse_dynamics(model, &input.design, &state, &kin, &input.gravity, &Wrench::ZERO).expect("regular");
            for i in 0..6 {
                let leg = &series.columns.legs[i].kinematics;
                let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
                assert!(same(leg.length[k], kin.legs[i].length), "{model:?} t = {t} leg {i} length");
                assert!(same(leg.velocity[k], kin.legs[i].velocity), "{model:?} t = {t} leg {i} velocity");
                assert!(same(leg.acceleration[k], kin.legs[i].acceleration), "{model:?} t = {t} leg {i} acceleration");
                assert!(same(series.columns.legs[i].force[k], forces.force[i]), "{model:?} t = {t} leg {i} force");
            }
        }
    }
}

/// The old shaping, computed independently: the whole response as a `Value`, decimated, filtered.
#[test]
fn one_pass_loaded_dynamics_equals_two_independent_runs() {
    // The loaded cycle shares one kinematics pass (and one cond(J_x) tracker) between the loaded
    // and the no-load forces; that must change nothing against two separate runs.
    let input = paper_request().to_model(1_000_000).expect("example is valid");
    let load: Vec<Wrench> = input
        .time
        .times()
        .map(|t| Wrench {
            force: Vec3::new(800.0 * (3.0 * t).sin(), -500.0 * t.cos(), -4000.0 - 900.0 * (2.0 * t).sin()),
            moment: Vec3::new(60.0 * t.cos(), 45.0 * (5.0 * t).sin(), -20.0),
        })
        .collect();
    let (loaded, no_load) = run_loaded_dynamics(&input, &load, &OutputSpec::ALL).expect("analysable");
    assert_eq!(loaded, run_dynamics(&input, Some(&load), &OutputSpec::ALL).expect("analysable"));
    assert_eq!(no_load, run_dynamics(&input, None, &OutputSpec::ALL).expect("analysable"));
    assert_ne!(loaded.columns.legs, no_load.columns.legs, "the load changes the forces");
    // A wrench series of the wrong length names the field, as for one run.
    let short = run_loaded_dynamics(&input, &load[1..], &OutputSpec::ALL).expect_err("one wrench short");
    assert_eq!(
        short.to_string(),
        run_dynamics(&input, Some(&load[1..]), &OutputSpec::ALL).expect_err("one wrench short").to_string()
    );
}

fn shaped_reference(full: &Value, every: usize, fields: Option<&[&str]>) -> Value {
    let Value::Object(map) = full else { panic!("an object") };
    let samples = map["t"].as_array().expect("t").len();
    let every = every.max(1);
    fn decimate(v: &Value, samples: usize, every: usize) -> Value {
        match v {
            Value::Array(items) if items.len() == samples => {
                Value::Array(items.iter().step_by(every).cloned().collect())
            }
            Value::Array(items) => Value::Array(items.iter().map(|x| decimate(x, samples, every)).collect()),
            Value::Object(m) => {
                Value::Object(m.iter().map(|(k, x)| (k.clone(), decimate(x, samples, every))).collect())
            }
            other => other.clone(),
        }
    }
    let not_series = ["summary", "energy", "size_reduction", "chamber", "warnings"];
    let shaped: Map<String, Value> = map
        .iter()
        .filter(|(k, _)| fields.is_none_or(|f| f.contains(&k.as_str())))
        .map(|(k, v)| {
            (k.clone(), if not_series.contains(&k.as_str()) { v.clone() } else { decimate(v, samples, every) })
        })
        .collect();
    Value::Object(shaped)
}

/// `request` answered with `output` {every, fields} (`None`: no `output`), as JSON.
fn answer(request: &Value, output: Option<(usize, Option<&[&str]>)>) -> Value {
    let mut request = request.clone();
    if let Some((every, fields)) = output {
        request["output"] = json!({"every": every, "fields": fields});
    }
    let request: CycleRequest = serde_json::from_value(request).expect("request parses");
    let response = analysis::cycle(&request, &Default::default(), &Limits::default()).expect("analysable");
    serde_json::from_slice(&to_json(&response, false).expect("serialises")).expect("JSON")
}

/// A shaped answer (shaped before computing: the engine keeps only the returned series) equals
/// the full answer filtered and decimated afterwards, exactly; the summary and energies of a
/// summary-only answer are those of the full answer bit for bit (the same reductions, in the
/// same order). Paper example (hand zones) and loaded example (chamber), and a grid of several
/// engine blocks.
#[test]
fn shaped_output_equals_the_filtered_full_response() {
    let paper: Value = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    let loaded: Value = serde_json::from_str(LOADED_EXAMPLE).expect("example parses");
    let mut long = paper.clone();
    // 2.5 engine blocks of samples.
    long["time"] = json!({"start": 0.0, "end": 0.01 * (5 * BLOCK_SAMPLES / 2) as f64, "step": 0.01});
    for request in [&paper, &loaded, &long] {
        let full = answer(request, None);
        let cases: [(usize, Option<&[&str]>); 6] = [
            (1, Some(&["summary", "energy"])),
            (1, Some(&["energy", "summary", "legs"])),
            (7, None),
            (7, Some(&["summary", "power"])),
            (10, Some(&["t", "legs"])),
            (3, Some(&["crushing_wrench", "chamber", "size_reduction", "power_no_load"])),
        ];
        for (every, fields) in cases {
            let shaped = answer(request, Some((every, fields)));
            assert_eq!(shaped, shaped_reference(&full, every, fields), "every {every}, fields {fields:?}");
        }
    }
}

/// An unknown `output.fields` name is refused before anything is computed, naming the entry.
#[test]
fn unknown_output_field_is_a_422_naming_it() {
    let mut request: Value = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    request["output"] = json!({"fields": ["summary", "forces"]});
    let request: CycleRequest = serde_json::from_value(request).expect("request parses");
    let error = analysis::cycle(&request, &Default::default(), &Limits::default()).expect_err("unknown field");
    let problem = error.problem();
    assert_eq!(problem.field.as_deref(), Some("output.fields[1]"), "{problem:?}");
}
