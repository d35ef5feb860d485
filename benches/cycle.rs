//! Speed of the dynamics: per-sample inverse dynamics (`full`) and a whole paper-example cycle
//! (2001 samples, in process, JSON serialisation included). `cargo bench --bench cycle`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion};
use criterion::measurement::WallTime;
use crusher_cycle::api::analysis;
use crusher_cycle::api::dto::CycleRequest;
use crusher_cycle::api::routes::PAPER_EXAMPLE;
use crusher_cycle::config::Limits;
use crusher_cycle::engine::CycleInput;
use crusher_cycle::model::dynamics::{lagrange, massless, newton_euler, Wrench};
use crusher_cycle::model::kinematics::{inverse_kinematics, Kinematics};
use crusher_cycle::model::math::{condition_number, condition_number_svd};
use crusher_cycle::model::pose::PoseState;

/// Run `work` over a few representative samples of the cycle, one per iteration.
fn bench_samples<R>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    input: &CycleInput,
    samples: &[(PoseState, Kinematics)],
    work: impl Fn(&CycleInput, &PoseState, &Kinematics) -> R,
) {
    group.bench_function(name, |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % samples.len();
            let (state, kin) = &samples[k];
            work(black_box(input), black_box(state), black_box(kin))
        })
    });
}

fn per_sample(c: &mut Criterion) {
    let request: CycleRequest = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    let input = request.to_model(1_000_000).expect("example is valid");
    let samples: Vec<_> = (0..16)
        .map(|k| {
            let state = input.trajectory.state(k as f64 * 0.27);
            let kin = inverse_kinematics(&input.design, &state).expect("regular");
            (state, kin)
        })
        .collect();
    let mut group = c.benchmark_group("per_sample");
    bench_samples(&mut group, "newton_euler_full", &input, &samples, |i, s, k| {
        newton_euler(&i.design, s, k, &i.gravity, &Wrench::ZERO)
    });
    bench_samples(&mut group, "lagrange_paper", &input, &samples, |i, s, k| {
        lagrange(&i.design, s, k, &i.gravity, &Wrench::ZERO)
    });
    bench_samples(&mut group, "massless", &input, &samples, |i, s, k| {
        massless(&i.design, s, k, &i.gravity, &Wrench::ZERO)
    });
    bench_samples(&mut group, "inverse_kinematics", &input, &samples, |i, s, _| inverse_kinematics(&i.design, s));
    bench_samples(&mut group, "condition_number_gram", &input, &samples, |_, _, k| {
        condition_number(&k.twist_jacobian)
    });
    // Baseline in the same run: the SVD-based condition number used before.
    bench_samples(&mut group, "condition_number_svd", &input, &samples, |_, _, k| {
        condition_number_svd(&k.twist_jacobian)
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
