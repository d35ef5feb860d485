//! `POST /v1/calibrate` with surveys whose zones come from a cycle's crushing chamber (issue
//! #15): products measured through `/v1/cycle` (the loaded example) with known parameters are
//! fitted back, the answer's `parameters` pasted into `/v1/cycle` reproduce `product_predicted`
//! bit for bit (numbers are parsed correctly rounded),
//! the calibration's top-level laws replace those of the survey's `cycle.crushing`, and bad
//! input is a 422 naming the field under the survey.

use crate::common::{assert_fitted, assert_problem, post_json};
use crusher_cycle::api::routes::LOADED_EXAMPLE;
use crusher_cycle::config::Limits;
use crusher_cycle::engine::IgnoredFields;
use crusher_cycle::wire::{analysis, CalibrateRequest, CycleRequest};
use serde_json::{json, Value};

/// Noise-free surveys give the parameters back to 1e-6 relative (issue #15).
const RECOVERY: f64 = 1e-6;
/// The work index times the Bond term against the specific energy: a few roundings apart.
const ARITHMETIC: f64 = 1e-14;
/// Objective (Σ w r², fractions²) of a fit that predicts its surveys exactly: the measured
/// retained fractions are differences of the reported passings, the predicted ones the model's
/// own, so they agree to round-off (~1e-16 each), not bit for bit.
const ROUND_OFF_OBJECTIVE: f64 = 1e-24;

/// Parameters the surveys are made with (away from the defaults, m > 0 and κ ∈ [0, 1] for
/// every ε < 0.4).
fn truth() -> Value {
    json!({
        "selection": { "alpha1": 0.6, "alpha2": 2.0, "k3": 2.3 },
        "breakage": { "a1": 5.2, "a2": -12.5, "a3": 0.18, "a4": -0.45 },
        "pressure": { "k1": 0.0, "k2": 3.2e8, "k_sigma": 0.0 }
    })
}

/// The loaded example with its laws set to `laws`: three settings (eccentric angle, feed d63),
/// so that m and κ are seen at several ε.
fn cycle(setting: usize, laws: &Value) -> Value {
    let (eccentric, d63) = [(0.003, 0.030), (0.0025, 0.025), (0.0035, 0.035)][setting];
    let mut c: Value = serde_json::from_str(LOADED_EXAMPLE).unwrap();
    c["trajectory"]["gyration"]["eccentric_angle"] = json!(eccentric);
    c["crushing"]["feed"]["rosin_rammler"]["d63"] = json!(d63);
    for key in ["selection", "breakage", "pressure"] {
        c["crushing"][key] = laws[key].clone();
    }
    c
}

/// `/v1/cycle`'s size reduction of `cycle`.
async fn size_reduction(cycle: &Value) -> Value {
    let mut body = cycle.clone();
    body["output"] = json!({ "fields": ["size_reduction", "energy"] });
    let reply = post_json("/v1/cycle", &body).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    reply.body["size_reduction"].clone()
}

/// Surveys "measured" through `/v1/cycle` under the true parameters; each survey's cycle
/// carries `laws` in its `crushing` (the feed is the cycle's).
async fn surveys(laws: &Value, with_energy: bool) -> Vec<Value> {
    let mut out = Vec::new();
    for setting in 0..3 {
        let measured = size_reduction(&cycle(setting, &truth())).await;
        let mut survey = json!({
            "name": format!("setting {}", setting + 1),
            "cycle": cycle(setting, laws),
            "product": { "passing": measured["product"]["passing"] },
        });
        if with_energy {
            survey["energy"] = json!({ "crushing_per_cycle": measured["energy"]["crushing_per_cycle"] });
        }
        out.push(survey);
    }
    out
}

#[tokio::test]
async fn cycle_surveys_are_fitted_back_and_the_parameters_reproduce_the_cycle() {
    // The surveys' cycles carry the defaults, as the calibration's start does.
    let defaults = json!({ "selection": {}, "pressure": {} });
    let request = json!({ "surveys": surveys(&defaults, true).await });
    let reply = post_json("/v1/calibrate", &request).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    let answer = &reply.body;
    // Default fit with energies: a1..a4 and k2; k2 moves the chamber zones' ε at every trial.
    let names = ["breakage.a1", "breakage.a2", "breakage.a3", "breakage.a4", "pressure.k2"];
    assert_fitted(answer, &names, &truth(), RECOVERY);
    assert!(answer["warnings"].as_array().unwrap().iter().all(|w| w["code"] != "cycle_laws_overridden"));
    // Paste the parameters into /v1/cycle: its size reduction is the predicted one.
    for (setting, survey) in answer["surveys"].as_array().unwrap().iter().enumerate() {
        let pasted = size_reduction(&cycle(setting, &answer["parameters"])).await;
        for key in ["retained", "passing"] {
            assert_eq!(pasted["product"][key], survey["product_predicted"][key]);
        }
        assert_eq!(pasted["energy"]["crushing_per_cycle"], survey["energy_predicted"]);
        // Frequency 1/T and throughput from the cycle: the work index is the cycle's specific
        // energy over the Bond term of the measured P80 and the feed F80 (sizes in µm).
        let measured = size_reduction(&cycle(setting, &truth())).await;
        let specific = measured["specific_energy"].as_f64().expect("the loaded example has a throughput");
        let (p80, f80) = (survey["p80_measured"].as_f64().unwrap(), survey["f80"].as_f64().unwrap());
        let bond = 10.0 / (p80 * 1e6).sqrt() - 10.0 / (f80 * 1e6).sqrt();
        let wi = survey["work_index"].as_f64().expect("a work index");
        assert!((wi * bond - specific).abs() <= ARITHMETIC * specific, "{wi} · {bond} vs {specific}");
    }
}

