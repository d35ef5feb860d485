//! Driving forces, power and energy (MODEL.md §4–5): identities between independent
//! computations, then the HTTP endpoints and the CLI.

use std::f64::consts::PI;

use crusher_cycle::engine::{run_dynamics, CycleInput, OutputSpec};
use crusher_cycle::model::design::{Actuator, Design, Mantle, LEG_COUNT};
use crusher_cycle::model::dynamics::{inverse_dynamics, LegModel, Wrench};
use crusher_cycle::model::kinematics::inverse_kinematics;
use crusher_cycle::model::math::{euler_rate_matrix, rotation_zyx, skew, Mat3, Mat6, Vec3, Vec6};
use crusher_cycle::model::pose::PoseState;
use crusher_cycle::model::trajectory::{Harmonic, Trajectory};
use crusher_cycle::wire::CycleRequest;
use nalgebra::{Matrix3x6, Rotation3};
use proptest::prelude::*;

use crate::common::{assert_problem, column, paper_example, post_json};
use serde_json::{json, Value};

const G: Vec3 = Vec3::new(0.0, 0.0, -9.80665);

// ---------------------------------------------------------------------------------------------
// Energies, computed here from the pose alone (independently of the library's dynamics).
// ---------------------------------------------------------------------------------------------

/// Leg geometry from the pose: `L = p + R a − b`, `L̇ = ṗ + ω × R a`.
struct LegState {
    vector: Vec3,
    rate: Vec3,
}

fn legs(design: &Design, s: &PoseState) -> [LegState; LEG_COUNT] {
    let r = rotation_zyx(s.q[3], s.q[4], s.q[5]);
    let w = euler_rate_matrix(s.q[4], s.q[5]) * s.euler_dot();
    std::array::from_fn(|i| {
        let arm = r * design.platform_joints[i];
        LegState { vector: s.position() + arm - design.base_joints[i], rate: s.velocity() + w.cross(&arm) }
    })
}

/// Mantle kinetic + potential energy, exact rigid body with CoM offset (J).
fn mantle_energy(design: &Design, s: &PoseState, g: &Vec3) -> f64 {
    let m = &design.mantle;
    let r = rotation_zyx(s.q[3], s.q[4], s.q[5]);
    let w = euler_rate_matrix(s.q[4], s.q[5]) * s.euler_dot();
    let r_c = r * m.com;
    let v_c = s.velocity() + w.cross(&r_c);
    let i_w = r * m.inertia * r.transpose();
    0.5 * m.mass * v_c.norm_squared() + 0.5 * w.dot(&(i_w * w)) - m.mass * g.dot(&(s.position() + r_c))
}

/// `full`: mantle + cylinder + piston bodies, transverse inertias included (J).
fn full_energy(design: &Design, s: &PoseState, g: &Vec3) -> f64 {
    let a = &design.actuator;
    let mut e = mantle_energy(design, s, g);
    for (leg, b) in legs(design, s).iter().zip(&design.base_joints) {
        let l = leg.vector.norm();
        let u = leg.vector / l;
        let l_dot = u.dot(&leg.rate);
        let u_dot = (leg.rate - l_dot * u) / l; // ⊥ u, so |ω_leg| = |u̇|
        let v_piston = l_dot * u + (l - a.s2) * u_dot;
        e += 0.5 * a.m1 * (a.s1 * u_dot).norm_squared()
            + 0.5 * a.m2 * v_piston.norm_squared()
            + 0.5 * (a.i1t + a.i2t) * u_dot.norm_squared();
        e -= a.m1 * g.dot(&(b + a.s1 * u)) + a.m2 * g.dot(&(b + (l - a.s2) * u));
    }
    e
}

/// `H_i` of seed eq. 10: `L̇_i = H_i q̇`, columns `I₃` and `E`'s columns × `R a_i`.
fn h_matrix(design: &Design, q: &Vec6, i: usize) -> Matrix3x6<f64> {
    let r = rotation_zyx(q[3], q[4], q[5]);
    let e = euler_rate_matrix(q[4], q[5]);
    let arm = r * design.platform_joints[i];
    let mut h = Matrix3x6::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&Mat3::identity());
    for k in 0..3 {
        h.set_column(3 + k, &e.column(k).into_owned().cross(&arm));
    }
    h
}

/// `h_i = l_c/l_i + m2/m` (seed eq. A.6).
fn lumped_ratio(design: &Design, q: &Vec6, i: usize) -> f64 {
    let a = &design.actuator;
    let m = a.m1 + a.m2;
    let r = rotation_zyx(q[3], q[4], q[5]);
    let l = (q.fixed_rows::<3>(0) + r * design.platform_joints[i] - design.base_joints[i]).norm();
    (a.m1 * a.s1 - a.m2 * a.s2) / m / l + a.m2 / m
}

