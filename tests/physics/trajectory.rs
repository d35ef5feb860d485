//! Trajectory sources (sampled, gyration), the harmonic fit, forward kinematics and the
//! workspace check (MODEL.md §2–3).

use crate::common::*;
use axum::body::Body;
use axum::http::{header, Request};
use crusher_cycle::model::csv::parse_sample_table;
use crusher_cycle::model::design::Design;
use crusher_cycle::model::forward_kinematics::{forward_kinematics, FkOptions};
use crusher_cycle::model::kinematics::inverse_kinematics;
use crusher_cycle::model::math::{euler_rate_matrix, rotation_zyx, Mat3, Vec3, Vec6};
use crusher_cycle::model::pose::PoseState;
use crusher_cycle::model::trajectory::{Gyration, Harmonic, Periodicity, Sampled, Trajectory};
use crusher_cycle::wire::CycleRequest;
use proptest::prelude::*;
use serde_json::{json, Value};

const TABLE2: &str = include_str!("../fixtures/seed_table2.csv");

fn paper_request() -> CycleRequest {
    serde_json::from_value(paper_example()).unwrap()
}

fn paper_design() -> Design {
    paper_request().design.to_model().unwrap()
}

fn paper_harmonic() -> Harmonic {
    match paper_request().trajectory.to_model(paper_design().home, 1_000_000).unwrap() {
        Trajectory::Harmonic(h) => h,
        other => panic!("paper example is harmonic, got {other:?}"),
    }
}

/// Samples of eq. 51 at spacing `h` over `periods` whole periods; the last interval is shortened
/// so that the last sample is exactly `periods·T` (and closes the period).
fn eq51_samples(h: f64, periods: u32) -> (Vec<f64>, Vec<Vec6>) {
    let harmonic = paper_harmonic();
    let end = f64::from(periods) * std::f64::consts::TAU / harmonic.omega;
    let mut t: Vec<f64> = (0..).map(|k| k as f64 * h).take_while(|&s| s < end - 0.25 * h).collect();
    t.push(end);
    let q = t.iter().map(|&s| harmonic.state(s).q).collect();
    (t, q)
}

// ------------------------------------------------------------------------------ sampled

/// Largest `|a_i|` of the reference design is 0.25 m: `|∂l/∂q_j| ≤ 1 + 0.25` per coordinate,
/// so a pose error `e` per coordinate moves a leg length by at most `6·1.25·e`.
const LEG_GAIN: f64 = 6.0 * 1.25;
/// Rounding allowance of the IK itself on ~0.5 m legs (m, m/s, m/s²).
const ROUNDING: f64 = 1e-13;

/// Hall & Meyer bounds of the cubic spline (`f⁗` bounded by `A ω⁴` for the largest amplitude):
/// value `5/384 h⁴`, slope `1/24 h³`, curvature `3/8 h²` times `‖f⁗‖`.
fn spline_bounds(h: f64) -> [f64; 3] {
    let harmonic = paper_harmonic();
    let amplitude = harmonic.cos.iter().chain(&harmonic.sin).map(|r| r.amax()).fold(0.0, f64::max);
    let f4 = amplitude * harmonic.omega.powi(4);
    [5.0 / 384.0 * h.powi(4) * f4, h.powi(3) / 24.0 * f4, 3.0 / 8.0 * h * h * f4]
}

#[test]
fn eq51_sampled_at_100_hz_gives_the_harmonic_leg_kinematics() {
    let design = paper_design();
    let harmonic = paper_harmonic();
    let h = 0.01;
    let (t, q) = eq51_samples(h, 2);
    let end = *t.last().unwrap();
    let sampled = Sampled::new(t, q, Periodicity::Periods(2), 1_000_000).unwrap();
    assert!((sampled.omega().unwrap() - harmonic.omega).abs() < 1e-12);
    let [e0, e1, e2] = spline_bounds(h);
    let tol = [LEG_GAIN * e0 + ROUNDING, LEG_GAIN * e1 + ROUNDING, LEG_GAIN * e2 + ROUNDING];
    let mut worst = [0.0_f64; 3];
    // Every 3.7 ms: knots, mid-intervals and the wrap at both ends.
    let steps = (end / 0.0037) as usize;
    for k in 0..=steps {
        let s = (k as f64 * 0.0037).min(end);
        let exact = inverse_kinematics(&design, &harmonic.state(s)).unwrap();
        let spline = inverse_kinematics(&design, &sampled.state(s)).unwrap();
        for (a, b) in exact.legs.iter().zip(spline.legs.iter()) {
            worst[0] = worst[0].max((a.length - b.length).abs());
            worst[1] = worst[1].max((a.velocity - b.velocity).abs());
            worst[2] = worst[2].max((a.acceleration - b.acceleration).abs());
        }
    }
    for i in 0..3 {
        assert!(worst[i] <= tol[i], "quantity {i}: error {:e} over bound {:e}", worst[i], tol[i]);
    }
}