#[tokio::test]
async fn the_top_level_laws_replace_those_of_the_survey_cycles() {
    // The surveys' cycles carry other laws, the pressure among them (it sets the zones' ε).
    let other = json!({
        "selection": { "alpha1": 0.7, "alpha2": 2.4, "k3": 1.8 },
        "breakage": { "a1": 5.9, "a2": -13.0, "a3": 0.14, "a4": -0.3 },
        "pressure": { "k1": 4.0e7, "k2": 2.0e8, "k_sigma": 0.0 }
    });
    let surveys = surveys(&other, false).await;
    let calibrate = |laws: &Value| {
        let mut body = json!({ "surveys": surveys, "fit": ["breakage.a1"] });
        for key in ["selection", "breakage", "pressure"] {
            body[key] = laws[key].clone();
        }
        body
    };
    // Started at the truth, the fit predicts the measured products: the cycles' laws are unused.
    let reply = post_json("/v1/calibrate", &calibrate(&truth())).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    let objective = reply.body["objective"].as_f64().unwrap();
    assert!(objective < ROUND_OFF_OBJECTIVE, "objective {objective:e}");
    let overridden: Vec<&Value> =
        reply.body["warnings"].as_array().unwrap().iter().filter(|w| w["code"] == "cycle_laws_overridden").collect();
    assert_eq!(overridden.len(), 3, "{:?}", reply.body["warnings"]);
    assert_eq!(
        overridden[0]["items"],
        json!(["cycle.crushing.selection", "cycle.crushing.breakage", "cycle.crushing.pressure"])
    );
    // Started at the cycles' laws instead, the same surveys are not reproduced.
    let reply = post_json("/v1/calibrate", &calibrate(&other)).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    let objective = reply.body["objective"].as_f64().unwrap();
    assert!(objective > 1e6 * ROUND_OFF_OBJECTIVE, "objective {objective:e}");
    assert!(reply.body["warnings"].as_array().unwrap().iter().all(|w| w["code"] != "cycle_laws_overridden"));
}

#[tokio::test]
async fn a_survey_frequency_other_than_the_cycles_is_replaced_with_a_warning() {
    let mut surveys = surveys(&truth(), true).await;
    surveys.truncate(1);
    // ω of the loaded example is 30 rad/s: the same frequency given as ω is no override.
    surveys[0]["omega"] = json!(30.0);
    let body = |s: &Vec<Value>| json!({ "surveys": s, "fit": ["breakage.a1"], "breakage": truth()["breakage"], "pressure": truth()["pressure"] });
    let reply = post_json("/v1/calibrate", &body(&surveys)).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    assert!(reply.body["warnings"].as_array().unwrap().iter().all(|w| w["code"] != "cycle_frequency_overridden"));
    surveys[0]["omega"] = json!(31.0);
    let reply = post_json("/v1/calibrate", &body(&surveys)).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    let warned = reply.body["warnings"].as_array().unwrap().iter().any(|w| w["code"] == "cycle_frequency_overridden");
    assert!(warned, "{:?}", reply.body["warnings"]);
}