/// The seed's `M_ek = m Hᵀ T_m H + M_p` (eq. 34), assembled explicitly. `M_p` is the rigid body
/// with CoM offset: `M GᵀG ⊕ Eᵀ I_w E`, `G = [I₃, −[R c]× E]` (= seed eq. 21 for c = 0).
fn paper_mass_matrix(design: &Design, q: &Vec6) -> Mat6 {
    let a = &design.actuator;
    let mantle = &design.mantle;
    let r = rotation_zyx(q[3], q[4], q[5]);
    let e = euler_rate_matrix(q[4], q[5]);
    let mut m_ek = Mat6::zeros();
    for i in 0..LEG_COUNT {
        let h = h_matrix(design, q, i);
        m_ek += (a.m1 + a.m2) * lumped_ratio(design, q, i).powi(2) * h.transpose() * h;
    }
    let mut g = Matrix3x6::zeros();
    g.fixed_view_mut::<3, 3>(0, 0).copy_from(&Mat3::identity());
    g.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&(r * mantle.com)) * e));
    m_ek += mantle.mass * g.transpose() * g;
    let rot = e.transpose() * r * mantle.inertia * r.transpose() * e;
    let mut block = m_ek.fixed_view_mut::<3, 3>(3, 3);
    block += rot;
    m_ek
}

/// `E_p = −M g·(p + R c) − m Σ g·(b_i + h_i L_i)` (seed eq. 35, Z up).
fn paper_potential(design: &Design, q: &Vec6, g: &Vec3) -> f64 {
    let mantle = &design.mantle;
    let r = rotation_zyx(q[3], q[4], q[5]);
    let p = q.fixed_rows::<3>(0).into_owned();
    let mut e = -mantle.mass * g.dot(&(p + r * mantle.com));
    for i in 0..LEG_COUNT {
        let l_vec = p + r * design.platform_joints[i] - design.base_joints[i];
        let b = design.base_joints[i];
        e -= design.actuator.leg_mass() * g.dot(&(b + lumped_ratio(design, q, i) * l_vec));
    }
    e
}

/// `paper`: `½ q̇ᵀ M_ek q̇ + E_p` (J).
fn paper_energy(design: &Design, s: &PoseState, g: &Vec3) -> f64 {
    0.5 * s.q_dot.dot(&(paper_mass_matrix(design, &s.q) * s.q_dot)) + paper_potential(design, &s.q, g)
}

// ---------------------------------------------------------------------------------------------
// Random designs and trajectories.
// ---------------------------------------------------------------------------------------------

/// Joints on two circles in three pairs (the usual 6-6 Gough–Stewart layout), jittered.
#[allow(clippy::too_many_arguments)]
fn random_design(
    rb: f64,
    ra: f64,
    half_b: f64,
    half_a: f64,
    jitter: [f64; 12],
    masses: [f64; 4],
    inertias: [f64; 5],
    com: [f64; 3],
    height: f64,
) -> Design {
    let base = std::array::from_fn(|i| {
        let c = (i / 2) as f64 * 2.0 * PI / 3.0;
        let t = c + if i % 2 == 0 { -half_b } else { half_b } + jitter[i];
        Vec3::new(rb * t.cos(), rb * t.sin(), 0.0)
    });
    let platform = std::array::from_fn(|i| {
        // Top joint i sits between base pairs: leg i leans towards the neighbouring pair.
        let c = (i / 2) as f64 * 2.0 * PI / 3.0 + if i % 2 == 0 { -PI / 3.0 } else { PI / 3.0 };
        let t = c + if i % 2 == 0 { half_a } else { -half_a } + jitter[6 + i];
        Vec3::new(ra * t.cos(), ra * t.sin(), 0.02 * jitter[6 + i])
    });
    // Principal moments obeying the triangle inequality, turned by a random rotation.
    let (i1, i2) = (inertias[0], inertias[1]);
    let i3 = (i1 - i2).abs() + inertias[2] * (i1 + i2 - (i1 - i2).abs());
    let turn = *Rotation3::from_euler_angles(inertias[3], inertias[4], inertias[3] - inertias[4]).matrix();
    let inertia = turn * Mat3::from_diagonal(&Vec3::new(i1, i2, i3)) * turn.transpose();
    let inertia = 0.5 * (inertia + inertia.transpose());
    let mantle = Mantle::new(masses[0], inertia, Vec3::from(com)).expect("valid mantle");
    let actuator =
        Actuator::new(masses[1], 0.12, masses[3] * 0.02, masses[2], 0.1, masses[3] * 0.01, [0.05, 5.0], None)
            .expect("valid actuator");
    Design::new(base, platform, Vec3::new(0.0, 0.0, height), mantle, actuator).expect("valid design")
}

fn random_trajectory(omega: f64, home: &Vec3, amp: [f64; 12]) -> Harmonic {
    let mean = Vec6::new(home.x + 0.3 * amp[0] * 0.02, home.y, home.z, 0.0, 0.0, 0.0);
    let scale = Vec6::new(0.02, 0.02, 0.02, 0.08, 0.08, 0.08);
    let first = Vec6::from_fn(|j, _| amp[j] * scale[j]);
    let second = Vec6::from_fn(|j, _| amp[6 + j] * scale[j] * 0.3);
    Harmonic::new(omega, mean, vec![first, second], vec![second.map(|x| -x), first]).expect("valid harmonic")
}