#[test]
fn spline_error_orders_are_four_three_two() {
    // Natural spline, interior only (the natural end condition costs accuracy near the ends):
    // halving h divides the errors by about 2⁴, 2³, 2².
    let harmonic = paper_harmonic();
    let errors = |h: f64| {
        let (t, q) = eq51_samples(h, 3);
        let end = *t.last().unwrap();
        let s = Sampled::new(t, q, Periodicity::None, 1_000_000).unwrap();
        let mut e = [0.0_f64; 3];
        let mut x = end * 0.3;
        while x < end * 0.7 {
            let (a, b) = (harmonic.state(x), s.state(x));
            e[0] = e[0].max((a.q - b.q).amax());
            e[1] = e[1].max((a.q_dot - b.q_dot).amax());
            e[2] = e[2].max((a.q_ddot - b.q_ddot).amax());
            x += 0.00137;
        }
        e
    };
    let (coarse, fine) = (errors(0.08), errors(0.04));
    // Orders 4, 3, 2 with a 40 % allowance for the non-asymptotic constant.
    for (i, order) in [4, 3, 2].iter().enumerate() {
        let ratio = coarse[i] / fine[i];
        assert!(ratio > 0.6 * 2f64.powi(*order), "derivative {i}: ratio {ratio} for expected order {order}");
    }
}

#[tokio::test]
async fn sampled_json_request_matches_the_harmonic_request() {
    let (t, q) = eq51_samples(0.01, 1);
    let end = *t.last().unwrap();
    let mut harmonic = paper_example();
    harmonic["time"] = json!({"start": 0.0, "end": end, "step": 0.005});
    let mut sampled = harmonic.clone();
    let pose: Vec<Vec<f64>> = q.iter().map(|r| r.iter().copied().collect()).collect();
    sampled["trajectory"] = json!({"samples": {"t": t, "pose": pose, "periodic": true}});
    let (a, b) = (post_json("/v1/kinematics", &harmonic).await, post_json("/v1/kinematics", &sampled).await);
    assert_eq!(a.status, 200);
    assert_eq!(b.status, 200, "{}", b.body);
    let [e0, e1, e2] = spline_bounds(0.01);
    for leg in 0..6 {
        for (name, bound) in [("length", e0), ("velocity", e1), ("acceleration", e2)] {
            let (x, y) = (column(&a.body["legs"][leg][name]), column(&b.body["legs"][leg][name]));
            let worst = x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            assert!(worst <= LEG_GAIN * bound + ROUNDING, "leg {leg} {name}: {worst:e}");
        }
    }
}

/// Seed Table 2 exactly as printed: Time, AX, AY, AZ (rad), DX, DY, DZ (mm).
const TABLE2_ROWS: [[f64; 7]; 10] = [
    [0.0000E+00, -3.6704E-16, -2.2204E-16, -1.0644E-16, 3.5527E-15, -5.6843E-14, 0.0000E+00],
    [1.0000E-02, 5.6775E-04, 1.3695E-04, -1.3246E-03, 1.4558E-03, -2.5174E-01, 0.0000E+00],
    [2.0000E-02, 1.0441E-03, 3.1864E-04, -2.3878E-03, -3.0296E-03, -4.5261E-01, 0.0000E+00],
    [3.0000E-02, 1.5862E-03, 2.8426E-04, -3.5293E-03, -2.6240E-02, -6.6657E-01, 0.0000E+00],
    [3.7012E-02, 2.0335E-03, 1.9493E-04, -4.3315E-03, -2.8522E-02, -8.1314E-01, 0.0000E+00],
    [1.9980E+01, -3.9468E-02, -5.2918E-02, 7.5980E-02, -1.7257E+01, 1.4016E+01, 0.0000E+00],
    [1.9987E+01, -3.9775E-02, -5.2547E-02, 7.6331E-02, -1.7122E+01, 1.4074E+01, 0.0000E+00],
    [1.9990E+01, -3.9957E-02, -5.2380E-02, 7.6586E-02, -1.7053E+01, 1.4118E+01, 0.0000E+00],
    [1.9996E+01, -4.0095E-02, -5.2092E-02, 7.6557E-02, -1.6902E+01, 1.4104E+01, 0.0000E+00],
    [2.0000E+01, -4.0052E-02, -5.1936E-02, 7.6583E-02, -1.6836E+01, 1.4112E+01, 0.0000E+00],
];

