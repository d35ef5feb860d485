//! `POST /v1/sweep` and `crusher-cycle sweep`: every point is its own `/v1/cycle` answer, byte
//! for byte; the stream has a line per point and a final line; shards cover every point once
//! and merge into the unsharded answer; best and Pareto agree with brute force.

use crate::common;

use std::collections::BTreeSet;
use std::process::Command;

use crate::common::{assert_problem, send_with, Reply};
use axum::body::Body;
use axum::http::{header, Request};
use crusher_cycle::config::Limits;
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::{json, Value};

const BIN: &str = env!("CARGO_BIN_EXE_crusher-cycle");

/// A point of the answer with its result and problem kept as the exact bytes sent.
#[derive(Deserialize)]
struct RawPoint {
    index: usize,
    values: Value,
    status: u16,
    result: Option<Box<RawValue>>,
    problem: Option<Box<RawValue>>,
}

#[derive(Deserialize)]
struct RawAnswer {
    count: usize,
    failed: usize,
    points: Vec<RawPoint>,
}

fn loaded() -> Value {
    serde_json::from_str(crusher_cycle::api::routes::LOADED_EXAMPLE).unwrap()
}

const OMEGA: &str = "/trajectory/gyration/omega";
const ECCENTRIC: &str = "/trajectory/gyration/eccentric_angle";

/// ω × eccentric angle over the loaded example; ω = "fast" is not a number (422 in place).
fn study() -> Value {
    json!({
        "base": loaded(),
        "axes": [
            {"path": OMEGA, "values": [24.0, 30.0, "fast"]},
            {"path": ECCENTRIC, "range": {"start": 0.002, "end": 0.003, "count": 2}}
        ],
        "objective": {
            "minimize": "/summary/force_peak_abs",
            "maximize": "/energy/specific_energy",
            "subject_to": [{"pointer": "/summary/force_within_rating", "equals": true}]
        }
    })
}

fn sweep_request(body: &Value, accept: Option<&str>) -> Request<Body> {
    let mut request = Request::post("/v1/sweep").header(header::CONTENT_TYPE, "application/json");
    if let Some(accept) = accept {
        request = request.header(header::ACCEPT, accept);
    }
    request.body(Body::from(serde_json::to_vec(body).unwrap())).unwrap()
}

async fn post_sweep(limits: Limits, body: &Value, accept: Option<&str>) -> Reply {
    send_with(limits, sweep_request(body, accept)).await
}

/// The point's request built by hand (not through the sweep's pointer code): the base with the
/// default output of a sweep and the two gyration values.
fn point_request(omega: &Value, eccentric: &Value) -> Value {
    let mut request = loaded();
    request["output"] = json!({"fields": ["summary", "energy", "size_reduction"]});
    request["trajectory"]["gyration"]["omega"] = omega.clone();
    request["trajectory"]["gyration"]["eccentric_angle"] = eccentric.clone();
    request
}

#[tokio::test]
async fn every_point_is_its_own_cycle_answer_byte_for_byte_and_a_failure_stops_nothing() {
    let reply = post_sweep(Limits::default(), &study(), None).await;
    assert_eq!(reply.status, 200, "{}", reply.short());
    let answer: RawAnswer = serde_json::from_slice(&reply.raw).unwrap();
    assert_eq!((answer.count, answer.points.len(), answer.failed), (6, 6, 2));
    let omegas = [json!(24.0), json!(30.0), json!("fast")];
    let eccentrics = [json!(0.002), json!(0.003)];
    for (i, point) in answer.points.iter().enumerate() {
        // Row-major, the last axis fastest.
        let (omega, eccentric) = (&omegas[i / 2], &eccentrics[i % 2]);
        assert_eq!(point.index, i);
        assert_eq!(point.values, json!({OMEGA: omega, ECCENTRIC: eccentric}));
        let single = common::post_json("/v1/cycle", &point_request(omega, eccentric)).await;
        assert_eq!(point.status, single.status.as_u16(), "point {i}");
        let body = point.result.as_ref().or(point.problem.as_ref()).unwrap();
        assert!(point.result.is_none() || point.problem.is_none());
        assert_eq!(body.get().as_bytes(), &single.raw[..], "point {i} differs from its /v1/cycle answer");
    }
    let bad = &answer.points[4];
    assert_eq!(bad.status, 422);
    let problem: Value = serde_json::from_str(bad.problem.as_ref().unwrap().get()).unwrap();
    assert_eq!(problem["field"], "trajectory.gyration.omega");
}