fn design_strategy() -> impl Strategy<Value = Design> {
    (
        (0.3..0.5f64, 0.15..0.3f64, 0.08..0.3f64, 0.08..0.3f64),
        prop::array::uniform12(-0.05..0.05f64),
        (10.0..300.0f64, 0.2..5.0f64, 0.05..2.0f64, 0.0..1.0f64),
        (prop::array::uniform3(0.5..5.0f64), 0.0..3.0f64, -3.0..3.0f64),
        prop::array::uniform3(-0.1..0.1f64),
        0.35..0.55f64,
    )
        .prop_map(|((rb, ra, hb, ha), jitter, (mm, m1, m2, i), (pm, t1, t2), com, h)| {
            let inertias = [pm[0], pm[1], pm[2] / 5.0, t1, t2];
            random_design(rb, ra, hb, ha, jitter, [mm, m1, m2, i], inertias, com, h)
        })
}

// ---------------------------------------------------------------------------------------------
// Derivatives by central differences (test side only).
// ---------------------------------------------------------------------------------------------

/// Fourth-order central difference `[8(f(h) − f(−h)) − (f(2h) − f(−2h))]/(12h)`.
fn derivative(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
    (8.0 * (f(x + h) - f(x - h)) - (f(x + 2.0 * h) - f(x - 2.0 * h))) / (12.0 * h)
}

/// Power balance residual is judged against the peak of |Σ f_i l̇_i + P_ext|: the fourth-order
/// difference at ω·h = 1e-3 has truncation ~1e-13 and round-off ~ε·E/h ≈ 1e-10 of it.
const POWER_BALANCE_TOL: f64 = 1e-6;
/// The trajectories stay well away from singular poses (premise of the random tests).
const WELL_CONDITIONED: f64 = 1e3;

fn external(t: f64, fe: &[f64; 6]) -> Wrench {
    // A time-varying wrench, so the hook's power term is exercised.
    let s = 1.0 + 0.5 * (1.3 * t).sin();
    Wrench { force: Vec3::new(fe[0], fe[1], fe[2]) * s, moment: Vec3::new(fe[3], fe[4], fe[5]) * s }
}

fn check_power_balance(model: LegModel, design: &Design, traj: &Harmonic, fe: &[f64; 6]) -> Result<(), TestCaseError> {
    let energy = |t: f64| {
        let s = traj.state(t);
        match model {
            LegModel::Full => full_energy(design, &s, &G),
            LegModel::Paper => paper_energy(design, &s, &G),
            LegModel::Massless => unreachable!(),
        }
    };
    let period = 2.0 * PI / traj.omega;
    let h = 1e-3 / traj.omega;
    let mut peak = 0.0_f64;
    let mut worst = 0.0_f64;
    for k in 0..24 {
        let t = period * k as f64 / 24.0;
        let s = traj.state(t);
        let kin = inverse_kinematics(design, &s).expect("legs have length");
        prop_assume!(kin.condition() < WELL_CONDITIONED);
        let w = external(t, fe);
        let f = inverse_dynamics(model, design, &s, &kin, &G, &w).expect("regular pose");
        let power: f64 = f.power(&kin).sum() + w.power(&s, &kin);
        peak = peak.max(power.abs());
        worst = worst.max((power - derivative(energy, t, h)).abs());
    }
    prop_assert!(peak > 0.0);
    prop_assert!(worst <= POWER_BALANCE_TOL * peak, "{model:?}: residual {worst:e} W, peak {peak:e} W");
    Ok(())
}

