//! HTTP contract of the service through `oneshot`: every endpoint and every error class.

use crate::common::*;
use axum::body::Body;
use axum::http::{header, Request};
use serde_json::{json, Value};

#[tokio::test]
async fn health_and_readiness() {
    let live = get("/healthz").await;
    assert_eq!(live.status, 200);
    assert_eq!(live.body["status"], "ok");
    let ready = get("/readyz").await;
    assert_eq!(ready.status, 200);
    assert_eq!(ready.body["status"], "ready");
}

#[tokio::test]
async fn openapi_document_and_swagger_ui_are_served() {
    let doc = get("/openapi.json").await;
    assert_eq!(doc.status, 200);
    assert_eq!(doc.body, serde_json::from_str::<Value>(&crusher_cycle::api::openapi::openapi_json()).unwrap());
    assert!(doc.body["paths"]["/v1/kinematics"]["post"].is_object());
    let ui = get("/docs/").await;
    assert_eq!(ui.status, 200);
    let html = String::from_utf8_lossy(&ui.raw);
    assert!(html.contains("swagger"), "Swagger UI page");
    // Assets are vendored: served by us, not a CDN.
    assert!(!html.contains("unpkg.com") && !html.contains("cdn."));
    let asset = get("/docs/swagger-ui.css").await;
    assert_eq!(asset.status, 200);
}

#[tokio::test]
async fn paper_example_is_served_and_is_a_valid_request() {
    let reply = get("/v1/examples/paper").await;
    assert_eq!(reply.status, 200);
    assert_eq!(reply.body, paper_example());
    let shared: Value = serde_json::from_str(include_str!("../../data/paper_example.json")).unwrap();
    assert_eq!(reply.body["design"], shared["design"]);
}

#[tokio::test]
async fn kinematics_of_the_paper_example() {
    let reply = post_json("/v1/kinematics", &paper_example()).await;
    assert_eq!(reply.status, 200, "{}", reply.short());
    let b = &reply.body;
    let n = b["t"].as_array().unwrap().len();
    assert_eq!(n, 2001);
    for coord in ["x", "y", "z", "alpha", "beta", "gamma"] {
        assert_eq!(column(&b["pose"][coord]).len(), n, "pose.{coord}");
    }
    assert_eq!(b["legs"].as_array().unwrap().len(), 6);
    for leg in b["legs"].as_array().unwrap() {
        for q in ["length", "velocity", "acceleration"] {
            assert_eq!(column(&leg[q]).len(), n);
        }
    }
    assert_eq!(column(&b["jacobian_condition"]).len(), n);
    for key in ["length_min", "length_max", "velocity_max_abs", "stroke_used", "stroke_margin"] {
        assert_eq!(column(&b["summary"][key]).len(), 6, "summary.{key}");
    }
    // 20 s of a 4.237 s period (MODEL.md §2): the one warning is `partial_period`.
    let warnings = b["summary"]["warnings"].as_array().unwrap();
    assert_eq!(warnings.iter().map(|w| w["code"].clone()).collect::<Vec<_>>(), vec![json!("partial_period")]);
    // Summary extremes are those of the columns.
    let lengths = column(&b["legs"][2]["length"]);
    let max = lengths.iter().cloned().fold(f64::MIN, f64::max);
    assert_eq!(b["summary"]["length_max"][2].as_f64().unwrap(), max);
}

#[tokio::test]
async fn stroke_exceeded_is_a_warning_with_leg_and_time() {
    let mut req = paper_example();
    req["design"]["actuator"]["stroke"] = json!([0.45, 0.53]);
    let reply = post_json("/v1/kinematics", &req).await;
    assert_eq!(reply.status, 200);
    let warnings = reply.body["summary"]["warnings"].as_array().unwrap();
    let above: Vec<&Value> = warnings.iter().filter(|w| w["code"] == "stroke_above_max").collect();
    assert!(!above.is_empty());
    for w in above {
        assert!(w["leg"].as_u64().is_some_and(|l| (1..=6).contains(&l)));
        assert!(w["first_time"].as_f64().is_some() && w["count"].as_u64().unwrap() > 0);
        assert!(w["message"].as_str().unwrap().contains("t = "));
    }
    assert_eq!(reply.body["summary"]["feasible"], false);
}

#[tokio::test]
async fn near_singular_bound_is_configurable() {
    let mut req = paper_example();
    req["max_jacobian_condition"] = json!(1.5);
    let reply = post_json("/v1/kinematics", &req).await;
    assert_eq!(reply.status, 200);
    let w = &reply.body["summary"]["warnings"][0];
    assert_eq!(w["code"], "near_singular");
    assert_eq!(w["count"].as_u64().unwrap(), 2001);
}

#[tokio::test]
async fn unknown_fields_are_reported_not_silently_dropped() {
    let mut req = paper_example();
    req["design"]["mantle"]["masss"] = json!(10.0);
    let reply = post_json("/v1/kinematics", &req).await;
    assert_eq!(reply.status, 200);
    let warnings = reply.body["warnings"].as_array().unwrap();
    let w = warnings.iter().find(|w| w["code"] == "unknown_field").expect("an unknown_field warning");
    assert_eq!(w["code"], "unknown_field");
    assert!(w["message"].as_str().unwrap().contains("design.mantle.masss"));
}

#[tokio::test]
async fn malformed_json_is_400() {
    let reply = post_raw("/v1/kinematics", b"{\"design\": [".to_vec()).await;
    assert_problem(&reply, 400, None);
    let trailing = post_raw("/v1/kinematics", b"{} {}".to_vec()).await;
    assert!(trailing.status == 400 || trailing.status == 422);
}

