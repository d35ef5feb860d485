//! Cooperative cancellation (model/progress.rs): every long loop returns `Cancelled` within a
//! bounded amount of work once its flag is raised, and the concurrency slot comes back when the
//! work ends. Steps are counted by the mechanism itself (`progress::Counts`), not timed.

use crate::common;

use std::time::Duration;

use axum::body::Body;
use axum::http::{header, Request};

use crusher_cycle::api::app;
use crusher_cycle::api::routes::LOADED_EXAMPLE;
use crusher_cycle::config::Limits;
use crusher_cycle::engine::IgnoredFields;
use crusher_cycle::engine::{self, ChamberPeriod, CycleInput, EngineError, LoadError};
use crusher_cycle::model::chamber::pressure::PressureLaw;
use crusher_cycle::model::chamber::Chamber;
use crusher_cycle::model::comminution::{
    Breakage, Distribution, FractionUnit, Selection, SizeClasses, SizeReduction, Zone, MAX_SIEVES, MAX_ZONES,
};
use crusher_cycle::model::forward_kinematics::{forward_kinematics_series, FkError, FkOptions};
use crusher_cycle::model::math::Vec6;
use crusher_cycle::model::progress::{self, CancelFlag, Counts, WORK_CHECK_EVERY};
use crusher_cycle::model::trajectory::{fit_harmonic, OmegaChoice};
use crusher_cycle::wire::{analysis, parse_json, RequestError};
use crusher_cycle::wire::{CalibrateRequest, CycleRequest};
use serde_json::{json, Value};

/// Run `work` with its flag raised before it starts, and once without a flag raised.
fn cancelled_and_not<R>(work: impl Fn() -> R) -> ((R, Counts), (R, Counts)) {
    let raised = CancelFlag::new();
    raised.cancel();
    (progress::track(raised, &work), progress::track(CancelFlag::new(), &work))
}

/// The loaded example: the cycle input and its chamber.
fn loaded() -> (CycleInput, Chamber, Value) {
    let request = parse_json::<CycleRequest>(LOADED_EXAMPLE.as_bytes()).unwrap().value;
    let input = request.to_model(Limits::default().max_samples).unwrap();
    let chamber = request.crushing.as_ref().unwrap().chamber.as_ref().unwrap().to_model().unwrap();
    (input, chamber, serde_json::from_str(LOADED_EXAMPLE).unwrap())
}

/// A cancelled loop stopped at its first check: at most one check interval of work plus the
/// largest single step (`step`), while the whole computation is several intervals.
fn assert_stopped_early(cancelled: Counts, whole: Counts, step: u64) {
    assert!(cancelled.work <= WORK_CHECK_EVERY + step, "cancelled after {cancelled:?}");
    assert!(whole.work > 4 * (WORK_CHECK_EVERY + step), "the whole computation is only {whole:?}");
}

#[test]
fn chamber_zones_and_gaps_stop_once_cancelled() {
    let (input, chamber, raw) = loaded();
    let dto = &raw["crushing"]["chamber"];
    let gravity = dto["gravity"].as_f64().unwrap_or(9.80665);
    let levels = dto["profile_levels"].as_u64().unwrap_or(5) as usize;
    let period = engine::period(&input).unwrap();
    let ((stopped, at), (done, whole)) =
        cancelled_and_not(|| ChamberPeriod::new(&input, &chamber, period, gravity, levels, &PressureLaw::default()));
    assert!(stopped.unwrap_err().is_cancelled());
    // The gaps and cell states run four samples in lockstep over the period: a step is one
    // sector (or gap height) over every sample of the period.
    let step = done.expect("analysable").motion.period_len() as u64;
    assert_stopped_early(at, whole, step);
}

