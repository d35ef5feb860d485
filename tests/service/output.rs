//! `output` shaping: decimated series and selected fields, with exact summaries.

use crate::common::*;
use serde_json::json;

#[tokio::test]
async fn decimation_keeps_columns_aligned_and_the_summary_exact() {
    let full = post_json("/v1/cycle", &paper_example()).await;
    assert_eq!(full.status, 200);
    let mut request = paper_example();
    request["output"] = json!({"every": 10});
    let thin = post_json("/v1/cycle", &request).await;
    assert_eq!(thin.status, 200, "{}", thin.short());

    let t_full = column(&full.body["t"]);
    let t = column(&thin.body["t"]);
    assert_eq!(t.len(), (t_full.len() - 1) / 10 + 1);
    assert_eq!(t, t_full.iter().copied().step_by(10).collect::<Vec<_>>());
    for leg in 0..6 {
        for q in ["length", "velocity", "acceleration", "force", "power"] {
            let kept = column(&thin.body["legs"][leg][q]);
            let all = column(&full.body["legs"][leg][q]);
            assert_eq!(kept, all.iter().copied().step_by(10).collect::<Vec<_>>(), "legs[{leg}].{q}");
        }
    }
    assert_eq!(column(&thin.body["pose"]["gamma"]).len(), t.len());
    assert_eq!(column(&thin.body["power"]).len(), t.len());
    // Summaries and energies come from every sample, not from the returned ones.
    assert_eq!(thin.body["summary"], full.body["summary"]);
    assert_eq!(thin.body["energy"], full.body["energy"]);
}

#[tokio::test]
async fn field_selection_returns_only_what_is_asked() {
    let full = post_json("/v1/dynamics", &paper_example()).await;
    let mut request = paper_example();
    request["output"] = json!({"fields": ["summary", "energy"]});
    let reply = post_json("/v1/dynamics", &request).await;
    assert_eq!(reply.status, 200);
    let keys: Vec<&String> = reply.body.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["energy", "summary"]);
    assert_eq!(reply.body["summary"], full.body["summary"]);
    assert!(
        reply.raw.len() * 50 < full.raw.len(),
        "summary-only is small: {} vs {} bytes",
        reply.raw.len(),
        full.raw.len()
    );
}

#[tokio::test]
async fn bad_output_options_name_the_field() {
    let mut request = paper_example();
    request["output"] = json!({"fields": ["summary", "forces"]});
    let reply = post_json("/v1/kinematics", &request).await;
    assert_problem(&reply, 422, Some("output.fields[1]"));
    assert!(reply.body["reason"].as_str().unwrap().contains("summary"), "lists the valid names");

    request["output"] = json!({"every": 0});
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("output.every"));
    request["output"] = json!({"every": -2});
    assert_problem(&post_json("/v1/kinematics", &request).await, 422, Some("output.every"));
}

#[tokio::test]
async fn an_empty_field_list_is_refused_and_selected_fields_are_optional_in_the_schema() {
    let mut request = paper_example();
    request["output"] = json!({"fields": []});
    assert_problem(&post_json("/v1/cycle", &request).await, 422, Some("output.fields"));
    // A shaped response leaves fields out, so the response schemas require none of them.
    let doc: serde_json::Value = serde_json::from_str(&crusher_cycle::api::openapi::openapi_json()).unwrap();
    let schemas = &doc["components"]["schemas"];
    for name in ["KinematicsResponse", "DynamicsResponse", "CycleResponse"] {
        // The schema itself, or the parts of its `allOf` (a `$ref` resolved).
        let schema = &schemas[name];
        let resolve = |part: &serde_json::Value| match part["$ref"].as_str() {
            Some(r) => schemas[r.trim_start_matches("#/components/schemas/")].clone(),
            None => part.clone(),
        };
        let parts: Vec<serde_json::Value> = schema["allOf"]
            .as_array()
            .map_or_else(|| vec![schema.clone()], |parts| parts.iter().map(resolve).collect());
        assert!(parts.iter().any(|p| p["properties"].get("t").is_some()), "{name} lists its fields");
        for part in parts {
            assert!(part["required"].as_array().is_none_or(|r| r.is_empty()), "{name}");
        }
    }
}

