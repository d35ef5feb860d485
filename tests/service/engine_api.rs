//! Issue 13: the whole loaded cycle through the engine API alone — model types in, the
//! engine's typed report out, no `api::` or `wire::` on the way. The inputs are built from
//! `data/loaded_example.json` with the model's own constructors.

use crusher_cycle::engine::{
    run_cycle, ChamberInput, CrushingInput, CrushingZones, CycleInput, OutputSpec, DEFAULT_MAX_CONDITION,
};
use crusher_cycle::model::chamber::heights::DEFAULT_PROFILE_LEVELS;
use crusher_cycle::model::chamber::{Chamber, LinerProfile, PressureLaw, STANDARD_GRAVITY};
use crusher_cycle::model::comminution::{sqrt2_series, Breakage, Selection, SizeClasses, SizeLaw};
use crusher_cycle::model::design::{Actuator, Design, Mantle};
use crusher_cycle::model::dynamics::LegModel;
use crusher_cycle::model::math::{Mat3, Vec3};
use crusher_cycle::model::trajectory::{Gyration, TimeGrid, Trajectory};
use serde_json::Value;

const EXAMPLE: &str = include_str!("../../data/loaded_example.json");

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}
fn vec3(v: &Value) -> Vec3 {
    Vec3::new(num(&v[0]), num(&v[1]), num(&v[2]))
}
fn points(v: &Value) -> Vec<(f64, f64)> {
    v.as_array().unwrap().iter().map(|p| (num(&p[0]), num(&p[1]))).collect()
}

/// The loaded example as engine inputs.
fn loaded_example() -> (CycleInput, CrushingInput) {
    let r: Value = serde_json::from_str(EXAMPLE).expect("example parses");
    let d = &r["design"];
    let joints = |key: &str| std::array::from_fn(|i| vec3(&d[key][i]));
    let m = &d["mantle"];
    let inertia = Mat3::from_fn(|i, j| num(&m["inertia"][i][j]));
    let mantle = Mantle::new(num(&m["mass"]), inertia, vec3(&m["com"])).unwrap();
    let a = &d["actuator"];
    let actuator = Actuator::new(
        num(&a["cylinder_mass"]),
        num(&a["cylinder_com"]),
        num(&a["cylinder_inertia"]),
        num(&a["piston_mass"]),
        num(&a["piston_com"]),
        num(&a["piston_inertia"]),
        [num(&a["stroke"][0]), num(&a["stroke"][1])],
        None,
    )
    .unwrap();
    let design =
        Design::new(joints("base_joints"), joints("platform_joints"), vec3(&d["home"]), mantle, actuator).unwrap();
    let g = &r["trajectory"]["gyration"];
    let gyration = Gyration {
        omega: num(&g["omega"]),
        eccentric_angle: num(&g["eccentric_angle"]),
        pivot: vec3(&g["pivot"]),
        home: design.home,
        phase: 0.0,
        spin: 0.0,
    }
    .validated()
    .unwrap();
    let t = &r["time"];
    let time = TimeGrid::new(num(&t["start"]), num(&t["end"]), num(&t["step"]), 1_000_000).unwrap();
    let input = CycleInput {
        design,
        trajectory: Trajectory::Gyration(gyration),
        time,
        gravity: vec3(&r["gravity"]),
        max_condition: DEFAULT_MAX_CONDITION,
        leg_model: LegModel::Full,
        regeneration_efficiency: 0.0,
    };
    let c = &r["crushing"];
    let series = &c["feed"]["series"];
    let classes =
        SizeClasses::new(&sqrt2_series(num(&series["largest"]), num(&series["smallest"])).unwrap(), None).unwrap();
    let rr = &c["feed"]["rosin_rammler"];
    let feed = SizeLaw::rosin_rammler(num(&rr["d63"]), num(&rr["exponent"])).unwrap().sample(&classes).unwrap();
    let ch = &c["chamber"];
    let chamber = Chamber {
        concave: LinerProfile::new(&points(&ch["concave"])).unwrap(),
        mantle: LinerProfile::new(&points(&ch["mantle"])).unwrap(),
        feed_level: num(&ch["feed_level"]),
        sectors: ch["sectors"].as_u64().unwrap() as usize,
        bands_per_zone: ch["bands_per_zone"].as_u64().unwrap() as usize,
    }
    .validated()
    .unwrap();
    let p = &c["pressure"];
    let crushing = CrushingInput {
        classes,
        feed,
        zones: CrushingZones::Chamber(ChamberInput {
            chamber,
            gravity: STANDARD_GRAVITY,
            profile_levels: DEFAULT_PROFILE_LEVELS,
            bulk_density: num(&ch["bulk_density"]),
        }),
        selection: Selection::default(),
        breakage: Breakage::default(),
        default_breakage: true,
        pressure: PressureLaw::new(num(&p["k1"]), num(&p["k2"]), num(&p["k_sigma"])).unwrap(),
        bulk_density: num(&ch["bulk_density"]),
        throughput: Some(num(&c["throughput"])),
    };
    (input, crushing)
}

/// Trapezoid work ∫ Σ P_i dt of per-leg power columns over the sample times.
fn work(t: &[f64], legs: &[Vec<f64>; 6]) -> f64 {
    (1..t.len()).map(|k| 0.5 * (t[k] - t[k - 1]) * legs.iter().map(|p| p[k] + p[k - 1]).sum::<f64>()).sum()
}