proptest! {
    #![proptest_config(crate::common::proptest_seed::seeded(48))]

    #[test]
    fn power_balance_full(design in design_strategy(), omega in 0.5..25.0f64,
                          amp in prop::array::uniform12(-1.0..1.0f64), fe in prop::array::uniform6(-500.0..500.0f64)) {
        let traj = random_trajectory(omega, &design.home, amp);
        check_power_balance(LegModel::Full, &design, &traj, &fe)?;
    }

    #[test]
    fn power_balance_paper(design in design_strategy(), omega in 0.5..25.0f64,
                           amp in prop::array::uniform12(-1.0..1.0f64), fe in prop::array::uniform6(-500.0..500.0f64)) {
        let traj = random_trajectory(omega, &design.home, amp);
        check_power_balance(LegModel::Paper, &design, &traj, &fe)?;
    }

    /// `τ = J_qᵀ f` responds to `q̈` through the mass matrix: column j of `M` is
    /// `τ(q̈ = e_j) − τ(q̈ = 0)`. For `paper` it is the seed's `M_ek` assembled from `H`, `T_m`,
    /// `M_p`; for `full` the Hessian of the test's kinetic energy in `q̇` (by polarisation, exact
    /// for a quadratic form).
    #[test]
    fn mass_matrices_match_the_energies(design in design_strategy(), q in prop::array::uniform6(-1.0..1.0f64),
                                        qd in prop::array::uniform6(-2.0..2.0f64)) {
        let q = design_pose(&design, &q);
        let qd = Vec6::from(qd);
        for model in [LegModel::Full, LegModel::Paper] {
            let tau = |q_ddot: Vec6| {
                let s = PoseState { q, q_dot: qd, q_ddot };
                let kin = inverse_kinematics(&design, &s).expect("legs have length");
                let f = inverse_dynamics(model, &design, &s, &kin, &G, &Wrench::ZERO).expect("regular pose");
                kin.euler_rate_jacobian().transpose() * f.force
            };
            let kinetic = |v: Vec6| {
                let s = PoseState { q, q_dot: v, q_ddot: Vec6::zeros() };
                match model {
                    LegModel::Full => full_energy(&design, &s, &Vec3::zeros()) - full_energy(&design, &PoseState::at_rest(q), &Vec3::zeros()),
                    _ => 0.5 * v.dot(&(paper_mass_matrix(&design, &q) * v)),
                }
            };
            let bias = tau(Vec6::zeros());
            let expected = match model {
                LegModel::Paper => paper_mass_matrix(&design, &q),
                _ => Mat6::from_fn(|j, k| {
                    let (ej, ek) = (Vec6::ith(j, 1.0), Vec6::ith(k, 1.0));
                    kinetic(ej + ek) - kinetic(ej) - kinetic(ek)
                }),
            };
            let got = Mat6::from_fn(|r, j| (tau(Vec6::ith(j, 1.0)) - bias)[r]);
            let scale = expected.abs().max();
            // Both sides are exact; the tolerance is round-off of an LU solve on a cond < 1e3 J.
            prop_assert!((got - expected).abs().max() <= 1e-9 * scale, "{model:?}: {got} vs {expected}");
        }
    }
}

/// A random pose near the design's home: `r` in [−1, 1]⁶ scales 2 cm and 0.08 rad.
fn design_pose(design: &Design, r: &[f64; 6]) -> Vec6 {
    Vec6::new(
        design.home.x + 0.02 * r[0],
        design.home.y + 0.02 * r[1],
        design.home.z + 0.02 * r[2],
        0.08 * r[3],
        0.08 * r[4],
        0.08 * r[5],
    )
}

// ---------------------------------------------------------------------------------------------
// The paper example (data/paper_example.json).
// ---------------------------------------------------------------------------------------------

fn paper_input() -> CycleInput {
    let request: CycleRequest = serde_json::from_value(paper_example()).expect("example parses");
    request.to_model(1_000_000).expect("example is valid")
}

fn paper_harmonic(input: &CycleInput) -> Harmonic {
    match &input.trajectory {
        Trajectory::Harmonic(h) => h.clone(),
        #[allow(unreachable_patterns)]
        _ => panic!("the paper example is harmonic"),
    }
}

fn forces(model: LegModel, design: &Design, s: &PoseState) -> Vec6 {
    let kin = inverse_kinematics(design, s).expect("legs have length");
    inverse_dynamics(model, design, s, &kin, &G, &Wrench::ZERO).expect("regular pose").force
}

/// MODEL.md §4: the lumped leg is a small approximation at the seed's ω.
const PAPER_AGREEMENT_N: f64 = 0.1;

#[test]
fn full_without_leg_inertia_agrees_with_paper_and_the_gap_grows_as_omega_squared() {
    let input = paper_input();
    let mut design = input.design.clone();
    design.actuator.i1t = 0.0;
    design.actuator.i2t = 0.0;
    let seed = paper_harmonic(&input);
    let mut fast = seed.clone();
    fast.omega = 20.0;
    let (mut gap_seed, mut gap_fast, mut ratio_err) = (0.0_f64, 0.0_f64, 0.0_f64);
    let ratio = (fast.omega / seed.omega).powi(2);
    for t in input.time.times() {
        let s_seed = seed.state(t);
        // Same phase on the fast trajectory: the poses are equal, q̇ scales by ω, q̈ by ω².
        let s_fast = fast.state(t * seed.omega / fast.omega);
        let d_seed = forces(LegModel::Full, &design, &s_seed) - forces(LegModel::Paper, &design, &s_seed);
        let d_fast = forces(LegModel::Full, &design, &s_fast) - forces(LegModel::Paper, &design, &s_fast);
        gap_seed = gap_seed.max(d_seed.amax());
        gap_fast = gap_fast.max(d_fast.amax());
        ratio_err = ratio_err.max((d_fast - ratio * d_seed).amax());
    }
    eprintln!("max |f_full − f_paper|: {gap_seed:.4} N at ω = {} rad/s, {gap_fast:.2} N at ω = 20 rad/s", seed.omega);
    assert!(gap_seed < PAPER_AGREEMENT_N, "gap {gap_seed} N");
    // Statics are identical (same potential), so the gap is purely inertial: exactly ∝ ω².
    // Round-off: ~1e-12 of the ~400 N forces, times the ratio (~180).
    assert!(ratio_err < 1e-8 * gap_fast.max(1.0), "gap does not scale as ω²: {ratio_err:e}");
    assert!(gap_fast > 10.0 * gap_seed);
}