#[test]
fn seed_table2_parses_exactly_as_printed() {
    let table = parse_sample_table(TABLE2, 100).unwrap();
    assert_eq!(table.t.len(), 10);
    for (k, row) in TABLE2_ROWS.iter().enumerate() {
        assert_eq!(table.t[k], row[0]);
        // Pose order [x, y, z, α, β, γ] = [DX, DY, DZ, AX, AY, AZ].
        assert_eq!(table.pose[k], Vec6::new(row[4], row[5], row[6], row[1], row[2], row[3]), "row {k}");
    }
}

#[tokio::test]
async fn table2_csv_in_a_cycle_request_is_relative_to_home_in_mm() {
    let design = paper_design();
    let mut request = paper_example();
    request["trajectory"] = json!({"samples": {"csv": TABLE2}});
    request["time"] = json!({"start": 0.0, "end": 0.03, "step": 0.01});
    let reply = post_json("/v1/kinematics", &request).await;
    assert_eq!(reply.status, 200, "{}", reply.body);
    // At the knots the spline equals the samples: compare with IK of home + DX…DZ (mm → m).
    for (k, row) in TABLE2_ROWS.iter().take(4).enumerate() {
        let p = design.home + Vec3::new(row[4], row[5], row[6]) * 1e-3;
        let q = Vec6::new(p.x, p.y, p.z, row[1], row[2], row[3]);
        let kin = inverse_kinematics(&design, &PoseState::at_rest(q)).unwrap();
        for (i, leg) in kin.legs.iter().enumerate() {
            let got = column(&reply.body["legs"][i]["length"])[k];
            assert!((got - leg.length).abs() < 1e-15, "row {k} leg {i}: {got} vs {}", leg.length);
        }
    }
    // The same table taken as absolute metres puts the mantle on the base: different lengths.
    request["trajectory"]["samples"]["relative_to_home"] = json!(false);
    request["trajectory"]["samples"]["units"] = json!({"length": "m"});
    let absolute = post_json("/v1/kinematics", &request).await;
    assert!(absolute.status == 200 || absolute.status == 422);
    assert_ne!(absolute.body, reply.body);
}

#[tokio::test]
async fn sampled_input_errors_name_the_field() {
    let mut request = paper_example();
    let samples = |t: Value| json!({"samples": {"t": t, "pose": vec![[0.0, 0.0, 0.45, 0.0, 0.0, 0.0]; 5]}});
    request["time"] = json!({"start": 0.0, "end": 0.3, "step": 0.1});
    request["trajectory"] = samples(json!([0.0, 0.1, 0.1, 0.3, 0.4]));
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("trajectory.samples.t[2]"));
    request["trajectory"] = samples(json!([0.0, 0.1, 0.2, 0.3, 0.4]));
    request["time"]["end"] = json!(0.5);
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("time.end"));
    request["time"]["end"] = json!(0.4);
    assert_eq!(post_json("/v1/kinematics", &request).await.status, 200);
    request["trajectory"] =
        json!({"samples": {"t": [0.0, 0.1, 0.2], "pose": vec![[0.0, 0.0, 0.45, 0.0, 0.0, 0.0]; 3]}});
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("trajectory.samples.t"));
    request["trajectory"] = json!({"samples": {"csv": "Time,AX,AY,AZ,DX,DY,DZ\n0,0,0,0,oops,0,0\n"}});
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("trajectory.samples.csv"));
    request["trajectory"] = json!({});
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("trajectory"));
    let mut two = paper_example();
    two["trajectory"]["gyration"] = json!({"omega": 1.0, "eccentric_angle": 0.02, "pivot": [0, 0, 1.0]});
    assert_problem(&post_json("/v1/kinematics", &two).await, 422, Some("trajectory"));
}