#[tokio::test]
async fn bad_cycle_surveys_are_a_422_naming_the_field() {
    let base = json!({ "surveys": surveys(&truth(), false).await });
    let with = |f: &dyn Fn(&mut Value)| {
        let mut b = base.clone();
        f(&mut b);
        b
    };
    let by_hand = json!([{ "compression_ratio": 0.2, "closed_gap": 0.02, "bed_height": 0.025, "area": 0.5 }]);
    let cases: Vec<(Value, &str)> = vec![
        (with(&|b| b["surveys"][1]["zones"] = by_hand.clone()), "surveys[1].cycle"),
        (with(&|b| drop(b["surveys"][1].as_object_mut().unwrap().remove("cycle"))), "surveys[1].zones"),
        (
            with(&|b| drop(b["surveys"][0]["cycle"].as_object_mut().unwrap().remove("crushing"))),
            "surveys[0].cycle.crushing.chamber",
        ),
        (
            with(&|b| {
                let crushing = b["surveys"][0]["cycle"]["crushing"].as_object_mut().unwrap();
                crushing.remove("chamber");
                crushing.insert("zones".into(), by_hand.clone());
            }),
            "surveys[0].cycle.crushing.chamber",
        ),
        (with(&|b| b["surveys"][0]["cycle"]["crushing"]["zones"] = by_hand.clone()), "surveys[0].cycle.crushing.zones"),
        (with(&|b| b["surveys"][2]["cycle"]["time"]["step"] = json!(-1.0)), "surveys[2].cycle.time.step"),
        (
            with(&|b| b["surveys"][2]["cycle"]["trajectory"]["gyration"]["eccentric_angle"] = json!(f64::NAN)),
            "surveys[2].cycle.trajectory.gyration.eccentric_angle",
        ),
        (
            with(&|b| b["surveys"][2]["cycle"]["crushing"]["chamber"]["feed_level"] = json!(5.0)),
            "surveys[2].cycle.crushing.chamber.feed_level",
        ),
        (
            with(&|b| b["surveys"][1]["cycle"]["crushing"]["throughput"] = json!(-5.0)),
            "surveys[1].cycle.crushing.throughput",
        ),
        (
            with(&|b| b["surveys"][1]["product"]["passing"].as_array_mut().unwrap().truncate(3)),
            "surveys[1].product.passing",
        ),
        (
            // Zones by hand need the survey's own feed: there is no cycle to take it from.
            with(&|b| {
                let survey = b["surveys"][1].as_object_mut().unwrap();
                survey.remove("cycle");
                survey.insert("zones".into(), by_hand.clone());
            }),
            "surveys[1].feed",
        ),
    ];
    for (body, field) in cases {
        let reply = post_json("/v1/calibrate", &body).await;
        assert_problem(&reply, 422, Some(field));
    }
}

#[tokio::test]
async fn the_pasted_parameters_reproduce_the_prediction_bit_for_bit() {
    // Through the engine with values (no JSON text in between): the parameters of a fit that
    // moved k2, so the predicted zones were derived again, give /v1/cycle's product exactly.
    let mut body =
        json!({ "surveys": surveys(&truth(), true).await, "fit": ["breakage.a1", "pressure.k2"], "max_iterations": 2 });
    body["breakage"] = truth()["breakage"].clone();
    let request: CalibrateRequest = serde_json::from_value(body).unwrap();
    let limits = Limits::default();
    let report = analysis::calibrate(&request, &IgnoredFields::default(), &limits).unwrap();
    let k2 = report.fitted.iter().find(|f| f.name == "pressure.k2").unwrap();
    assert_ne!(k2.value, k2.start, "the fit moved k2");
    let p = &report.parameters;
    let laws = json!({
        "selection": { "alpha1": p.selection.alpha1, "alpha2": p.selection.alpha2, "k3": p.selection.k3 },
        "breakage": { "a1": p.breakage.a1, "a2": p.breakage.a2, "a3": p.breakage.a3, "a4": p.breakage.a4 },
        "pressure": { "k1": p.pressure.k1, "k2": p.pressure.k2, "k_sigma": p.pressure.k_sigma },
    });
    for (setting, survey) in report.surveys.iter().enumerate() {
        let cycle: CycleRequest = serde_json::from_value(cycle(setting, &laws)).unwrap();
        let response = analysis::cycle(&cycle, &IgnoredFields::default(), &limits).unwrap();
        let sr = response.size_reduction.expect("a size reduction");
        assert_eq!(sr.product.retained, survey.product_predicted.retained);
        assert_eq!(sr.product.passing, survey.product_predicted.passing);
        assert_eq!(sr.energy.crushing_per_cycle, survey.energy_predicted);
    }
}

#[tokio::test]
async fn the_survey_feed_wins_over_the_cycles() {
    // Measured with the feed of setting 2 through the chamber of setting 1.
    let mut measured_with = cycle(0, &truth());
    measured_with["crushing"]["feed"] = cycle(1, &truth())["crushing"]["feed"].clone();
    let measured = size_reduction(&measured_with).await;
    let survey = json!({
        "cycle": cycle(0, &truth()),
        "feed": measured_with["crushing"]["feed"],
        "product": { "passing": measured["product"]["passing"] },
    });
    let mut body = json!({ "surveys": [survey], "fit": ["breakage.a1"] });
    for key in ["selection", "breakage", "pressure"] {
        body[key] = truth()[key].clone();
    }
    let reply = post_json("/v1/calibrate", &body).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    let objective = reply.body["objective"].as_f64().unwrap();
    assert!(objective < ROUND_OFF_OBJECTIVE, "the survey's feed is the one predicted: objective {objective:e}");
    // Without it, the cycle's own feed is predicted, and misses the product.
    body["surveys"][0].as_object_mut().unwrap().remove("feed");
    let reply = post_json("/v1/calibrate", &body).await;
    assert_eq!(reply.status.as_u16(), 200, "{}", reply.short());
    let objective = reply.body["objective"].as_f64().unwrap();
    assert!(objective > 1e6 * ROUND_OFF_OBJECTIVE, "objective {objective:e}");
}