#[test]
fn calibration_with_a_cycle_survey_stops_once_cancelled() {
    // The survey's zones come from the loaded example's chamber: derived inside the tracking.
    let (input, chamber, raw) = loaded();
    let request = parse_json::<CycleRequest>(LOADED_EXAMPLE.as_bytes()).unwrap().value;
    let (_, feed) = request.crushing.as_ref().unwrap().feed.to_model().unwrap();
    let body = json!({ "surveys": [{ "cycle": raw, "product": { "passing": feed.passing() } }], "max_iterations": 1 });
    let calibration: CalibrateRequest = serde_json::from_value(body).unwrap();
    let limits = Limits::default();
    let ((stopped, at), (done, whole)) =
        cancelled_and_not(|| analysis::calibrate(&calibration, &IgnoredFields::default(), &limits));
    assert!(matches!(stopped, Err(RequestError::Unanalysable(EngineError::Cancelled { .. }))), "{:?}", stopped.err());
    assert!(done.is_ok(), "{:?}", done.err());
    let period = engine::period(&input).unwrap();
    let step =
        ChamberPeriod::new(&input, &chamber, period, 9.80665, 5, &PressureLaw::default()).unwrap().motion.period_len();
    assert_stopped_early(at, whole, step as u64);
}

#[test]
fn crushing_load_stops_once_cancelled() {
    let (input, chamber, _) = loaded();
    let period = engine::period(&input).unwrap();
    let law = PressureLaw::default();
    let chamber_period = ChamberPeriod::new(&input, &chamber, period, 9.80665, 5, &law).unwrap();
    let cells: u64 = chamber_period.cycle.zones.iter().map(|z| z.cells.len() as u64).sum();
    let ((stopped, at), (done, whole)) = cancelled_and_not(|| chamber_period.load(&input, &chamber, &law, &[]));
    assert!(matches!(stopped, Err(LoadError::Chamber(ref v)) if v.is_cancelled()), "{stopped:?}");
    assert!(done.is_ok());
    assert_stopped_early(at, whole, cells);
}

#[test]
fn harmonic_fit_stops_once_cancelled() {
    // Inside the search bound (MAX_SEARCH_WORK): ~8000 trial ω × 2000 samples × 4 harmonics.
    let (n, order) = (2000usize, 4usize);
    let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
    let q: Vec<Vec6> =
        t.iter().map(|&t| Vec6::from_fn(|j, _| (j as f64 + 1.0) * (2.3 * t).sin() + 0.1 * (4.6 * t).cos())).collect();
    let ((stopped, at), (done, whole)) = cancelled_and_not(|| fit_harmonic(&t, &q, order, OmegaChoice::Estimate(None)));
    assert!(stopped.as_ref().is_err_and(|e| e.is_cancelled()), "{:?}", stopped.err());
    assert!(done.is_ok(), "{:?}", done.err());
    // The largest step: one block of least-squares rows, or one trial frequency of the periodogram.
    assert_stopped_early(at, whole, 256.max(1 + (n * order) as u64 / 64));
}

#[test]
fn forward_kinematics_stops_once_cancelled() {
    let (input, _, _) = loaded();
    let d = &input.design;
    let home: [f64; 6] = std::array::from_fn(|i| (d.home + d.platform_joints[i] - d.base_joints[i]).norm());
    let rows = vec![home; 20_000];
    let options = FkOptions { tolerance: 1e-12, max_iterations: 50, max_condition: 1e4 };
    let ((stopped, at), (done, whole)) = cancelled_and_not(|| forward_kinematics_series(d, &rows, None, &options));
    assert_eq!(stopped.unwrap_err().1, FkError::Cancelled);
    assert!(done.is_ok());
    assert_stopped_early(at, whole, 1);
}

#[test]
fn size_reduction_stops_once_cancelled() {
    let sieves: Vec<f64> = (0..MAX_SIEVES).map(|k| 0.2 * 0.97f64.powi(k as i32)).collect();
    let classes = SizeClasses::new(&sieves, None).unwrap();
    let mut retained = vec![0.0; classes.len()];
    retained[0] = 1.0;
    let feed = Distribution::from_retained(&classes, &retained, FractionUnit::Fraction).unwrap();
    let zones: Vec<Zone> = (0..MAX_ZONES).map(|_| Zone::new(0.2, 0.01, 0.0125, 0.1).unwrap()).collect();
    let model =
        SizeReduction::new(classes, feed, zones, Selection::default(), Breakage::default(), PressureLaw::default())
            .unwrap();
    let n = MAX_SIEVES as u64 + 1;
    let ((stopped, at), (done, whole)) = cancelled_and_not(|| model.run());
    assert!(stopped.unwrap_err().is_cancelled());
    assert!(done.is_ok());
    assert_stopped_early(at, whole, 1 + n * n / 1024);
}