#[test]
fn the_loaded_cycle_runs_through_the_engine_alone() {
    let (input, crushing) = loaded_example();
    let report = run_cycle(&input, Some(&crushing), &OutputSpec::ALL).expect("analysable");
    let energy = report.energy.as_ref().expect("the energy");
    let chamber = report.chamber.as_ref().expect("zones from the chamber");
    let sr = report.size_reduction.as_ref().expect("a size reduction");
    let e1 = energy.crushing.expect("E1 with a crushing section");
    // E1 is the chamber's pressure integral: its zones' energies, and the size reduction's, add up to it.
    let chamber_sum: f64 = chamber.zones.energy.iter().sum();
    assert!((chamber_sum - e1).abs() <= 1e-12 * e1, "chamber zones {chamber_sum} J vs E1 {e1} J");
    let zone_sum: f64 = sr.zones.iter().map(|z| z.energy).sum();
    assert!((zone_sum - e1).abs() <= 1e-9 * e1, "zones {zone_sum} J vs E1 {e1} J");
    // Loaded minus no-load actuator work over the period is E1 (issue 14: within 2 %).
    let loaded: [Vec<f64>; 6] = std::array::from_fn(|i| report.columns.legs[i].forces.power.clone());
    let no_load: [Vec<f64>; 6] = std::array::from_fn(|i| {
        report.columns.legs[i].power_no_load.clone().expect("no-load forces beside the loaded ones")
    });
    let extra = work(&report.columns.t, &loaded) - work(&report.columns.t, &no_load);
    assert!((extra - e1).abs() < 0.02 * e1, "ΔW {extra} J vs E1 {e1} J");
    // Mass is conserved through the zones, and the product is finer than the feed.
    assert!(sr.mass_balance_error.abs() < 1e-12);
    assert!(sr.p80 < sr.f80);
    // The default breakage law runs outside its range here and says so.
    assert!(sr.warnings.iter().any(|w| w.code.as_str() == "outside_calibrated_range"));
    // A summary-only run gives the same summary, energies and reports, bit for bit.
    let summary_only = run_cycle(&input, Some(&crushing), &OutputSpec::NONE).expect("analysable");
    let columns = &summary_only.columns;
    assert!(columns.t.is_empty() && columns.power.is_empty() && columns.legs.is_empty());
    assert_eq!(summary_only.summary, report.summary);
    assert_eq!(summary_only.energy, report.energy);
    assert_eq!(summary_only.size_reduction, report.size_reduction);
    assert_eq!(summary_only.chamber, report.chamber);
}

/// The trajectory fit through the engine alone gives back the harmonic that made its samples.
#[test]
fn a_fit_through_the_engine_gives_back_the_harmonic_of_its_samples() {
    use crusher_cycle::engine::fit_trajectory;
    use crusher_cycle::model::math::Vec6;
    use crusher_cycle::model::trajectory::{Harmonic, OmegaChoice};
    let mean = Vec6::new(0.001, -0.002, 0.55, 0.01, -0.02, 0.003);
    let cos = vec![Vec6::new(0.004, 0.0, 0.001, 0.02, 0.0, 0.001), Vec6::new(0.0, 0.001, 0.0, 0.0, 0.005, 0.0)];
    let sin = vec![Vec6::new(0.0, 0.004, 0.0, 0.0, 0.02, 0.0), Vec6::new(0.0005, 0.0, 0.0, 0.003, 0.0, 0.0)];
    let harmonic = Harmonic::new(30.0, mean, cos.clone(), sin.clone()).unwrap();
    let t: Vec<f64> = (0..400).map(|k| k as f64 * 1e-3).collect();
    let pose: Vec<Vec6> = t.iter().map(|&tk| harmonic.state(tk).q).collect();
    let report = fit_trajectory(&t, &pose, 2, OmegaChoice::Given(30.0), false).unwrap();
    let fitted = &report.harmonic;
    let off = |got: &[f64; 6], want: &Vec6| (Vec6::from_column_slice(got) - want).amax();
    assert!(off(&fitted.mean, &mean) < 1e-12, "mean {:?}", fitted.mean);
    for k in 0..2 {
        assert!(off(&fitted.cos[k], &cos[k]) < 1e-12 && off(&fitted.sin[k], &sin[k]) < 1e-12, "harmonic {k}");
    }
    assert_eq!(report.samples, t.len());
    assert!(report.warnings.is_empty());
    // Displacements from home are said to be such.
    let relative = fit_trajectory(&t, &pose, 2, OmegaChoice::Given(30.0), true).unwrap();
    assert_eq!(relative.warnings.len(), 1);
}

/// Forward kinematics through the engine alone: the leg lengths of known poses of the loaded
/// example's gyration give those poses back, within the stroke (no warnings).
#[test]
fn forward_kinematics_through_the_engine_gives_back_the_poses() {
    use crusher_cycle::engine::forward_kinematics;
    use crusher_cycle::model::forward_kinematics::FkOptions;
    use crusher_cycle::model::kinematics::inverse_kinematics;
    let (input, _) = loaded_example();
    let times: Vec<f64> = (0..25).map(|k| k as f64 * 0.01).collect();
    let states: Vec<_> = times.iter().map(|&t| input.trajectory.state(t)).collect();
    let lengths: Vec<[f64; 6]> = states
        .iter()
        .map(|s| {
            let kin = inverse_kinematics(&input.design, s).unwrap();
            std::array::from_fn(|i| kin.legs[i].length)
        })
        .collect();
    let options = FkOptions::new(1e-12, 50, DEFAULT_MAX_CONDITION).unwrap();
    let report = forward_kinematics(&input.design, &lengths, None, &options, Some(&times)).unwrap();
    for (k, state) in states.iter().enumerate() {
        for j in 0..6 {
            assert!((report.pose.columns()[j][k] - state.q[j]).abs() < 1e-9, "sample {k}, coordinate {j}");
        }
        assert!(report.residual[k] <= 1e-12);
    }
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
}