/// A change made to a valid request.
type Mutation = Box<dyn Fn(&mut Value)>;

/// Each case: a mutation of the paper example, the status and the field the problem must name.
#[tokio::test]
async fn invalid_requests_name_the_field() {
    let cases: Vec<(&str, Mutation, &str)> = vec![
        ("wrong array length", Box::new(|r| r["design"]["base_joints"] = json!([[0, 0, 0]])), "design.base_joints"),
        (
            "wrong inner length",
            Box::new(|r| r["design"]["platform_joints"][2] = json!([0, 0])),
            "design.platform_joints[2]",
        ),
        ("wrong type", Box::new(|r| r["design"]["mantle"]["mass"] = json!("heavy")), "design.mantle.mass"),
        (
            "missing field",
            Box::new(|r| {
                r["design"]["mantle"].as_object_mut().unwrap().remove("mass");
            }),
            "design.mantle",
        ),
        ("zero mass", Box::new(|r| r["design"]["mantle"]["mass"] = json!(0.0)), "design.mantle.mass"),
        (
            "negative leg mass",
            Box::new(|r| r["design"]["actuator"]["piston_mass"] = json!(-1.0)),
            "design.actuator.piston_mass",
        ),
        (
            "non-SPD inertia",
            Box::new(|r| r["design"]["mantle"]["inertia"][0][0] = json!(-3.0)),
            "design.mantle.inertia",
        ),
        (
            "stroke reversed",
            Box::new(|r| r["design"]["actuator"]["stroke"] = json!([0.6, 0.45])),
            "design.actuator.stroke",
        ),
        ("zero step", Box::new(|r| r["time"]["step"] = json!(0.0)), "time.step"),
        ("negative step", Box::new(|r| r["time"]["step"] = json!(-0.01)), "time.step"),
        ("end before start", Box::new(|r| r["time"]["end"] = json!(-1.0)), "time.end"),
        ("too many samples", Box::new(|r| r["time"]["step"] = json!(1e-6)), "time.step"),
        (
            "negative omega",
            Box::new(|r| r["trajectory"]["harmonic"]["omega"] = json!(-1.0)),
            "trajectory.harmonic.omega",
        ),
        ("no trajectory", Box::new(|r| r["trajectory"] = json!({})), "trajectory"),
        (
            "bad harmonic row",
            Box::new(|r| r["trajectory"]["harmonic"]["cos"] = json!([[0, 0, 0]])),
            "trajectory.harmonic.cos[0]",
        ),
        (
            "coincident joints",
            Box::new(|r| r["design"]["base_joints"][1] = r["design"]["base_joints"][0].clone()),
            "design.base_joints[1]",
        ),
        ("bad condition bound", Box::new(|r| r["max_jacobian_condition"] = json!(0)), "max_jacobian_condition"),
        ("overflowing number", Box::new(|_| {}), "time.end"),
    ];
    for (name, mutate, field) in cases {
        let mut req = paper_example();
        mutate(&mut req);
        let mut body = serde_json::to_string(&req).unwrap();
        if name == "overflowing number" {
            body = body.replace("\"end\":20", "\"end\":1e999");
        }
        let reply = post_raw("/v1/kinematics", body.into_bytes()).await;
        assert_eq!(reply.status, 422, "{name}: {}", reply.short());
        assert_problem(&reply, 422, Some(field));
        assert!(reply.body["reason"].is_string(), "{name}");
    }
}

#[tokio::test]
async fn a_pose_with_a_zero_length_leg_is_422() {
    let mut req = paper_example();
    // Put the first top joint exactly on its base joint at t = 0 (mean pose, no motion).
    req["design"]["home"] = json!([0, 0, 0]);
    req["trajectory"]["harmonic"] = json!({"omega": 0.0, "mean": [0, 0, 0, 0, 0, 0]});
    req["design"]["platform_joints"][0] = req["design"]["base_joints"][0].clone();
    let reply = post_json("/v1/kinematics", &req).await;
    assert_problem(&reply, 422, None);
    assert!(reply.body["detail"].as_str().unwrap().contains("leg 1"));
}

#[tokio::test]
async fn unknown_route_and_wrong_method_are_problems() {
    assert_problem(&get("/v1/nothing").await, 404, None);
    let reply = send(Request::get("/v1/kinematics").body(Body::empty()).unwrap()).await;
    assert_problem(&reply, 405, None);
    let reply = send(Request::delete("/healthz").body(Body::empty()).unwrap()).await;
    assert_problem(&reply, 405, None);
}

#[tokio::test]
async fn curl_default_content_type_is_accepted_and_csv_is_refused() {
    let body = serde_json::to_vec(&paper_example()).unwrap();
    let form = send(
        Request::post("/v1/kinematics")
            .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
            .body(Body::from(body.clone()))
            .unwrap(),
    )
    .await;
    assert_eq!(form.status, 200);
    let csv =
        send(Request::post("/v1/kinematics").header(header::CONTENT_TYPE, "text/csv").body(Body::from(body)).unwrap())
            .await;
    assert_problem(&csv, 415, None);
}

#[tokio::test]
async fn oversized_body_is_413() {
    let limits = crusher_cycle::config::Limits { max_body_bytes: 200, ..Default::default() };
    let body = serde_json::to_vec(&paper_example()).unwrap();
    let reply = send_with(limits, Request::post("/v1/kinematics").body(Body::from(body)).unwrap()).await;
    assert_problem(&reply, 413, None);
}
