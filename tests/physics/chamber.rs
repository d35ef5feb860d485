//! The crushing chamber (MODEL.md §7): gap geometry against closed forms, zones from ω and the
//! eccentric angle, the crushing wrench against the energy identity work = E1.

use std::f64::consts::{PI, TAU};

use crusher_cycle::model::chamber::zones::GEOMETRY_ZONES;
use crusher_cycle::model::chamber::{
    Chamber, ChamberCycle, ChamberWarning, CrushingLoad, CycleMotion, Flow, HeightGaps, LinerProfile, PressureLaw,
    DEFAULT_BULK_DENSITY, STANDARD_GRAVITY,
};
use crusher_cycle::model::math::{euler_rate_matrix, Mat3, Vec3, Vec6};
use crusher_cycle::model::pose::PoseState;
use crusher_cycle::model::trajectory::Harmonic;
use nalgebra::Rotation3;

/// Root-search and round-off level of a gap (m): the Illinois iteration stops at 1e-14 r_c.
const GAP_ROUNDOFF: f64 = 1e-11;
/// Home of O1 and the gyration pivot (m): a spider bearing 0.75 m above O1.
const HOME: [f64; 3] = [0.0, 0.0, 0.45];
const PIVOT: [f64; 3] = [0.0, 0.0, 1.2];

fn rz(a: f64) -> Mat3 {
    *Rotation3::from_axis_angle(&Vec3::z_axis(), a).matrix()
}
fn ry(a: f64) -> Mat3 {
    *Rotation3::from_axis_angle(&Vec3::y_axis(), a).matrix()
}

/// Gyration (MODEL.md §2): `R = Rz(ωt) Ry(θ) Rz(−ωt)`, `p = pivot + R (home − pivot)`,
/// `ω_vec = ω (e_z − R e_z)` (from `Ṙ Rᵀ`), `v = ω_vec × (p − pivot)`; Euler ZYX angles from R
/// and rates `q̇_e = E⁻¹ ω_vec`. Accelerations are not used by the chamber and left zero.
fn gyration_pose(omega: f64, theta: f64, t: f64) -> PoseState {
    let (home, pivot) = (Vec3::from(HOME), Vec3::from(PIVOT));
    let r = rz(omega * t) * ry(theta) * rz(-omega * t);
    let p = pivot + r * (home - pivot);
    let w = (Vec3::z() - r * Vec3::z()) * omega;
    let v = w.cross(&(p - pivot));
    let beta = -r[(2, 0)].asin();
    let alpha = r[(2, 1)].atan2(r[(2, 2)]);
    let gamma = r[(1, 0)].atan2(r[(0, 0)]);
    let rates = euler_rate_matrix(beta, gamma).lu().solve(&w).expect("E regular away from β = ±π/2");
    let pose = PoseState {
        q: Vec6::new(p.x, p.y, p.z, alpha, beta, gamma),
        q_dot: Vec6::new(v.x, v.y, v.z, rates.x, rates.y, rates.z),
        q_ddot: Vec6::zeros(),
    };
    assert!((pose.rotation() - r).norm() < 1e-12 && (pose.angular_velocity() - w).norm() < 1e-12);
    pose
}

/// One period sampled at `m` equal steps, both ends included.
fn gyration_cycle(omega: f64, theta: f64, m: usize) -> CycleMotion {
    let period = TAU / omega;
    let times: Vec<f64> = (0..=m).map(|i| i as f64 * period / m as f64).collect();
    let poses: Vec<PoseState> = times.iter().map(|&t| gyration_pose(omega, theta, t)).collect();
    CycleMotion::new(&times, &poses, period).unwrap()
}

/// A converging cone chamber: concave r 0.33 → 0.19 m over z 0.42 → 0.82 m (base frame);
/// mantle r 0.29 → 0.11 m over ζ −0.05 → 0.40 m (mantle frame, O1 at z = 0.45 m at home).
/// Open gap ≈ 48 mm at the discharge, 68 mm at the top.
fn cone_chamber(sectors: usize, bands: usize) -> Chamber {
    let concave = LinerProfile::new(&[(0.42, 0.33), (0.62, 0.26), (0.82, 0.19)]).unwrap();
    let mantle = LinerProfile::new(&[(-0.05, 0.29), (0.40, 0.11)]).unwrap();
    Chamber { concave, mantle, feed_level: 0.80, sectors, bands_per_zone: bands }.validated().unwrap()
}

/// Two coaxial cylinders at home: concave r = 0.35 m, mantle r = 0.30 m.
fn cylinder_chamber(sectors: usize) -> Chamber {
    let concave = LinerProfile::new(&[(0.30, 0.35), (0.90, 0.35)]).unwrap();
    let mantle = LinerProfile::new(&[(-0.20, 0.30), (0.50, 0.30)]).unwrap();
    Chamber { concave, mantle, feed_level: 0.85, sectors, bands_per_zone: 4 }.validated().unwrap()
}