/// The engine's typed field names are the answers' own: with every field asked, the top-level
/// keys of each analysis are exactly its `Analysis::fields()` (the loaded example has them all).
#[tokio::test]
async fn every_answer_has_exactly_its_typed_fields() {
    use crusher_cycle::engine::Analysis;
    let loaded: serde_json::Value = serde_json::from_str(crusher_cycle::api::routes::LOADED_EXAMPLE).unwrap();
    for (route, analysis) in
        [("/v1/kinematics", Analysis::Kinematics), ("/v1/dynamics", Analysis::Dynamics), ("/v1/cycle", Analysis::Cycle)]
    {
        let reply = post_json(route, &loaded).await;
        assert_eq!(reply.status, 200, "{route}: {}", reply.short());
        let mut keys: Vec<&str> = reply.body.as_object().unwrap().keys().map(String::as_str).collect();
        let mut want: Vec<&str> = analysis.fields().iter().map(|f| f.name()).collect();
        keys.sort_unstable();
        want.sort_unstable();
        assert_eq!(keys, want, "{route}");
    }
}

/// A request-level warning (`unknown_field`) comes back at the top of the answer whatever
/// `output.fields` asks, and only there (not in the summary's warnings).
#[tokio::test]
async fn unknown_fields_are_reported_at_the_top_whatever_the_fields() {
    let mut request = paper_example();
    request["colour"] = json!("red");
    for (route, fields) in
        [("/v1/kinematics", json!(["t"])), ("/v1/dynamics", json!(["summary"])), ("/v1/cycle", json!(null))]
    {
        request["output"] = json!({"fields": fields});
        if fields.is_null() {
            request.as_object_mut().unwrap().remove("output");
        }
        let reply = post_json(route, &request).await;
        assert_eq!(reply.status, 200, "{route}: {}", reply.short());
        let warnings = reply.body["warnings"].as_array().unwrap_or_else(|| panic!("{route}: {}", reply.short()));
        assert_eq!(warnings.len(), 1, "{route}");
        assert_eq!(warnings[0]["code"], "unknown_field");
        assert!(warnings[0]["message"].as_str().unwrap().contains("colour"), "{route}: {}", warnings[0]);
        let summary_warnings = reply.body["summary"]["warnings"].as_array().into_iter().flatten();
        let summary_warnings =
            summary_warnings.chain(reply.body["summary"]["kinematics"]["warnings"].as_array().into_iter().flatten());
        assert!(summary_warnings.clone().all(|w| w["code"] != "unknown_field"), "{route}");
    }
    // Without an unknown field there is no `warnings` at all.
    let reply = post_json("/v1/cycle", &paper_example()).await;
    assert!(reply.body.get("warnings").is_none());
}

/// Each route's OpenAPI document names the fields its answer has (followed from the route's
/// request body to its `output.fields` enum): the route returns each of them alone, and refuses
/// with a 422 a field only another route has.
#[tokio::test]
async fn each_route_documents_exactly_the_fields_it_returns() {
    let doc: serde_json::Value = serde_json::from_str(&crusher_cycle::api::openapi::openapi_json()).unwrap();
    let resolve = |reference: &serde_json::Value| {
        let name = reference.as_str().unwrap().rsplit('/').next().unwrap().to_string();
        doc["components"]["schemas"][&name].clone()
    };
    let enum_of = |route: &str| -> Vec<String> {
        let pointer =
            format!("/paths/{}/post/requestBody/content/application~1json/schema/$ref", route.replace('/', "~1"));
        let request = resolve(doc.pointer(&pointer).unwrap_or_else(|| panic!("{route} has a request schema")));
        let output =
            request["properties"]["output"]["oneOf"].as_array().unwrap().iter().find_map(|c| c.get("$ref")).cloned();
        let output = resolve(&output.unwrap());
        let names =
            output["properties"]["fields"]["items"]["enum"].as_array().unwrap_or_else(|| panic!("{route}: {output}"));
        names.iter().map(|n| n.as_str().unwrap().to_string()).collect()
    };
    let every: Vec<String> = enum_of("/v1/cycle");
    let loaded: serde_json::Value = serde_json::from_str(crusher_cycle::api::routes::LOADED_EXAMPLE).unwrap();
    for route in ["/v1/kinematics", "/v1/dynamics", "/v1/cycle"] {
        let names = enum_of(route);
        assert!(!names.is_empty() && names.iter().all(|n| every.contains(n)), "{route}: {names:?}");
        for name in &every {
            let mut request = loaded.clone();
            request["output"] = json!({"fields": [name]});
            let reply = post_json(route, &request).await;
            if names.contains(name) {
                assert_eq!(reply.status, 200, "{route} {name}: {}", reply.short());
                let keys: Vec<&String> = reply.body.as_object().unwrap().keys().collect();
                assert_eq!(keys, vec![name], "{route} returns {name} alone");
            } else {
                assert_problem(&reply, 422, Some("output.fields[0]"));
            }
        }
    }
}