/// Brute force over the answer: the feasible points, the lowest first goal, the non-dominated set.
#[tokio::test]
async fn best_and_pareto_agree_with_brute_force() {
    let reply = post_sweep(Limits::default(), &study(), None).await;
    assert_eq!(reply.status, 200, "{}", reply.short());
    let points = reply.body["points"].as_array().unwrap();
    let goals: Vec<(usize, f64, f64)> = points
        .iter()
        .filter(|p| p["status"] == 200 && p["result"]["summary"]["force_within_rating"] == true)
        .map(|p| {
            let r = &p["result"];
            let index = p["index"].as_u64().unwrap() as usize;
            (index, r["summary"]["force_peak_abs"].as_f64().unwrap(), r["energy"]["specific_energy"].as_f64().unwrap())
        })
        .collect();
    assert!(goals.len() >= 2, "the study has feasible points");
    let best = goals.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(reply.body["best"]["index"], best.0);
    assert_eq!(reply.body["best"]["values"], points[best.0]["values"]);
    let dominated = |a: &(usize, f64, f64)| goals.iter().any(|b| b.1 <= a.1 && b.2 >= a.2 && (b.1 < a.1 || b.2 > a.2));
    let front: Vec<usize> = goals.iter().filter(|a| !dominated(a)).map(|a| a.0).collect();
    assert_eq!(reply.body["pareto"], json!(front));
}

#[tokio::test]
async fn ndjson_streams_one_line_per_point_then_the_final_line() {
    let json = post_sweep(Limits::default(), &study(), None).await;
    let answer: RawAnswer = serde_json::from_slice(&json.raw).unwrap();
    let reply = post_sweep(Limits::default(), &study(), Some("application/x-ndjson")).await;
    assert_eq!(reply.status, 200);
    assert_eq!(reply.headers[header::CONTENT_TYPE], "application/x-ndjson");
    let text = String::from_utf8(reply.raw).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 6 + 1, "{text}");
    let mut seen = BTreeSet::new();
    for line in &lines[..6] {
        let point: RawPoint = serde_json::from_str(line).unwrap();
        let same = &answer.points[point.index];
        assert!(seen.insert(point.index));
        assert_eq!(point.status, same.status);
        let body = |p: &RawPoint| p.result.as_ref().or(p.problem.as_ref()).unwrap().get().to_string();
        assert_eq!(body(&point), body(same), "streamed point {} equals the JSON answer's", point.index);
    }
    assert_eq!(seen.len(), 6);
    let end: Value = serde_json::from_str(lines[6]).unwrap();
    assert_eq!(end["done"], true);
    assert_eq!((end["count"].clone(), end["failed"].clone()), (json!(6), json!(2)));
    assert!(end["elapsed_s"].as_f64().is_some_and(|s| s > 0.0));
    assert_eq!(end["best"], json.body["best"]);
    assert_eq!(end["pareto"], json.body["pareto"]);
}

#[tokio::test]
async fn a_sweep_past_its_timeout_is_cut_short() {
    let limits = Limits { sweep_timeout_ms: 1, sweep_threads: 1, ..Limits::default() };
    let mut long = study();
    long["axes"][1]["range"]["count"] = json!(40);
    let reply = post_sweep(limits.clone(), &long, None).await;
    assert_problem(&reply, 504, None);
    let reply = post_sweep(limits, &long, Some("application/x-ndjson")).await;
    let text = String::from_utf8(reply.raw).unwrap();
    let last: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(last["done"], false, "{text}");
    assert_eq!(last["problem"]["status"], 504);
    assert!(last["count"].as_u64().unwrap() < 120);
    assert_eq!(text.lines().count() as u64, last["count"].as_u64().unwrap() + 1);
}

#[tokio::test]
async fn bad_sweeps_are_problems_naming_the_field_and_the_limit() {
    let mut missing_parent = study();
    missing_parent["axes"][1]["path"] = json!("/crushing/liner/feed_level");
    let reply = post_sweep(Limits::default(), &missing_parent, None).await;
    assert_problem(&reply, 422, Some("axes[1].path"));

    let mut not_a_pointer = study();
    not_a_pointer["axes"][0]["path"] = json!("trajectory.gyration.omega");
    assert_problem(&post_sweep(Limits::default(), &not_a_pointer, None).await, 422, Some("axes[0].path"));

    let mut both = study();
    both["axes"][0]["range"] = json!({"start": 1.0, "end": 2.0, "count": 2});
    assert_problem(&post_sweep(Limits::default(), &both, None).await, 422, Some("axes[0].values"));

    let limits = Limits { max_sweep_points: 5, ..Limits::default() };
    let reply = post_sweep(limits, &study(), None).await;
    assert_problem(&reply, 422, Some("axes"));
    assert!(reply.body["detail"].as_str().unwrap().contains("limit of 5 points"), "{}", reply.short());

    let limits = Limits { max_sweep_samples: 1000, ..Limits::default() };
    let reply = post_sweep(limits, &study(), None).await;
    assert_problem(&reply, 422, Some("axes"));
    assert!(reply.body["detail"].as_str().unwrap().contains("1000 time samples"), "{}", reply.short());

    // Series at every point are estimated before computing against --max-response-bytes.
    let mut series = study();
    series["base"]["output"] = json!({"fields": ["t", "legs"]});
    let reply = post_sweep(Limits { max_response_bytes: 1_000_000, ..Limits::default() }, &series, None).await;
    assert_problem(&reply, 422, Some("base.output"));
    assert!(reply.body["detail"].as_str().unwrap().contains("1000000 bytes"), "{}", reply.short());

    let mut zip = study();
    zip["combine"] = json!("zip");
    assert_problem(&post_sweep(Limits::default(), &zip, None).await, 422, Some("axes[1].values"));

    let mut three = study();
    three["objective"]["minimize"] = json!(["/summary/force_peak_abs", "/summary/power_peak"]);
    assert_problem(&post_sweep(Limits::default(), &three, None).await, 422, Some("objective.minimize"));

    let mut typo = study();
    typo["axis"] = json!([]);
    assert_problem(&post_sweep(Limits::default(), &typo, None).await, 422, None);
}