/// Horizontal distance from the base axis to a cylinder of radius `r` whose axis passes through
/// the pivot tilted by θ towards azimuth `tilt_az`, along azimuth `az` at height `z`: the section
/// is an ellipse centred at `c = (z − z_p) tan θ` (along the tilt) with semi-axes `r / cos θ`
/// (along the tilt) and `r`; the positive root of the ray–ellipse quadratic.
fn tilted_cylinder_radius(r: f64, theta: f64, tilt_az: f64, az: f64, z: f64) -> f64 {
    let c = (z - PIVOT[2]) * theta.tan();
    let (a, b) = (r / theta.cos(), r);
    let psi = az - tilt_az;
    let qa = psi.cos().powi(2) / (a * a) + psi.sin().powi(2) / (b * b);
    let qb = -2.0 * c * psi.cos() / (a * a);
    let qc = c * c / (a * a) - 1.0;
    (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
}

#[test]
fn tilted_cylinder_gap_matches_the_ellipse_and_css_oss_by_hand() {
    let (omega, theta, sectors) = (30.0, 0.01, 36);
    // 2·sectors samples per period: every sector's mid-azimuth meets the tilt direction and
    // its opposite at a sample, so the sampled extremes are the true ones.
    let motion = gyration_cycle(omega, theta, 2 * sectors);
    let chamber = cylinder_chamber(sectors);
    for i in [0, 5, 17] {
        for (z, az) in [(0.4, 0.3), (0.6, 2.0), (0.8, 4.4)] {
            let g = chamber.horizontal_gap_at(&motion, i, z, az).unwrap().gap;
            let exact = 0.35 - tilted_cylinder_radius(0.30, theta, omega * motion.time(i), az, z);
            assert!((g - exact).abs() < GAP_ROUNDOFF, "t {} z {z} az {az}: {g} vs {exact}", motion.time(i));
        }
    }
    let cycle = ChamberCycle::new(&chamber, &motion, STANDARD_GRAVITY, 11).unwrap();
    // Normal gaps at an inner height: the distance from a concave point to the tilted axis is
    // its horizontal offset times cos θ (in the tilt plane, where the extremes lie), so the
    // smallest and largest gaps are (0.35 ∓ c) cos θ − 0.30, c = (z_p − z) tan θ.
    let z = 0.6;
    let gaps = HeightGaps::at(&chamber, &motion, z).unwrap();
    let c = (PIVOT[2] - z) * theta.tan();
    let smallest = gaps.closed.iter().copied().fold(f64::INFINITY, f64::min);
    let largest = gaps.open.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!((smallest - ((0.35 - c) * theta.cos() - 0.30)).abs() < GAP_ROUNDOFF, "{smallest}");
    assert!((largest - ((0.35 + c) * theta.cos() - 0.30)).abs() < GAP_ROUNDOFF, "{largest}");
    // CSS/OSS: the extremes of the same normal gaps at the discharge level.
    let d = cycle.profile.discharge();
    assert_eq!(cycle.profile.css, d.closed.iter().copied().fold(f64::INFINITY, f64::min));
    assert_eq!(cycle.profile.oss, d.open.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    let zd = cycle.range.discharge;
    // The discharge is the mantle's lower rim at its highest: p_z + cos θ ζ0 + r0 sin θ.
    let rim = PIVOT[2] + (HOME[2] - PIVOT[2]) * theta.cos() - 0.20 * theta.cos() + 0.30 * theta.sin();
    assert!((zd - rim.max(0.30)).abs() < 1e-12);
}

/// First-harmonic fit of `g(θ)` over `n` equally spaced azimuths: `(mean, a1, b1, rms residual)`.
fn first_harmonic(gaps: &[f64]) -> (f64, f64, f64, f64) {
    let n = gaps.len() as f64;
    let angle = |k: usize| TAU * k as f64 / n;
    let mean = gaps.iter().sum::<f64>() / n;
    let a1 = 2.0 / n * gaps.iter().enumerate().map(|(k, g)| g * angle(k).cos()).sum::<f64>();
    let b1 = 2.0 / n * gaps.iter().enumerate().map(|(k, g)| g * angle(k).sin()).sum::<f64>();
    let rms = (gaps
        .iter()
        .enumerate()
        .map(|(k, g)| (g - mean - a1 * angle(k).cos() - b1 * angle(k).sin()).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    (mean, a1, b1, rms)
}

#[test]
fn gyration_gap_is_a_sinusoid_with_the_throw_of_the_geometry() {
    // First order in θ: the mantle point moves by θ u × (x − pivot) with u ⊥ the tilt, so the
    // horizontal gap changes by θ cos ψ (z_p − z − r_m' ρ), ψ the azimuth from the tilt
    // direction: the half-throw is θ (z_p − z − r_m' ρ) and the gap is largest towards the tilt.
    let (omega, theta) = (30.0, 0.01);
    let chamber = cone_chamber(36, 4);
    let motion = gyration_cycle(omega, theta, 48);
    let slope = (0.11 - 0.29) / 0.45;
    // Second-order terms are O(θ) relative to the first-order half-throw.
    let rel_tol = 2.0 * theta;
    for i in [0, 7, 30] {
        let tilt_az = omega * motion.time(i);
        for z in [0.45, 0.6, 0.75] {
            let gaps: Vec<f64> = (0..144)
                .map(|k| chamber.horizontal_gap_at(&motion, i, z, TAU * k as f64 / 144.0).unwrap().gap)
                .collect();
            let (mean, a1, b1, rms) = first_harmonic(&gaps);
            let rho = chamber.concave.radius_clamped(z).0 - mean;
            let half_throw = theta * (PIVOT[2] - z - slope * rho);
            let amp = a1.hypot(b1);
            assert!((amp - half_throw).abs() < rel_tol * half_throw, "z {z}: {amp} vs {half_throw}");
            // The open side faces the tilt direction.
            let phase = b1.atan2(a1);
            let dphi = (phase - tilt_az).rem_euclid(TAU);
            assert!(dphi.min(TAU - dphi) < rel_tol, "phase {phase} vs tilt {tilt_az}");
            assert!(rms < rel_tol * half_throw, "not a sinusoid: rms {rms} vs amplitude {amp}");
        }
    }
}

#[test]
fn slower_gyration_stacks_fewer_zones_and_the_seed_speed_falls_through() {
    // Cylinders: a vertical mantle never holds the bed, so the advance is the free fall
    // ½ g (T/2)², and a zone is the larger of it and a twelfth of the chamber (zones.rs).
    let chamber = cylinder_chamber(12);
    let count = |omega: f64| {
        let cycle = ChamberCycle::new(&chamber, &gyration_cycle(omega, 0.01, 24), STANDARD_GRAVITY, 5).unwrap();
        let t_half = PI / omega;
        let shortest = (chamber.feed_level - cycle.range.discharge) / GEOMETRY_ZONES as f64;
        assert!((cycle.zones[0].top - chamber.feed_level).abs() < 1e-15);
        assert!((cycle.zones.last().unwrap().bottom - cycle.range.discharge).abs() < 1e-15);
        for pair in cycle.zones.windows(2) {
            assert_eq!(pair[0].bottom, pair[1].top);
            let step = pair[0].top - pair[0].bottom;
            let fall = 0.5 * STANDARD_GRAVITY * t_half * t_half;
            let a = pair[0].advance;
            assert!((a.free_fall - fall).abs() < 1e-12 && a.advance == a.free_fall, "ω = {omega}: {a:?} vs {fall}");
            assert!((step - fall.max(shortest)).abs() < 1e-12, "{step} vs {fall} / {shortest}");
        }
        (cycle.zone_count(), cycle.warnings)
    };
    let (fast, slow, slower) = (count(40.0), count(25.0), count(12.0));
    assert!(fast.0 > slow.0 && slow.0 > slower.0, "{} {} {}", fast.0, slow.0, slower.0);
    assert!(fast.0 <= GEOMETRY_ZONES + 1);
    assert!(fast.1.is_empty());
    let (seed, warnings) = count(1.483);
    assert_eq!(seed, 1);
    match warnings.as_slice() {
        [ChamberWarning::FallsThrough { fall, chamber_height }] => assert!(fall > chamber_height),
        other => panic!("expected a falls-through warning, got {other:?}"),
    }
}

#[test]
fn larger_eccentric_angle_compresses_more() {
    let chamber = cone_chamber(12, 2);
    let zones =
        |theta: f64| ChamberCycle::new(&chamber, &gyration_cycle(30.0, theta, 24), STANDARD_GRAVITY, 5).unwrap();
    // Both advances (the mantle's withdrawal, ∝ θ) are below a twelfth of the chamber: the zones
    // follow the geometry alone.
    let (small, large) = (zones(0.003), zones(0.006));
    assert_eq!(small.zone_count(), large.zone_count());
    for (a, b) in small.zones.iter().zip(&large.zones) {
        assert!(b.epsilon > a.epsilon && a.epsilon > 0.0);
        assert!(b.closed_gap < a.closed_gap);
    }
    assert!(large.profile.oss - large.profile.css > small.profile.oss - small.profile.css);
}

/// Mantle's work on the bed over the samples, `−∫ (F_ext·v_O1 + N_ext·ω) dt` (trapezoid), from
/// the wrench series and the pose velocities only.
fn work_on_bed(load: &CrushingLoad, motion: &CycleMotion) -> f64 {
    let power: Vec<f64> = motion
        .samples()
        .iter()
        .zip(load.force.iter().zip(&load.moment))
        .map(|(m, (f, n))| -(f.dot(&m.velocity) + n.dot(&m.angular_velocity)))
        .collect();
    let t = motion.times();
    (1..t.len()).map(|i| 0.5 * (power[i] + power[i - 1]) * (t[i] - t[i - 1])).sum()
}

fn energy_error(chamber: &Chamber, motion: &CycleMotion, law: &PressureLaw) -> (f64, CrushingLoad) {
    let cycle = ChamberCycle::new(chamber, motion, STANDARD_GRAVITY, 5).unwrap();
    let load = CrushingLoad::new(chamber, motion, &cycle, law, &[]).unwrap();
    assert!(load.energy > 0.0);
    ((work_on_bed(&load, motion) - load.energy).abs() / load.energy, load)
}

/// The trapezoid work and the sampled V_o, V_c are O(Δt²): halving Δt must cut the error by
/// well over 2 (4 asymptotically); 3 leaves room for the pre-asymptotic range.
const MIN_CONVERGENCE_RATIO: f64 = 3.0;

#[test]
fn mantle_work_on_the_bed_equals_e1_and_converges_with_the_step() {
    let law = PressureLaw::new(2.0e6, 2.5e8, 0.0).unwrap();
    let chamber = cone_chamber(8, 4);
    let errors: Vec<f64> =
        [64, 128, 256, 512].iter().map(|&m| energy_error(&chamber, &gyration_cycle(30.0, 0.01, m), &law).0).collect();
    eprintln!("gyration: relative |work − E1| / E1 for 64, 128, 256, 512 samples: {errors:?}");
    for pair in errors.windows(2) {
        assert!(pair[0] > MIN_CONVERGENCE_RATIO * pair[1], "errors {errors:?}");
    }
    assert!(errors[3] < 1e-3, "errors {errors:?}");
}

#[test]
fn identity_holds_for_every_sector_count_and_the_wrench_converges_with_sectors() {
    // The load and the bed volumes share their quadrature nodes, so the identity error is the
    // time discretisation alone, whatever the sector count; the wrench itself converges to the
    // continuum one as the sectors are refined.
    let law = PressureLaw::default();
    let motion = gyration_cycle(30.0, 0.01, 192);
    let mut forces = Vec::new();
    for sectors in [6, 12, 24, 48] {
        let (err, load) = energy_error(&cone_chamber(sectors, 2), &motion, &law);
        assert!(err < 1e-3, "sectors {sectors}: error {err}");
        // Cycle-mean horizontal force magnitude.
        eprintln!("sectors {sectors}: identity error {err:e}");
        forces.push(load.force.iter().map(|f| f.x.hypot(f.y)).sum::<f64>() / load.force.len() as f64);
    }
    eprintln!("cycle-mean horizontal force (N) for 6, 12, 24, 48 sectors: {forces:?}");
    let diffs: Vec<f64> = forces.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    for pair in diffs.windows(2) {
        assert!(pair[1] < pair[0], "force {forces:?}");
    }
    // Kilonewton order for this 0.3 m chamber at 286 rpm.
    assert!(forces[3] > 1e3, "force {forces:?}");
}

#[test]
fn identity_holds_for_a_harmonic_trajectory_too() {
    // Circular translation of O1 with a small first-order tilt: any trajectory source works.
    let omega = 25.0;
    let e = 0.004;
    let h = Harmonic::new(
        omega,
        Vec6::new(0.0, 0.0, HOME[2], 0.0, 0.0, 0.0),
        vec![Vec6::new(e, 0.0, 0.0, 0.0, 0.004, 0.0)],
        vec![Vec6::new(0.0, e, 0.0, -0.004, 0.0, 0.0)],
    )
    .unwrap();
    let period = TAU / omega;
    let law = PressureLaw::default();
    let chamber = cone_chamber(12, 4);
    let errors: Vec<f64> = [96, 192, 384]
        .iter()
        .map(|&m| {
            let times: Vec<f64> = (0..=m).map(|i| i as f64 * period / m as f64).collect();
            let poses: Vec<PoseState> = times.iter().map(|&t| h.state(t)).collect();
            energy_error(&chamber, &CycleMotion::new(&times, &poses, period).unwrap(), &law).0
        })
        .collect();
    eprintln!("harmonic: relative |work − E1| / E1 for 96, 192, 384 samples: {errors:?}");
    for pair in errors.windows(2) {
        assert!(pair[0] > MIN_CONVERGENCE_RATIO * pair[1], "errors {errors:?}");
    }
}

#[test]
fn crushing_wrench_rotates_with_the_gyration() {
    // A quarter period later the pose is the current one turned by Rz(π/2); with sectors and
    // samples both divisible by 4 the discretised chamber has the same symmetry, so the wrench
    // (force and moment about O1) turns with it to round-off.
    let (m, sectors) = (64, 16);
    let chamber = cone_chamber(sectors, 4);
    let motion = gyration_cycle(30.0, 0.01, m);
    let cycle = ChamberCycle::new(&chamber, &motion, STANDARD_GRAVITY, 5).unwrap();
    let load = CrushingLoad::new(&chamber, &motion, &cycle, &PressureLaw::default(), &[]).unwrap();
    let quarter = rz(PI / 2.0);
    let scale = load.force.iter().map(|f| f.norm()).fold(0.0, f64::max);
    let mscale = load.moment.iter().map(|n| n.norm()).fold(0.0, f64::max);
    assert!(scale > 0.0 && mscale > 0.0);
    for i in 0..m - m / 4 {
        let j = i + m / 4;
        assert!((load.force[j] - quarter * load.force[i]).norm() < 1e-9 * scale, "sample {i}");
        assert!((load.moment[j] - quarter * load.moment[i]).norm() < 1e-9 * mscale, "sample {i}");
    }
    // The closing sectors lie just behind the closed side (ψ ∈ (π, 2π)); the bed pushes the
    // mantle away from them, so the horizontal force has a positive component along the tilt.
    for (i, f) in load.force.iter().enumerate() {
        let tilt = Vec3::new((30.0 * motion.time(i)).cos(), (30.0 * motion.time(i)).sin(), 0.0);
        assert!(f.dot(&tilt) > 0.0, "sample {i}: force {f:?}");
    }
}

/// The flow of `chamber` under a gyration at `omega` (rad/s), eccentric angle `theta` (rad),
/// `m` samples per period.
fn flow(chamber: &Chamber, omega: f64, theta: f64, m: usize) -> (ChamberCycle, Flow) {
    let motion = gyration_cycle(omega, theta, m);
    let cycle = ChamberCycle::new(chamber, &motion, STANDARD_GRAVITY, 5).unwrap();
    let flow = Flow::new(&cycle, motion.period(), DEFAULT_BULK_DENSITY).unwrap();
    (cycle, flow)
}

/// Relative round-off of sums over zones and sectors.
const FLOW_ROUNDOFF: f64 = 1e-12;

#[test]
fn every_zone_carries_the_choke_flow_and_a_free_fall_zone_passes_its_open_bed_per_stroke() {
    // Cylinders: a vertical mantle never holds the bed back, so every zone is in free fall and
    // its advance per stroke is the stacking's fall, the zone's height (zones.rs): each full zone
    // passes its open bed volume V_o per stroke.
    let omega = 30.0;
    let (cycle, f) = flow(&cylinder_chamber(24), omega, 0.01, 96);
    let period = TAU / omega;
    assert!(cycle.zone_count() > 3);
    let last = cycle.zone_count() - 1;
    for (k, (zone, z)) in cycle.zones.iter().zip(&f.zones).enumerate() {
        assert!(zone.advance.mantle_limit.is_infinite());
        if k < last {
            assert!((z.advance - (zone.top - zone.bottom)).abs() < 1e-12, "zone {k}");
            let passed = z.bulk_density * zone.open_volume * zone.strokes / period;
            assert!((passed - z.capacity).abs() < FLOW_ROUNDOFF * passed, "zone {k}");
        }
    }
    // Mass conservation from zone to zone: at the chamber's flow every zone carries it. At and
    // below the choke it moves at its advance, filled to Q/Q_k, one stroke per advance; above it
    // the chamber is full and backed up, so a particle spends Q_k/Q times as many strokes there.
    for (k, (zone, z)) in cycle.zones.iter().zip(&f.zones).enumerate() {
        let spent = (zone.top - zone.bottom) / z.advance;
        if k < f.choke {
            assert_eq!(z.fill, 1.0);
            assert!((z.events * f.mass_flow - spent * z.capacity).abs() < FLOW_ROUNDOFF * z.capacity * spent);
        } else {
            assert!((z.fill * z.capacity - f.mass_flow).abs() < FLOW_ROUNDOFF * f.mass_flow, "zone {k}");
            assert!((z.events - spent).abs() < FLOW_ROUNDOFF * spent);
        }
        assert!(z.fill <= 1.0 && z.fill > 0.0);
        // The residence in strokes: fill · ρ_k V_o strokes / (Q T).
        let residence = z.fill * z.bulk_density * zone.open_volume * zone.strokes / (f.mass_flow * period);
        assert!((residence - z.events).abs() < 1e-9 * z.events, "zone {k}: {residence} vs {}", z.events);
    }
    assert_eq!(f.zones[f.choke].fill, 1.0);
    assert_eq!(f.mass_flow, f.zones.iter().map(|z| z.capacity).fold(f64::INFINITY, f64::min));
    // The bed density: the feed's in zone 1, then what the zone above compressed it to.
    assert_eq!(f.zones[0].bulk_density, DEFAULT_BULK_DENSITY);
    for (k, pair) in cycle.zones.windows(2).enumerate() {
        let expected = DEFAULT_BULK_DENSITY * pair[0].open_volume / pair[0].closed_volume;
        assert!((f.zones[k + 1].bulk_density - expected).abs() < FLOW_ROUNDOFF * expected);
        assert!(f.zones[k + 1].bulk_density > DEFAULT_BULK_DENSITY);
    }
    assert!((f.volume_per_cycle * DEFAULT_BULK_DENSITY - f.mass_flow * period).abs() < FLOW_ROUNDOFF * f.mass_flow);
}

#[test]
fn capacity_is_proportional_to_the_throw_where_the_mantle_holds_the_bed() {
    // The loaded example's cone at 30 rad/s: the mantle (22° from the vertical) withdraws by a
    // few mm, letting the bed descend far less than it would fall, so the choke passes in
    // proportion to the throw (Metso: capacity proportional to throw).
    let chamber = cone_chamber(36, 4);
    let q: Vec<f64> = [0.001, 0.002, 0.003, 0.004].iter().map(|&t| flow(&chamber, 30.0, t, 128).1.mass_flow).collect();
    for pair in q.windows(2) {
        assert!(pair[1] > pair[0], "{q:?}");
    }
    assert!(q[3] >= 1.5 * q[0], "{q:?}");
    // Mantle-restricted: the choke's advance is its normal stroke over sin α, linear in θ, so four
    // times the throw passes nearly four times as much (the cross-sections change a little).
    let motion = gyration_cycle(30.0, 0.003, 128);
    let (cycle, f) = flow(&chamber, 30.0, 0.003, 128);
    let choke = &cycle.zones[f.choke].advance;
    assert!(choke.advance == choke.mantle_limit && choke.mantle_limit < choke.free_fall);
    assert_eq!(f.zones[f.choke].advance, choke.advance);
    // Measured at the zone's upper edge, where the stacking measured it.
    let gaps = HeightGaps::at(&chamber, &motion, cycle.zones[f.choke].top).unwrap();
    let stroke = gaps.mean_open() - gaps.mean_closed();
    let sin_alpha = 0.4 / (1.0f64 + 0.16).sqrt(); // mantle slope dr/dζ = −0.4
    assert!((choke.mantle_limit - stroke / sin_alpha).abs() < 1e-12);
    assert!(q[3] / q[0] > 3.0 && q[3] / q[0] < 5.0, "{q:?}");
}

#[test]
fn capacity_has_a_maximum_in_speed_and_falls_beyond_it() {
    // Evertsson: below the maximum the withdrawing mantle limits the advance (Q ∝ strokes/T ∝ ω),
    // above it the free fall does (½ g (π/ω)², Q ∝ 1/ω). With θ = 3 mrad the two meet inside
    // 15–120 rad/s for this cone (the top zone's few-mm mantle descent equals the fall near 90).
    let chamber = cone_chamber(12, 2);
    let q = |omega: f64| flow(&chamber, omega, 0.003, 64);
    let speeds = [15.0, 30.0, 60.0, 90.0, 120.0];
    let flows: Vec<(ChamberCycle, Flow)> = speeds.iter().map(|&w| q(w)).collect();
    let mass: Vec<f64> = flows.iter().map(|f| f.1.mass_flow).collect();
    let best = (0..mass.len()).fold(0, |b, i| if mass[i] > mass[b] { i } else { b });
    assert!(best > 0 && best < mass.len() - 1, "maximum inside the range: {mass:?}");
    assert!(mass[best + 1..].windows(2).all(|p| p[1] < p[0]) && mass[best + 1] < mass[best], "{mass:?}");
    assert!(mass[..=best].windows(2).all(|p| p[1] > p[0]), "{mass:?}");
    // Far above the maximum the choke falls freely, far below the mantle holds it.
    let choke = |(cycle, f): &(ChamberCycle, Flow)| cycle.zones[f.choke].advance;
    let (slow, fast) = (choke(&flows[0]), choke(&flows[speeds.len() - 1]));
    assert!(slow.advance < slow.free_fall);
    assert!(fast.advance == fast.free_fall);
}

#[test]
fn capacity_grows_with_the_closed_side_setting() {
    // The bowl moved out radially by 0, 4, 8 mm: wider cross-sections everywhere.
    let cone = |shift: f64| {
        let concave = LinerProfile::new(&[(0.42, 0.33 + shift), (0.62, 0.26 + shift), (0.82, 0.19 + shift)]).unwrap();
        let mantle = LinerProfile::new(&[(-0.05, 0.29), (0.40, 0.11)]).unwrap();
        Chamber { concave, mantle, feed_level: 0.80, sectors: 12, bands_per_zone: 2 }.validated().unwrap()
    };
    let runs: Vec<(f64, f64)> = [0.0, 0.004, 0.008]
        .iter()
        .map(|&s| {
            let (cycle, f) = flow(&cone(s), 30.0, 0.003, 64);
            (cycle.profile.css, f.mass_flow)
        })
        .collect();
    for pair in runs.windows(2) {
        assert!(pair[1].0 > pair[0].0 && pair[1].1 > pair[0].1, "{runs:?}");
    }
}

#[test]
fn bad_chambers_name_the_field() {
    let concave = LinerProfile::new(&[(0.42, 0.33), (0.82, 0.19)]).unwrap();
    let mantle = LinerProfile::new(&[(-0.05, 0.29), (0.40, 0.11)]).unwrap();
    // Penetration: an eccentric angle whose throw exceeds the gap.
    let chamber =
        Chamber { concave: concave.clone(), mantle: mantle.clone(), feed_level: 0.80, sectors: 12, bands_per_zone: 2 }
            .validated()
            .unwrap();
    let e = ChamberCycle::new(&chamber, &gyration_cycle(30.0, 0.08, 24), STANDARD_GRAVITY, 5).unwrap_err();
    assert_eq!(e.field, "mantle");
    assert!(e.reason.contains("touches or crosses") && e.reason.contains("t = ") && e.reason.contains("z = "), "{e}");
    // Feed below the discharge; feed above the liners.
    // (a mantle starting at ζ = 0 puts the discharge at its rim, ≈ 0.45 m, above the concave bottom)
    let short_mantle = LinerProfile::new(&[(0.0, 0.27), (0.40, 0.11)]).unwrap();
    let low =
        Chamber { concave: concave.clone(), mantle: short_mantle, feed_level: 0.44, sectors: 12, bands_per_zone: 2 }
            .validated()
            .unwrap();
    assert_eq!(
        ChamberCycle::new(&low, &gyration_cycle(30.0, 0.01, 24), STANDARD_GRAVITY, 5).unwrap_err().field,
        "feed_level"
    );
    assert_eq!(
        Chamber { concave: concave.clone(), mantle: mantle.clone(), feed_level: 0.30, sectors: 12, bands_per_zone: 2 }
            .validated()
            .unwrap_err()
            .field,
        "feed_level"
    );
    let high =
        Chamber { concave: concave.clone(), mantle: mantle.clone(), feed_level: 0.95, sectors: 12, bands_per_zone: 2 }
            .validated()
            .unwrap();
    assert_eq!(
        ChamberCycle::new(&high, &gyration_cycle(30.0, 0.01, 24), STANDARD_GRAVITY, 5).unwrap_err().field,
        "feed_level"
    );
    // A mantle at rest compresses nothing: an answer that says so (zero throw, MODEL.md §7).
    let rest = PoseState::at_rest(Vec6::new(0.0, 0.0, HOME[2], 0.0, 0.0, 0.0));
    let still = CycleMotion::new(&[0.0, 0.1, 0.2], &[rest; 3], 0.2).unwrap();
    let nothing = ChamberCycle::new(&chamber, &still, STANDARD_GRAVITY, 5).unwrap();
    assert!(nothing.warnings.contains(&ChamberWarning::NothingCompressed), "{:?}", nothing.warnings);
    assert!(nothing.zones.iter().all(|z| z.epsilon == 0.0 && z.strokes == 0.0 && z.open_volume > 0.0));
    // Sector bounds, motion shape, spreads.
    assert_eq!(
        Chamber { concave: concave.clone(), mantle: mantle.clone(), feed_level: 0.8, sectors: 0, bands_per_zone: 2 }
            .validated()
            .unwrap_err()
            .field,
        "sectors"
    );
    assert_eq!(
        Chamber { concave, mantle, feed_level: 0.8, sectors: 721, bands_per_zone: 2 }.validated().unwrap_err().field,
        "sectors"
    );
    assert_eq!(CycleMotion::new(&[0.0, 0.1], &[rest; 2], 0.1).unwrap_err().field, "times");
    assert_eq!(CycleMotion::new(&[0.0, 0.1, 0.1], &[rest; 3], 0.1).unwrap_err().field, "times[2]");
    assert_eq!(CycleMotion::new(&[0.0, 0.1, 0.2], &[rest; 3], 1.0).unwrap_err().field, "times");
    assert_eq!(CycleMotion::new(&[0.0, 0.1, 0.2], &[rest; 3], -1.0).unwrap_err().field, "period");
    let motion = gyration_cycle(30.0, 0.01, 24);
    let cycle = ChamberCycle::new(&chamber, &motion, STANDARD_GRAVITY, 5).unwrap();
    let e = CrushingLoad::new(&chamber, &motion, &cycle, &PressureLaw::default(), &[0.1]).unwrap_err();
    assert_eq!(e.field, "spreads");
    assert_eq!(ChamberCycle::new(&chamber, &motion, 0.0, 5).unwrap_err().field, "gravity");
    // Profile errors carry their index (the caller prefixes `concave` / `mantle`).
    assert_eq!(LinerProfile::new(&[(0.4, 0.3), (0.3, 0.2)]).unwrap_err().at("concave").field, "concave[1].z");
    assert_eq!(LinerProfile::new(&[(0.4, -0.3), (0.5, 0.2)]).unwrap_err().at("mantle").field, "mantle[0].r");
}

proptest::proptest! {
    #![proptest_config(crate::common::proptest_seed::seeded(48))]

    /// The solved mantle point lies on the moved mantle surface, `|X_⊥| = r_m(X_3)` with
    /// `X = Rᵀ(x − p)`, and its normal is orthogonal to the surface's meridian and hoop tangents.
    #[test]
    fn solved_point_is_on_the_mantle_surface(
        omega in 5.0f64..60.0, theta in 0.0f64..0.02, t in 0.0f64..1.0, z in 0.43f64..0.80, az in 0.0f64..TAU,
    ) {
        let chamber = cone_chamber(4, 1);
        let pose = gyration_pose(omega, theta, t);
        let motion = CycleMotion::new(&[0.0, 0.5, 1.0], &[pose; 3], 1.0).unwrap();
        let pt = chamber.horizontal_gap_at(&motion, 0, z, az).unwrap();
        proptest::prop_assert!(pt.gap > 0.0);
        let (r, p) = (pose.rotation(), pose.position());
        let x = Vec3::new(pt.rho * az.cos(), pt.rho * az.sin(), z);
        let xm = r.transpose() * (x - p);
        let (rm, slope) = chamber.mantle.radius_clamped(xm.z);
        proptest::prop_assert!((xm.x.hypot(xm.y) - rm).abs() < GAP_ROUNDOFF);
        let radial = Vec3::new(xm.x, xm.y, 0.0).normalize();
        let meridian = r * (radial * slope + Vec3::z());
        let hoop = r * Vec3::z().cross(&radial);
        proptest::prop_assert!(pt.normal.dot(&meridian).abs() < 1e-12 && pt.normal.dot(&hoop).abs() < 1e-12);
        proptest::prop_assert!((pt.gap - (chamber.concave.radius_clamped(z).0 - pt.rho)).abs() < 1e-15);
    }
}

#[test]
fn zone_liner_areas_add_up_to_the_mantle_band() {
    // Σ A_k over the zones is the mantle's lateral area between the discharge and the feed
    // level. The cone's area element is linear in z (midpoint rule exact) and the first-order
    // tilt terms cancel over the sectors, so the residue is O(θ²) ≈ 1e-6 relative at θ = 1e-3.
    let theta = 1e-3;
    let chamber = cone_chamber(12, 2);
    let cycle = ChamberCycle::new(&chamber, &gyration_cycle(30.0, theta, 24), STANDARD_GRAVITY, 5).unwrap();
    let total: f64 = cycle.zones.iter().map(|z| z.area).sum();
    // At home O1 is at z = 0.45 m; the gyration moves it by O(θ²) vertically.
    let band = chamber.mantle.lateral_area(cycle.range.discharge - HOME[2], chamber.feed_level - HOME[2]);
    assert!((total - band).abs() < 1e-5 * band, "{total} vs {band}");
    // E1_k = strokes · A_k b_k ∫p dε with A_k b_k the open bed volume per stroke (seed eq. 53),
    // and that is the sum over the cells' strokes.
    let law = PressureLaw::default();
    for z in &cycle.zones {
        let v_open: f64 = z.cells.iter().flat_map(|c| c.strokes.iter()).map(|s| s.weight * s.open_volume).sum();
        assert!((z.area * z.open_volume_per_area() * z.strokes - v_open).abs() < 1e-12 * v_open);
        let by_zone = z.strokes * z.open_volume * law.energy_density(z.epsilon, 0.0);
        assert!((by_zone - z.energy(&law, 0.0)).abs() < 1e-12 * by_zone, "{by_zone} vs {}", z.energy(&law, 0.0));
    }
}

/// Translation of O1 on a circle of radius `delta` at ω in the horizontal plane (no tilt),
/// declared with period `period` (a multiple of 2π/ω) and sampled at `m` equal steps: harmonic,
/// not a gyration.
fn circle_motion(omega: f64, delta: f64, period: f64, m: usize) -> CycleMotion {
    let times: Vec<f64> = (0..=m).map(|i| i as f64 * period / m as f64).collect();
    let poses: Vec<PoseState> = times
        .iter()
        .map(|&t| {
            let (s, c) = (omega * t).sin_cos();
            PoseState {
                q: Vec6::new(delta * c, delta * s, HOME[2], 0.0, 0.0, 0.0),
                q_dot: Vec6::new(-delta * omega * s, delta * omega * c, 0.0, 0.0, 0.0, 0.0),
                q_ddot: Vec6::zeros(),
            }
        })
        .collect();
    CycleMotion::new(&times, &poses, period).unwrap()
}

fn circle_cycle(omega: f64, delta: f64, m: usize) -> CycleMotion {
    circle_motion(omega, delta, TAU / omega, m)
}

/// Parallel cones, slope dr/dz = −tan φ: the normal gap is the horizontal offset times cos φ,
/// `g = (|P_⊥ − p_⊥| − r_m(z − z_O1)) cos φ`, and CSS/OSS are `(Δ ∓ δ) cos φ` for a horizontal
/// gap Δ and a translation δ.
#[test]
fn conical_chamber_normal_gap_is_the_closed_form() {
    let tan_phi: f64 = 0.35;
    let cos_phi = 1.0 / (1.0 + tan_phi * tan_phi).sqrt();
    let r_c = |z: f64| 0.33 - tan_phi * (z - 0.42);
    let r_m = |zeta: f64| 0.28 - tan_phi * (zeta + 0.03);
    let concave = LinerProfile::new(&[(0.42, r_c(0.42)), (0.62, r_c(0.62)), (0.82, r_c(0.82))]).unwrap();
    let mantle = LinerProfile::new(&[(-0.10, r_m(-0.10)), (0.45, r_m(0.45))]).unwrap();
    let chamber = Chamber { concave, mantle, feed_level: 0.80, sectors: 36, bands_per_zone: 4 }.validated().unwrap();
    let (delta, delta_h) = (0.005, 0.05);
    let motion = circle_cycle(30.0, delta, 72);
    for i in [0, 9, 40] {
        let p = motion.sample(i).position;
        for (z, az) in [(0.45, 0.3), (0.6, 2.0), (0.78, 4.4)] {
            let g = chamber.gap_at(&motion, i, z, az).unwrap();
            let rho = (r_c(z) * az.cos() - p.x).hypot(r_c(z) * az.sin() - p.y);
            let exact = (rho - r_m(z - HOME[2])) * cos_phi;
            assert!((g - exact).abs() < 1e-14, "z {z} az {az}: {g} vs {exact}");
        }
    }
    // 72 samples: the offset direction passes every sector's mid-azimuth.
    let cycle = ChamberCycle::new(&chamber, &motion, STANDARD_GRAVITY, 5).unwrap();
    assert!((cycle.profile.css - (delta_h - delta) * cos_phi).abs() < 1e-14, "{}", cycle.profile.css);
    assert!((cycle.profile.oss - (delta_h + delta) * cos_phi).abs() < 1e-14, "{}", cycle.profile.oss);
    // The zone's selection scale is the normal closed gap: at most (Δ − δ)/… never the horizontal one.
    for z in &cycle.zones {
        assert!(z.closed_gap < delta_h * cos_phi && z.open_gap > z.closed_gap);
    }
}

/// Two strokes per declared period: the circle declared at ω/2 (period 2T, two strokes) has
/// the zones of the circle declared at ω, twice the energy per declared period, and its load
/// still does the work E1 on the beds.
#[test]
fn two_strokes_per_period_give_the_same_zones_and_twice_the_energy() {
    let chamber = cone_chamber(12, 4);
    let law = PressureLaw::default();
    let t = TAU / 30.0;
    let one = circle_motion(30.0, 0.004, t, 200);
    let two = circle_motion(30.0, 0.004, 2.0 * t, 400);
    let (a, b) = (
        ChamberCycle::new(&chamber, &one, STANDARD_GRAVITY, 5).unwrap(),
        ChamberCycle::new(&chamber, &two, STANDARD_GRAVITY, 5).unwrap(),
    );
    assert!(a.zone_count() > 2);
    assert_eq!(a.zone_count(), b.zone_count());
    for (x, y) in a.zones.iter().zip(&b.zones) {
        // Stroke counts are weights (amplitude over range): the second period's extremes differ
        // from the first's by the rounding of cos(ωt) one period later.
        assert!((x.strokes - 1.0).abs() < 1e-12 && (y.strokes - 2.0).abs() < 1e-12, "{} {}", x.strokes, y.strokes);
        assert!((x.bottom - y.bottom).abs() < 1e-12 && (x.fall_time - y.fall_time).abs() < 1e-12);
        assert!((x.epsilon - y.epsilon).abs() < 1e-12 * x.epsilon, "{} vs {}", x.epsilon, y.epsilon);
        assert!((x.closed_gap - y.closed_gap).abs() < 1e-15 && (x.share - y.share).abs() < 1e-12);
        let (ex, ey) = (x.energy(&law, 0.0), y.energy(&law, 0.0));
        assert!((ey - 2.0 * ex).abs() < 1e-9 * ex, "{ey} vs 2 × {ex}");
    }
    let (ea, la) = energy_error(&chamber, &one, &law);
    let (eb, lb) = energy_error(&chamber, &two, &law);
    assert!(ea < 1e-3 && eb < 1e-3, "work vs E1: {ea}, {eb}");
    assert!((lb.energy - 2.0 * la.energy).abs() < 1e-9 * la.energy);
}