/// MODEL.md §1: "no-load forces of about 284–413 N with the maximum on legs 3 and 6".
const PAPER_FORCE_RANGE_N: (f64, f64) = (284.0, 413.0);
/// "about": within 1 % of the contract's rounded figures.
const PAPER_FORCE_REL: f64 = 0.01;

#[test]
fn paper_example_forces_match_the_model_contract() {
    let d = run_dynamics(&paper_input(), None, &OutputSpec::ALL).expect("analysable");
    let summary = d.summary.expect("the summary");
    let lo = summary.force_min.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = summary.force_max.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!((lo / PAPER_FORCE_RANGE_N.0 - 1.0).abs() < PAPER_FORCE_REL, "min {lo} N");
    assert!((hi / PAPER_FORCE_RANGE_N.1 - 1.0).abs() < PAPER_FORCE_REL, "max {hi} N");
    let mut by_max: Vec<usize> = (0..LEG_COUNT).collect();
    by_max.sort_by(|a, b| summary.force_max[*b].total_cmp(&summary.force_max[*a]));
    let mut top = [by_max[0] + 1, by_max[1] + 1];
    top.sort();
    assert_eq!(top, [3, 6]);
}

#[test]
fn no_load_energy_is_the_change_of_mechanical_energy() {
    let input = paper_input();
    let d = run_dynamics(&input, None, &OutputSpec::ALL).expect("analysable");
    let (t0, t1) = (d.columns.t[0], *d.columns.t.last().unwrap());
    let energy = d.energy.expect("the energy");
    let traj = paper_harmonic(&input);
    let delta = full_energy(&input.design, &traj.state(t1), &G) - full_energy(&input.design, &traj.state(t0), &G);
    // Trapezoid error ≈ (Δt²/12)·T·max|P̈| ≈ 8e-6 s²·20 s·ω²·0.06 W ≈ 2e-5 J.
    const TRAPEZOID_TOL_J: f64 = 1e-4;
    assert!((energy.net - delta).abs() < TRAPEZOID_TOL_J, "net {} J vs ΔE {delta} J", energy.net);
    assert!(energy.motoring > 100.0 * energy.net.abs(), "motoring {} J", energy.motoring);
    assert!((energy.net - (energy.motoring - energy.braking)).abs() < 1e-9 * energy.motoring);
}

#[test]
fn no_load_net_energy_vanishes_over_whole_periods() {
    let mut input = paper_input();
    let period = 2.0 * PI / paper_harmonic(&input).omega;
    input.time = crusher_cycle::model::trajectory::TimeGrid::new(0.0, 4.0 * period, period / 500.0, 1_000_000).unwrap();
    assert_eq!(input.time.count, 2001);
    for model in [LegModel::Full, LegModel::Paper, LegModel::Massless] {
        input.leg_model = model;
        let d = run_dynamics(&input, None, &OutputSpec::ALL).expect("analysable");
        let energy = d.energy.expect("the energy");
        // The trapezoid rule is spectrally accurate for a smooth periodic integrand over whole
        // periods, and the exact value is 0 (conservative system): only round-off remains.
        assert!(energy.net.abs() < 1e-9 * energy.motoring, "{model:?}: net {} J", energy.net);
        assert!(energy.motoring > 0.0);
    }
}

// ---------------------------------------------------------------------------------------------
// Statics.
// ---------------------------------------------------------------------------------------------

fn rest_poses(design: &Design) -> Vec<PoseState> {
    [[0.0; 6], [0.5, -0.3, 0.8, 0.4, -0.9, 0.2], [-1.0, 0.7, -0.6, -0.5, 0.3, 1.0]]
        .iter()
        .map(|r| PoseState::at_rest(design_pose(design, r)))
        .collect()
}

fn with_legs(design: &Design, m1: f64, m2: f64) -> Design {
    let mut d = design.clone();
    d.actuator.m1 = m1;
    d.actuator.m2 = m2;
    d.mantle.com = Vec3::new(0.03, -0.02, 0.05);
    d
}

/// Round-off of the 6×6 solve on a well-conditioned Jacobian, relative to the ~300 N forces.
const STATICS_TOL: f64 = 1e-9;

#[test]
fn statics_mantle_only_all_models_agree_and_balance_the_weight() {
    let design = with_legs(&paper_input().design, 0.0, 0.0);
    let m = &design.mantle;
    for s in rest_poses(&design) {
        let kin = inverse_kinematics(&design, &s).unwrap();
        let f = forces(LegModel::Full, &design, &s);
        let scale = f.amax();
        assert!((forces(LegModel::Paper, &design, &s) - f).amax() < STATICS_TOL * scale);
        assert!((forces(LegModel::Massless, &design, &s) - f).amax() < STATICS_TOL * scale);
        // Σ f_i u_i + M g = 0 and Σ R a_i × f_i u_i + R c × M g = 0.
        let r_c = kin.rotation * m.com;
        let (mut force, mut moment) = (m.mass * G, r_c.cross(&(m.mass * G)));
        for (leg, f_i) in kin.legs.iter().zip(f.iter()) {
            force += *f_i * leg.unit;
            moment += leg.arm.cross(&(*f_i * leg.unit));
        }
        assert!(force.amax() < STATICS_TOL * scale && moment.amax() < STATICS_TOL * scale, "{force} {moment}");
    }
}