/// `zip` takes the i-th values of every axis together, in order.
#[tokio::test]
async fn zip_takes_the_ith_values_together() {
    let mut zip = study();
    zip["combine"] = json!("zip");
    zip["axes"][0]["values"] = json!([24.0, 30.0]);
    zip.as_object_mut().unwrap().remove("objective");
    let reply = post_sweep(Limits::default(), &zip, None).await;
    assert_eq!(reply.status, 200, "{}", reply.short());
    let values: Vec<Value> = reply.body["points"].as_array().unwrap().iter().map(|p| p["values"].clone()).collect();
    assert_eq!(values, vec![json!({OMEGA: 24.0, ECCENTRIC: 0.002}), json!({OMEGA: 30.0, ECCENTRIC: 0.003})]);
    assert!(reply.body.get("best").is_none() && reply.body.get("pareto").is_none());
}

/// An axis may replace the parent of a later one: where that happens the point is a 422
/// naming the later axis' path, in place; the other points are computed.
#[tokio::test]
async fn a_parent_replaced_at_one_point_is_that_points_problem() {
    let body = json!({
        "base": loaded(),
        "axes": [
            {"path": "/trajectory/gyration", "values": [loaded()["trajectory"]["gyration"].clone(), 5]},
            {"path": OMEGA, "values": [30.0]}
        ]
    });
    let reply = post_sweep(Limits::default(), &body, None).await;
    assert_eq!(reply.status, 200, "{}", reply.short());
    let points = reply.body["points"].as_array().unwrap();
    assert_eq!((points[0]["status"].clone(), points[1]["status"].clone()), (json!(200), json!(422)));
    assert_eq!(points[1]["problem"]["field"], "axes[1].path");
    assert_eq!(reply.body["failed"], 1);
}

#[tokio::test]
async fn a_sweep_takes_permits_and_is_refused_when_none_is_free() {
    let reply = post_sweep(Limits { max_concurrent: 0, ..Limits::default() }, &study(), None).await;
    assert_problem(&reply, 503, None);
    assert!(reply.headers.contains_key(header::RETRY_AFTER));
}

#[tokio::test]
async fn shards_cover_every_point_once_and_merge_into_the_unsharded_answer() {
    let dir = std::env::temp_dir().join(format!("crusher-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("sweep.json");
    std::fs::write(&input, serde_json::to_vec(&study()).unwrap()).unwrap();
    let mut files = Vec::new();
    let mut covered = Vec::new();
    for i in 0..4 {
        let out = Command::new(BIN)
            .args(["sweep", "--input", input.to_str().unwrap(), "--shard", &format!("{i}/4"), "--sweep-threads", "2"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let (end, points) = lines.split_last().unwrap();
        assert_eq!(end["done"], true);
        assert_eq!(end["count"], points.len());
        assert_eq!((end["shard"]["index"].clone(), end["shard"]["of"].clone()), (json!(i), json!(4)));
        for p in points {
            let index = p["index"].as_u64().unwrap() as usize;
            assert_eq!(index % 4, i, "shard {i} holds only its points");
            covered.push(index);
        }
        let file = dir.join(format!("shard-{i}.ndjson"));
        std::fs::write(&file, text).unwrap();
        files.push(file);
    }
    covered.sort();
    assert_eq!(covered, (0..6).collect::<Vec<_>>(), "every index exactly once");
    let merged = Command::new(BIN).arg("sweep").arg("--merge").args(&files).output().unwrap();
    assert!(merged.status.success(), "{}", String::from_utf8_lossy(&merged.stderr));
    let http = post_sweep(Limits::default(), &study(), None).await;
    assert_eq!(String::from_utf8(merged.stdout).unwrap().trim_end(), String::from_utf8(http.raw).unwrap());
    // A missing shard is an error naming the missing point.
    let partial = Command::new(BIN).arg("sweep").arg("--merge").args(&files[..3]).output().unwrap();
    assert_eq!(partial.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&partial.stderr).contains("point 3 is missing"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The stream is not gzipped even when the client accepts it (gzip would hold lines back).
#[tokio::test]
async fn the_stream_is_not_compressed() {
    let mut request = sweep_request(&study(), Some("application/x-ndjson"));
    request.headers_mut().insert(header::ACCEPT_ENCODING, "gzip".parse().unwrap());
    let reply = send_with(Limits::default(), request).await;
    assert_eq!(reply.status, 200);
    assert!(reply.headers.get(header::CONTENT_ENCODING).is_none());
    assert_eq!(String::from_utf8(reply.raw).unwrap().lines().count(), 6 + 1);
}