// ------------------------------------------------------------------------------ gyration

fn gyration(spin: f64) -> Gyration {
    let pivot = Vec3::new(0.01, -0.02, 0.9);
    Gyration { omega: 1.483, eccentric_angle: 0.035, pivot, home: Vec3::new(0.0, 0.0, 0.45), phase: 0.4, spin }
        .validated()
        .unwrap()
}

/// Rotation axis (times sin of the angle) of R: `(R − Rᵀ)/2` as a vector.
fn axis_sin(r: &Mat3) -> Vec3 {
    Vec3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) / 2.0
}

#[test]
fn gyration_is_a_tilt_by_theta_without_spin() {
    let g = gyration(0.0);
    for k in 0..50 {
        let t = k as f64 * 0.173;
        let (r, _, _) = g.rotation_state(t);
        assert!((r.transpose() * r - Mat3::identity()).amax() < 1e-15, "orthonormal");
        assert!((r.determinant() - 1.0).abs() < 1e-15, "proper");
        let axis = r.column(2);
        assert!((axis.z.acos() - g.eccentric_angle).abs() < 1e-12, "axis keeps θ to the vertical");
        // No twist about the vertical/mantle axis: the rotation axis of R is horizontal.
        assert!(axis_sin(&r).z.abs() < 1e-16);
        // The Euler pose reproduces R, and p stays at a fixed distance from the pivot.
        let s = g.state(t);
        assert!((s.rotation() - r).amax() < 1e-14);
        assert!(((s.position() - g.pivot).norm() - (g.home - g.pivot).norm()).abs() < 1e-15);
    }
}

#[test]
fn gyration_spin_is_the_twist_about_the_mantle_axis() {
    let g = gyration(0.8);
    let t = 2.7;
    let (r, _, _) = g.rotation_state(t);
    let psi = 0.8 * t;
    let twist = Mat3::new(psi.cos(), -psi.sin(), 0.0, psi.sin(), psi.cos(), 0.0, 0.0, 0.0, 1.0);
    let swing = r * twist.transpose();
    assert!(axis_sin(&swing).z.abs() < 1e-15, "R · Rz(−ψ) is a pure swing");
}

#[test]
fn gyration_derivatives_match_finite_differences() {
    // Central differences with step 1e-5 s: truncation ~ h² |q'''| ≈ 1e-10·ω³θ, rounding ~ ε/h.
    const FD_TOL: f64 = 1e-8;
    let h = 1e-5;
    for spin in [0.0, 0.8] {
        let g = gyration(spin);
        for &t in &[0.0, 0.37, 3.9, 11.2] {
            let (m, s, p) = (g.state(t - h), g.state(t), g.state(t + h));
            assert!((s.q_dot - (p.q - m.q) / (2.0 * h)).amax() < FD_TOL, "q̇ at t = {t}");
            assert!((s.q_ddot - (p.q_dot - m.q_dot) / (2.0 * h)).amax() < FD_TOL, "q̈ at t = {t}");
            // ω = E q̇_e equals the analytic ω, and skew(ω) = Ṙ Rᵀ by differences.
            let (_, w, w_dot) = g.rotation_state(t);
            assert!((euler_rate_matrix(s.q[4], s.q[5]) * s.euler_dot() - w).amax() < 1e-14);
            assert!((s.angular_acceleration() - w_dot).amax() < 1e-13);
            let r_dot = (g.rotation_state(t + h).0 - g.rotation_state(t - h).0) / (2.0 * h);
            let w_fd = r_dot * g.rotation_state(t).0.transpose();
            assert!((Vec3::new(w_fd[(2, 1)], w_fd[(0, 2)], w_fd[(1, 0)]) - w).amax() < FD_TOL);
        }
    }
}

#[tokio::test]
async fn gyration_cycle_request_runs() {
    let mut request = paper_example();
    request["trajectory"] = json!({"gyration": {"omega": 1.483, "eccentric_angle": 0.03, "pivot": [0.0, 0.0, 0.9]}});
    request["time"] = json!({"start": 0.0, "end": 4.0, "step": 0.01});
    let reply = post_json("/v1/kinematics", &request).await;
    assert_eq!(reply.status, 200, "{}", reply.body);
    // Swinging about a pivot 0.45 m above O1 by θ moves O1 on a circle of radius 0.45 sin θ.
    let (x, y) = (column(&reply.body["pose"]["x"]), column(&reply.body["pose"]["y"]));
    for (a, b) in x.iter().zip(&y) {
        assert!(((a * a + b * b).sqrt() - 0.45 * 0.03_f64.sin()).abs() < 1e-12);
    }
}