#[test]
fn statics_with_leg_weights_full_equals_paper_and_balances() {
    let design = with_legs(&paper_input().design, 1.87, 0.35);
    let (a, m) = (&design.actuator, &design.mantle);
    let leg_mass = a.m1 + a.m2;
    for s in rest_poses(&design) {
        let kin = inverse_kinematics(&design, &s).unwrap();
        let f = forces(LegModel::Full, &design, &s);
        let scale = f.amax();
        assert!((forces(LegModel::Paper, &design, &s) - f).amax() < STATICS_TOL * scale);
        // Free body of each leg: piston axial balance gives F·u = f + m2 g·u, the moment about
        // the base joint gives the transverse part m h (g − (g·u) u), h l = distance of the leg's CoM.
        let r_c = kin.rotation * m.com;
        let (mut force, mut moment) = (m.mass * G, r_c.cross(&(m.mass * G)));
        for (leg, f_i) in kin.legs.iter().zip(f.iter()) {
            let u = leg.unit;
            let com_distance = (a.m1 * a.s1 + a.m2 * (leg.length - a.s2)) / leg_mass;
            let on_mantle = (f_i + a.m2 * G.dot(&u)) * u + leg_mass * com_distance / leg.length * (G - G.dot(&u) * u);
            force += on_mantle;
            moment += leg.arm.cross(&on_mantle);
        }
        assert!(force.amax() < STATICS_TOL * scale && moment.amax() < STATICS_TOL * scale, "{force} {moment}");
        // Virtual work: J_qᵀ f = ∂V/∂q of the potential energy (central differences).
        let grad = Vec6::from_fn(|j, _| {
            derivative(
                |x| {
                    let mut q = s.q;
                    q[j] = x;
                    paper_potential(&design, &q, &G)
                },
                s.q[j],
                1e-5,
            )
        });
        let tau = kin.euler_rate_jacobian().transpose() * f;
        assert!((tau - grad).amax() < 1e-6 * grad.amax(), "{tau} vs {grad}");
    }
}

#[test]
fn massless_symmetric_hexapod_shares_the_weight_equally() {
    // Base and top joints on one circle of radius r at 60° i; top joint i turned by ±δ: the
    // layout is C3- and mirror-symmetric, so a centred weight loads every leg alike and
    // vertical balance gives f = M g l / (6 h) — M g / 6 for vertical legs (δ → 0).
    let (r, h, mass) = (0.3, 0.4, 120.0);
    for delta in [0.6, 0.3, 0.05] {
        let base = std::array::from_fn(|i| {
            let t = i as f64 * PI / 3.0;
            Vec3::new(r * t.cos(), r * t.sin(), 0.0)
        });
        let top = std::array::from_fn(|i| {
            let t = i as f64 * PI / 3.0 + if i % 2 == 0 { delta } else { -delta };
            Vec3::new(r * t.cos(), r * t.sin(), 0.0)
        });
        let mantle = Mantle::new(mass, Mat3::from_diagonal(&Vec3::new(2.0, 2.0, 3.0)), Vec3::zeros()).unwrap();
        let actuator = Actuator::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.1, 1.0], None).unwrap();
        let design = Design::new(base, top, Vec3::new(0.0, 0.0, h), mantle, actuator).unwrap();
        let s = PoseState::at_rest(Vec6::new(0.0, 0.0, h, 0.0, 0.0, 0.0));
        let kin = inverse_kinematics(&design, &s).unwrap();
        assert!(kin.condition() < WELL_CONDITIONED, "premise: regular pose");
        let l = (h * h + (2.0 * r * (delta / 2.0).sin()).powi(2)).sqrt();
        let expected = mass * 9.80665 * l / (6.0 * h);
        let f = forces(LegModel::Massless, &design, &s);
        assert!((f - Vec6::repeat(expected)).amax() < STATICS_TOL * expected, "δ = {delta}: {f} vs {expected}");
    }
}

// ---------------------------------------------------------------------------------------------
// HTTP and CLI.
// ---------------------------------------------------------------------------------------------

/// Every field of `sub` is in `sup` with the same value (arrays element-wise, objects by key).
fn assert_superset(sub: &Value, sup: &Value, path: &str) {
    match (sub, sup) {
        (Value::Object(a), Value::Object(b)) => {
            for (k, v) in a {
                let w = b.get(k).unwrap_or_else(|| panic!("{path}.{k} missing"));
                assert_superset(v, w, &format!("{path}.{k}"));
            }
        }
        (Value::Array(a), Value::Array(b)) if a.iter().any(|x| x.is_object()) => {
            assert_eq!(a.len(), b.len(), "{path}");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert_superset(x, y, &format!("{path}[{i}]"));
            }
        }
        _ => assert_eq!(sub, sup, "{path}"),
    }
}

fn with(mut request: Value, key: &str, value: Value) -> Value {
    request[key] = value;
    request
}

