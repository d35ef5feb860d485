//! Speed of the dynamics: per-sample inverse dynamics (`full`) and a whole paper-example cycle
//! (2001 samples, in process, JSON serialisation included). `cargo bench --bench cycle`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use crusher_cycle::api::analysis;
use crusher_cycle::api::dto::CycleRequest;
use crusher_cycle::api::routes::PAPER_EXAMPLE;
use crusher_cycle::config::Limits;
use crusher_cycle::model::dynamics::{lagrange, massless, newton_euler, Wrench};
use crusher_cycle::model::kinematics::inverse_kinematics;
use crusher_cycle::model::math::{condition_number, condition_number_svd};

fn per_sample(c: &mut Criterion) {
    let request: CycleRequest = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    let input = request.to_model(1_000_000).expect("example is valid");
    // A few representative samples along the cycle.
    let samples: Vec<_> = (0..16)
        .map(|k| {
            let state = input.trajectory.state(k as f64 * 0.27);
            let kin = inverse_kinematics(&input.design, &state).expect("regular");
            (state, kin)
        })
        .collect();
    let mut group = c.benchmark_group("per_sample");
    group.bench_function("newton_euler_full", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            let (state, kin) = &samples[k];
            newton_euler(black_box(&input.design), black_box(state), black_box(kin), &input.gravity, &Wrench::ZERO)
        })
    });
    group.bench_function("lagrange_paper", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            let (state, kin) = &samples[k];
            lagrange(black_box(&input.design), black_box(state), black_box(kin), &input.gravity, &Wrench::ZERO)
        })
    });
    group.bench_function("massless", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            let (state, kin) = &samples[k];
            massless(black_box(&input.design), black_box(state), black_box(kin), &input.gravity, &Wrench::ZERO)
        })
    });
    group.bench_function("inverse_kinematics", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            inverse_kinematics(black_box(&input.design), black_box(&samples[k].0))
        })
    });
    group.bench_function("condition_number_gram", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            condition_number(black_box(&samples[k].1.twist_jacobian))
        })
    });
    // Baseline in the same run: the SVD-based condition number used before.
    group.bench_function("condition_number_svd", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            condition_number_svd(black_box(&samples[k].1.twist_jacobian))
        })
    });
    group.finish();
}

fn whole_cycle(c: &mut Criterion) {
    let request: CycleRequest = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    let limits = Limits::default();
    let mut group = c.benchmark_group("cycle");
    group.sample_size(30);
    group.bench_function("paper_example_2001_samples_with_json", |b| {
        b.iter(|| {
            let response = analysis::cycle(black_box(&request), &[], &limits).expect("analysable");
            serde_json::to_vec(&response).expect("serialises")
        })
    });
    group.bench_function("paper_example_2001_samples_engine_only", |b| {
        b.iter(|| analysis::cycle(black_box(&request), &[], &limits).expect("analysable"))
    });
    group.finish();
}

criterion_group!(benches, per_sample, whole_cycle);
criterion_main!(benches);