// ------------------------------------------------------------------------------ fit

fn fit_body(t: &[f64], q: &[Vec6], omega: Option<f64>) -> Value {
    let pose: Vec<Vec<f64>> = q.iter().map(|r| r.iter().copied().collect()).collect();
    let mut body = json!({"samples": {"t": t, "pose": pose}, "order": 1});
    if let Some(w) = omega {
        body["omega"] = json!(w);
    }
    body
}

fn paper_coefficients() -> Vec<f64> {
    let h = paper_harmonic();
    h.mean.iter().chain(h.cos[0].iter()).chain(h.sin[0].iter()).copied().collect()
}

fn fitted_coefficients(body: &Value) -> Vec<f64> {
    let h = &body["harmonic"];
    column(&h["mean"]).into_iter().chain(column(&h["cos"][0])).chain(column(&h["sin"][0])).collect()
}

#[tokio::test]
async fn fit_recovers_eq51_from_noise_free_samples() {
    const COEFF_TOL: f64 = 1e-9;
    let harmonic = paper_harmonic();
    let t: Vec<f64> = (0..=2000).map(|k| k as f64 * 0.01).collect();
    let q: Vec<Vec6> = t.iter().map(|&s| harmonic.state(s).q).collect();
    for omega in [Some(harmonic.omega), None] {
        let reply = post_json("/v1/trajectory/fit", &fit_body(&t, &q, omega)).await;
        assert_eq!(reply.status, 200, "{}", reply.body);
        assert!((reply.body["harmonic"]["omega"].as_f64().unwrap() - harmonic.omega).abs() < 1e-10, "{omega:?}");
        assert_eq!(reply.body["omega_estimated"], omega.is_none());
        for (got, want) in fitted_coefficients(&reply.body).iter().zip(paper_coefficients()) {
            assert!((got - want).abs() < COEFF_TOL, "{omega:?}: {got} vs {want}");
        }
        assert!(column(&reply.body["r_squared"]).iter().all(|r| (r - 1.0).abs() < 1e-12));
        // Ready to paste: the fitted harmonic in a cycle request gives the same kinematics.
        let mut pasted = paper_example();
        pasted["trajectory"] = json!({"harmonic": reply.body["harmonic"].clone()});
        pasted["time"]["end"] = json!(1.0);
        let mut original = paper_example();
        original["time"]["end"] = json!(1.0);
        let (a, b) = (post_json("/v1/kinematics", &original).await, post_json("/v1/kinematics", &pasted).await);
        let (la, lb) = (column(&a.body["legs"][2]["length"]), column(&b.body["legs"][2]["length"]));
        assert!(la.iter().zip(&lb).all(|(x, y)| (x - y).abs() < 1e-9));
    }
}

#[tokio::test]
async fn fit_degrades_gracefully_with_noise() {
    let harmonic = paper_harmonic();
    let sigma = 1e-4; // m and rad
    let t: Vec<f64> = (0..=2000).map(|k| k as f64 * 0.01).collect();
    // Deterministic uniform noise of standard deviation σ (LCG, U(−√3σ, √3σ)).
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut noise = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 3f64.sqrt() * sigma
    };
    let q: Vec<Vec6> = t.iter().map(|&s| harmonic.state(s).q + Vec6::from_fn(|_, _| noise())).collect();
    // Standard error of a least-squares cos/sin coefficient: σ·√(2/n); of the mean σ/√n.
    let standard_error = sigma * (2.0 / t.len() as f64).sqrt();
    for omega in [Some(harmonic.omega), None] {
        let reply = post_json("/v1/trajectory/fit", &fit_body(&t, &q, omega)).await;
        assert_eq!(reply.status, 200, "{}", reply.body);
        for (got, want) in fitted_coefficients(&reply.body).iter().zip(paper_coefficients()) {
            assert!((got - want).abs() < 5.0 * standard_error, "{omega:?}: {got} vs {want}");
        }
        for rms in column(&reply.body["residual_rms"]) {
            assert!((rms / sigma - 1.0).abs() < 0.1, "residual {rms} vs σ {sigma}");
        }
        // R² = 1 − σ²/var(q): below 1, and close to it where the signal dominates (α: A = 0.044 rad).
        let r2 = column(&reply.body["r_squared"]);
        let expected_alpha = 1.0 - sigma * sigma / (0.044 * 0.044 / 2.0);
        assert!(r2[3] < 1.0 && (r2[3] - expected_alpha).abs() < 1e-4, "R²(α) = {}", r2[3]);
        assert!(r2[2] < 0.1, "z carries only noise: R² = {}", r2[2]);
    }
}

