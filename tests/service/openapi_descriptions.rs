//! OpenAPI 3.1 requires a `description` on every Response Object; generators
//! (openapi-python-client) refuse a document without them. Checked on the committed document and
//! on the one the server serves.

use crate::common::*;
use serde_json::Value;

/// Every response object of `doc` (paths' operations and `components.responses`) lacking a
/// non-empty description, as "METHOD PATH STATUS".
fn undescribed(doc: &Value) -> Vec<String> {
    let described =
        |r: &Value| r.get("$ref").is_some() || r["description"].as_str().is_some_and(|d| !d.trim().is_empty());
    let mut missing = Vec::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().expect("path item") {
            let Some(responses) = op.get("responses").and_then(Value::as_object) else { continue };
            assert!(!responses.is_empty(), "{method} {path} has no responses");
            for (status, response) in responses {
                if !described(response) {
                    missing.push(format!("{} {path} {status}", method.to_uppercase()));
                }
            }
        }
    }
    if let Some(shared) = doc["components"]["responses"].as_object() {
        for (name, response) in shared {
            if !described(response) {
                missing.push(format!("components.responses.{name}"));
            }
        }
    }
    missing
}

#[test]
fn every_response_in_the_committed_document_has_a_description() {
    let doc: Value = serde_json::from_str(include_str!("../../openapi/openapi.json")).expect("openapi.json parses");
    let operations: usize = doc["paths"].as_object().unwrap().values().map(|i| i.as_object().unwrap().len()).sum();
    assert!(operations >= 10, "{operations} operations");
    assert_eq!(undescribed(&doc), Vec::<String>::new());
}

#[tokio::test]
async fn every_response_in_the_served_document_has_a_description() {
    let served = get("/openapi.json").await;
    assert_eq!(served.status, 200);
    assert_eq!(undescribed(&served.body), Vec::<String>::new());
}

#[test]
fn the_check_finds_a_response_without_description() {
    let doc = serde_json::json!({
        "paths": {"/x": {"get": {"responses": {"200": {"content": {}}, "404": {"description": "none"}}}}},
        "components": {"responses": {"Shared": {"description": ""}}}
    });
    assert_eq!(undescribed(&doc), vec!["GET /x 200".to_string(), "components.responses.Shared".to_string()]);
}