#[tokio::test]
async fn dynamics_response_is_a_superset_of_kinematics_with_consistent_new_fields() {
    let kin = post_json("/v1/kinematics", &paper_example()).await;
    let dynamics = post_json("/v1/dynamics", &paper_example()).await;
    assert_eq!(dynamics.status, 200, "{}", dynamics.body);
    assert_superset(&kin.body, &dynamics.body, "");
    let b = &dynamics.body;
    let n = column(&b["t"]).len();
    let total = column(&b["power"]);
    assert_eq!(total.len(), n);
    assert!(b["force_valid"].as_array().unwrap().iter().all(|v| v == &json!(true)));
    let mut sum = vec![0.0; n];
    let (mut peak, mut peak_leg, mut peak_time) = (0.0_f64, 0, 0.0);
    let t = column(&b["t"]);
    for i in 0..LEG_COUNT {
        let leg = &b["legs"][i];
        let (f, p, v) = (column(&leg["force"]), column(&leg["power"]), column(&leg["velocity"]));
        assert_eq!((f.len(), p.len()), (n, n));
        for k in 0..n {
            assert!((p[k] - f[k] * v[k]).abs() <= 1e-12 * f[k].abs().max(1.0), "P = f l̇ at leg {i} sample {k}");
            sum[k] += p[k];
            if f[k].abs() > peak {
                (peak, peak_leg, peak_time) = (f[k].abs(), i + 1, t[k]);
            }
        }
        let s = &b["summary"];
        assert_eq!(s["force_min"][i].as_f64().unwrap(), f.iter().copied().fold(f64::INFINITY, f64::min));
        assert_eq!(s["force_max"][i].as_f64().unwrap(), f.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        assert_eq!(s["leg_power_max"][i].as_f64().unwrap(), p.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    }
    for k in 0..n {
        assert!((total[k] - sum[k]).abs() < 1e-12 * sum.iter().fold(1.0_f64, |m, x| m.max(x.abs())));
    }
    let s = &b["summary"];
    assert_eq!(s["force_peak_abs"].as_f64().unwrap(), peak);
    assert_eq!(s["force_peak_leg"], peak_leg);
    assert_eq!(s["force_peak_time"].as_f64().unwrap(), peak_time);
    assert_eq!(s["power_peak"].as_f64().unwrap(), total.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    assert_eq!(s["force_within_rating"], true);
    let e = &b["energy"];
    for key in
        ["no_load_net", "no_load_motoring", "no_load_braking", "no_load", "regeneration_efficiency", "integrated_time"]
    {
        assert!(e[key].is_number(), "energy.{key}");
    }
    assert_eq!(e["no_load"], e["no_load_motoring"], "η defaults to 0");
    assert!((e["integrated_time"].as_f64().unwrap() - 20.0).abs() < 1e-9);
}

#[tokio::test]
async fn cycle_returns_what_dynamics_returns() {
    let dynamics = post_json("/v1/dynamics", &paper_example()).await;
    let cycle = post_json("/v1/cycle", &paper_example()).await;
    assert_eq!(cycle.status, 200);
    // /v1/cycle returns every field of /v1/dynamics with the same value, and adds its own (the
    // paper example's crushing section gives zones by hand: the forces stay unloaded).
    for (key, value) in dynamics.body.as_object().unwrap() {
        if key == "energy" {
            for (k, v) in value.as_object().unwrap() {
                assert_eq!(&cycle.body["energy"][k], v, "energy.{k}");
            }
        } else {
            assert_eq!(&cycle.body[key], value, "{key}");
        }
    }
    assert!(cycle.body["size_reduction"].is_object() && cycle.body["energy"]["total"].is_number());
}

#[tokio::test]
async fn leg_model_option_selects_the_model() {
    let full = post_json("/v1/dynamics", &with(paper_example(), "leg_model", json!("full"))).await;
    let paper = post_json("/v1/dynamics", &with(paper_example(), "leg_model", json!("paper"))).await;
    let massless = post_json("/v1/dynamics", &with(paper_example(), "leg_model", json!("massless"))).await;
    let gap = |a: &Value, b: &Value| {
        (0..LEG_COUNT)
            .flat_map(|i| column(&a["legs"][i]["force"]).into_iter().zip(column(&b["legs"][i]["force"])))
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
    };
    assert!(gap(&full.body, &paper.body) < PAPER_AGREEMENT_N);
    assert!(gap(&full.body, &paper.body) > 0.0, "the lumped leg is an approximation");
    // Leg weights (6 × 2.22 kg) against a 182 kg mantle: a few newtons.
    assert!(gap(&full.body, &massless.body) > 1.0);
    let bad = post_json("/v1/dynamics", &with(paper_example(), "leg_model", json!("rigid"))).await;
    assert_problem(&bad, 422, Some("leg_model"));
}

#[tokio::test]
async fn regeneration_efficiency_weighs_the_braking_energy() {
    for eta in [0.0, 0.35, 1.0] {
        let r = post_json("/v1/cycle", &with(paper_example(), "regeneration_efficiency", json!(eta))).await;
        assert_eq!(r.status, 200);
        let e = &r.body["energy"];
        let (mot, brk) = (e["no_load_motoring"].as_f64().unwrap(), e["no_load_braking"].as_f64().unwrap());
        assert_eq!(e["regeneration_efficiency"].as_f64().unwrap(), eta);
        assert!((e["no_load"].as_f64().unwrap() - (mot - eta * brk)).abs() < 1e-9 * mot);
        assert!((e["no_load_net"].as_f64().unwrap() - (mot - brk)).abs() < 1e-9 * mot);
    }
    for bad in [json!(-0.1), json!(1.5)] {
        let r = post_json("/v1/cycle", &with(paper_example(), "regeneration_efficiency", bad)).await;
        assert_problem(&r, 422, Some("regeneration_efficiency"));
    }
}

#[tokio::test]
async fn exceeding_the_force_rating_is_a_warning_with_leg_and_times() {
    let mut request = paper_example();
    let rating = 400.0;
    request["design"]["actuator"]["max_force"] = json!(rating);
    let r = post_json("/v1/dynamics", &request).await;
    assert_eq!(r.status, 200, "{}", r.body);
    let t = column(&r.body["t"]);
    let warnings = r.body["summary"]["warnings"].as_array().unwrap();
    let mut warned = Vec::new();
    for w in warnings.iter().filter(|w| w["code"] == "force_above_max") {
        let leg = w["leg"].as_u64().unwrap() as usize;
        let f = column(&r.body["legs"][leg - 1]["force"]);
        let over: Vec<f64> = t.iter().zip(&f).filter(|(_, f)| f.abs() > rating).map(|(t, _)| *t).collect();
        assert_eq!(w["count"], over.len());
        assert_eq!(w["first_time"].as_f64().unwrap(), over[0]);
        assert_eq!(w["last_time"].as_f64().unwrap(), *over.last().unwrap());
        warned.push(leg);
    }
    // Exactly the legs whose |f| exceeds the rating somewhere are warned about.
    let expected: Vec<usize> = (1..=LEG_COUNT)
        .filter(|&leg| column(&r.body["legs"][leg - 1]["force"]).iter().any(|f| f.abs() > rating))
        .collect();
    assert!(!expected.is_empty(), "premise: the rating is exceeded");
    assert_eq!(warned, expected);
    assert_eq!(r.body["summary"]["force_within_rating"], false);
}

#[tokio::test]
async fn near_singular_samples_carry_no_forces_and_all_singular_is_422() {
    let kin = post_json("/v1/kinematics", &paper_example()).await;
    let cond = column(&kin.body["jacobian_condition"]);
    let mut sorted = cond.clone();
    sorted.sort_by(f64::total_cmp);
    let bound = sorted[sorted.len() / 2];
    let r = post_json("/v1/cycle", &with(paper_example(), "max_jacobian_condition", json!(bound))).await;
    assert_eq!(r.status, 200, "{}", r.body);
    let valid: Vec<bool> = r.body["force_valid"].as_array().unwrap().iter().map(|v| v.as_bool().unwrap()).collect();
    let omitted = valid.iter().filter(|v| !**v).count();
    assert!(omitted > 0 && omitted < valid.len());
    for (k, c) in cond.iter().enumerate() {
        assert_eq!(valid[k], *c <= bound, "sample {k}");
        if !valid[k] {
            for i in 0..LEG_COUNT {
                assert_eq!(r.body["legs"][i]["force"][k], 0.0);
            }
        }
    }
    let warnings = r.body["summary"]["warnings"].as_array().unwrap();
    let w = warnings.iter().find(|w| w["code"] == "forces_omitted").expect("forces_omitted warning");
    assert_eq!(w["count"], omitted);
    assert!(r.body["energy"]["integrated_time"].as_f64().unwrap() < 20.0);
    // Every sample above the bound: nothing to report.
    let all = post_json("/v1/cycle", &with(paper_example(), "max_jacobian_condition", json!(1.0))).await;
    assert_problem(&all, 422, None);
}

#[tokio::test]
async fn cli_run_prints_the_cycle_response() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/paper_example.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_crusher-cycle"))
        .args(["run", "--input", path])
        .output()
        .expect("binary runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let printed: Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    let cycle = post_json("/v1/cycle", &paper_example()).await;
    assert_eq!(printed, cycle.body);
    assert!(printed["energy"]["no_load_motoring"].is_number());
}

#[test]
fn fast_condition_number_equals_the_svd_one_over_the_paper_cycle() {
    use crusher_cycle::model::math::{condition_number, condition_number_svd};
    let input = paper_input();
    for t in input.time.times() {
        let kin = inverse_kinematics(&input.design, &input.trajectory.state(t)).unwrap();
        let (fast, svd) = (condition_number(&kin.twist_jacobian), condition_number_svd(&kin.twist_jacobian));
        // Gram-matrix eigenvalues lose ~ε cond² ≈ 1e-14 at cond ≈ 7.
        assert!((fast / svd - 1.0).abs() < 1e-10, "t = {t}: {fast} vs {svd}");
    }
}