#[tokio::test]
async fn fit_takes_a_table2_csv_body() {
    let request = Request::post("/v1/trajectory/fit?omega=1.483&order=1&home=0,0,0.45")
        .header(header::CONTENT_TYPE, "text/csv")
        .body(Body::from(TABLE2))
        .unwrap();
    let reply = send(request).await;
    assert_eq!(reply.status, 200, "{}", reply.body);
    assert_eq!(reply.body["samples"], 10);
    assert_eq!(reply.body["relative_to_home"], false);
    // Without home, the positions stay displacements and the response says so.
    let request = Request::post("/v1/trajectory/fit?omega=1.483")
        .header(header::CONTENT_TYPE, "text/csv")
        .body(Body::from(TABLE2))
        .unwrap();
    let reply = send(request).await;
    assert_eq!(reply.body["relative_to_home"], true);
    assert_eq!(reply.body["warnings"][0]["code"], "relative_to_home");
    let bad = Request::post("/v1/trajectory/fit?order=lots")
        .header(header::CONTENT_TYPE, "text/csv")
        .body(Body::from(TABLE2))
        .unwrap();
    assert_problem(&send(bad).await, 422, Some("query"));
    // Other endpoints still refuse CSV.
    let csv_kin =
        Request::post("/v1/kinematics").header(header::CONTENT_TYPE, "text/csv").body(Body::from(TABLE2)).unwrap();
    assert_problem(&send(csv_kin).await, 415, None);
}

// ------------------------------------------------------------------------------ forward kinematics

/// Newton converges quadratically to a residual ≤ 1e-12 m; with cond(J_x) ≈ 10 on the reference
/// design the pose error is ≤ ~1e-11 (m, rad).
const FK_POSE_TOL: f64 = 1e-10;

fn leg_lengths(design: &Design, q: Vec6) -> [f64; 6] {
    let kin = inverse_kinematics(design, &PoseState::at_rest(q)).unwrap();
    std::array::from_fn(|i| kin.legs[i].length)
}

proptest! {
    #![proptest_config(crate::common::proptest_seed::seeded(64))]
    #[test]
    fn ik_then_fk_returns_the_pose(
        x in -0.03..0.03f64, y in -0.03..0.03f64, z in 0.40..0.52f64,
        a in -0.15..0.15f64, b in -0.15..0.15f64, g in -0.3..0.3f64,
    ) {
        let design = paper_design();
        let q = Vec6::new(x, y, z, a, b, g);
        let options = FkOptions::new(1e-12, 50, 1e4).unwrap();
        let fk = forward_kinematics(&design, &leg_lengths(&design, q), (design.home, Mat3::identity()), &options).unwrap();
        prop_assert!((fk.pose - q).amax() < FK_POSE_TOL, "{:?} vs {:?}", fk.pose, q);
        prop_assert!((fk.rotation - rotation_zyx(a, b, g)).amax() < FK_POSE_TOL);
    }
}

#[tokio::test]
async fn forward_kinematics_follows_a_measured_series() {
    let mut cycle = paper_example();
    cycle["time"]["end"] = json!(4.0);
    cycle["time"]["step"] = json!(0.05);
    let kin = post_json("/v1/kinematics", &cycle).await;
    let n = column(&kin.body["t"]).len();
    let legs: Vec<Vec<f64>> = (0..6).map(|i| column(&kin.body["legs"][i]["length"])).collect();
    let lengths: Vec<[f64; 6]> = (0..n).map(|k| std::array::from_fn(|i| legs[i][k])).collect();
    let reply = post_json(
        "/v1/forward-kinematics",
        &json!({"design": cycle["design"], "lengths": lengths, "t": kin.body["t"]}),
    )
    .await;
    assert_eq!(reply.status, 200, "{}", reply.body);
    for name in ["x", "y", "z", "alpha", "beta", "gamma"] {
        let (want, got) = (column(&kin.body["pose"][name]), column(&reply.body["pose"][name]));
        assert!(want.iter().zip(&got).all(|(a, b)| (a - b).abs() < FK_POSE_TOL), "{name}");
    }
    // Warm starts: after the first sample a few iterations suffice.
    let iterations = column(&reply.body["iterations"]);
    assert!(iterations[1..].iter().all(|&i| i <= 5.0), "{iterations:?}");
    assert!(column(&reply.body["residual"]).iter().all(|&r| r <= 1e-12));

    // One set of lengths.
    let one = post_json("/v1/forward-kinematics", &json!({"design": cycle["design"], "lengths": lengths[3]})).await;
    assert_eq!(one.status, 200, "{}", one.body);
    assert!((column(&one.body["pose"]["x"])[0] - column(&kin.body["pose"]["x"])[3]).abs() < FK_POSE_TOL);
}