/// `crusher_heavy_requests_in_flight` from `/metrics`.
async fn in_flight(router: &axum::Router) -> f64 {
    let request = Request::get("/metrics").body(Body::empty()).unwrap();
    let text = String::from_utf8(common::send_to(router.clone(), request).await.raw).unwrap();
    let line = text.lines().find(|l| l.starts_with("crusher_heavy_requests_in_flight ")).unwrap();
    line.rsplit(' ').next().unwrap().parse().unwrap()
}

/// Poll `/metrics` until no analysis holds a slot (bounded: a hang fails the test).
async fn wait_for_free_slots(router: &axum::Router) {
    for _ in 0..400 {
        if in_flight(router).await == 0.0 {
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("a slot is still held 2 s after the work was cancelled");
}

fn post(path: &str, body: &Value) -> Request<Body> {
    let body = Body::from(serde_json::to_vec(body).unwrap());
    Request::post(path).header(header::CONTENT_TYPE, "application/json").body(body).unwrap()
}

/// A heavy loaded cycle: the chamber example at many samples.
fn heavy_request() -> Value {
    let mut request: Value = serde_json::from_str(LOADED_EXAMPLE).unwrap();
    let start = request["time"]["start"].as_f64().unwrap_or(0.0);
    request["time"] = json!({"start": start, "end": start + 150.0, "step": 0.001});
    request
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_timed_out_analysis_gives_its_slot_back() {
    let router = app(Limits { timeout_ms: 50, max_concurrent: 1, ..Limits::default() });
    let reply = common::send_to(router.clone(), post("/v1/cycle", &heavy_request())).await;
    assert_eq!(reply.status.as_u16(), 504, "{}", reply.short());
    wait_for_free_slots(&router).await;
    let light = common::send_to(router.clone(), post("/v1/kinematics", &common::paper_example())).await;
    assert_eq!(light.status.as_u16(), 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_abandoned_analysis_gives_its_slot_back() {
    let router = app(Limits { max_concurrent: 1, ..Limits::default() });
    let call = tokio::spawn(common::send_to(router.clone(), post("/v1/cycle", &heavy_request())));
    // Wait until the analysis holds its slot, then drop the request as a disconnect would.
    for _ in 0..400 {
        if in_flight(&router).await == 1.0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert_eq!(in_flight(&router).await, 1.0);
    call.abort();
    wait_for_free_slots(&router).await;
}

/// A sweep of heavy points on two workers: each worker runs its point under the sweep's flag.
fn heavy_sweep() -> Value {
    json!({"base": heavy_request(), "axes": [{"path": "/trajectory/gyration/omega", "values": [30.0, 31.0, 32.0, 33.0]}]})
}

fn sweep_limits() -> Limits {
    Limits { max_concurrent: 2, sweep_threads: 2, ..Limits::default() }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_timed_out_sweep_gives_every_slot_back() {
    let router = app(Limits { sweep_timeout_ms: 50, ..sweep_limits() });
    let reply = common::send_to(router.clone(), post("/v1/sweep", &heavy_sweep())).await;
    assert_eq!(reply.status.as_u16(), 504, "{}", reply.short());
    wait_for_free_slots(&router).await;
}

/// A client that goes away (JSON answer or NDJSON stream) stops the remaining points and the
/// running ones: both workers give their slots back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_abandoned_sweep_gives_every_slot_back() {
    for accept in ["application/json", "application/x-ndjson"] {
        let router = app(sweep_limits());
        let mut request = post("/v1/sweep", &heavy_sweep());
        request.headers_mut().insert(header::ACCEPT, accept.parse().unwrap());
        let call = tokio::spawn(common::send_to(router.clone(), request));
        for _ in 0..400 {
            if in_flight(&router).await == 2.0 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        assert_eq!(in_flight(&router).await, 2.0, "the sweep holds one slot per worker ({accept})");
        call.abort();
        wait_for_free_slots(&router).await;
    }
}