#[tokio::test]
async fn unreachable_lengths_are_a_422_not_a_hang() {
    let design = paper_example()["design"].clone();
    // Legs 1 and 2 share nearby joints: |l1 − l2| ≤ |b1 − b2| + |a1 − a2| < 0.6 m, so 0.1 / 2.0 m is impossible.
    let reply =
        post_json("/v1/forward-kinematics", &json!({"design": design, "lengths": [0.1, 2.0, 0.5, 0.5, 0.5, 0.5]}))
            .await;
    assert_problem(&reply, 422, Some("lengths"));
    // A reachable pose far from the start with too few iterations: not converged, named by sample.
    let far = leg_lengths(&paper_design(), Vec6::new(0.03, 0.0, 0.5, 0.15, -0.1, 0.3));
    let reply =
        post_json("/v1/forward-kinematics", &json!({"design": design, "lengths": [far, far], "max_iterations": 1}))
            .await;
    assert_problem(&reply, 422, Some("lengths[0]"));
    assert!(reply.body["detail"].as_str().unwrap().contains("did not converge"));
    // A solution above the condition bound is refused as singular (every cond(J_x) is ≥ 1).
    let reply =
        post_json("/v1/forward-kinematics", &json!({"design": design, "lengths": far, "max_jacobian_condition": 1.0}))
            .await;
    assert_problem(&reply, 422, Some("lengths"));
    assert!(reply.body["detail"].as_str().unwrap().contains("singular"));
    let reply =
        post_json("/v1/forward-kinematics", &json!({"design": design, "lengths": [0.5, 0.5, -0.5, 0.5, 0.5, 0.5]}))
            .await;
    assert_problem(&reply, 422, Some("lengths[2]"));
}

// ------------------------------------------------------------------------------ workspace

#[tokio::test]
async fn workspace_reports_the_kinematics_summary_against_the_stroke() {
    let request = paper_example();
    let (ws, kin) = (post_json("/v1/workspace", &request).await, post_json("/v1/kinematics", &request).await);
    assert_eq!(ws.status, 200, "{}", ws.body);
    let summary = &kin.body["summary"];
    for i in 0..6 {
        assert_eq!(ws.body["legs"][i]["length_min"], summary["length_min"][i]);
        assert_eq!(ws.body["legs"][i]["length_max"], summary["length_max"][i]);
    }
    assert_eq!(ws.body["jacobian_condition_max"], summary["jacobian_condition_max"]);
    assert_eq!(ws.body["feasible"], summary["feasible"]);
    // The worst-condition pose is the pose at that time.
    let t = column(&kin.body["t"]);
    let k = t.iter().position(|&x| x == ws.body["jacobian_condition_max_time"].as_f64().unwrap()).unwrap();
    assert_eq!(ws.body["jacobian_condition_max_pose"][3], kin.body["pose"]["alpha"][k]);

    // A stroke that the cycle leaves: infeasible, with reasons naming the legs.
    let mut narrow = paper_example();
    let l_min = column(&summary["length_min"]).into_iter().fold(f64::INFINITY, f64::min);
    narrow["design"]["actuator"]["stroke"] = json!([l_min + 0.001, 0.6]);
    let ws = post_json("/v1/workspace", &narrow).await;
    assert_eq!(ws.body["feasible"], false);
    assert!(!ws.body["reasons"].as_array().unwrap().is_empty());
    assert!(ws.body["legs"].as_array().unwrap().iter().any(|l| l["within_stroke"] == false));
}
