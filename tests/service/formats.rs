//! Issue #35: CSV and Arrow answers of `/v1/kinematics`, `/v1/dynamics`, `/v1/cycle` carry the
//! JSON answer's series bit for bit, under the flattened JSON names; `Accept` chooses, 406 when
//! it names none of the three or when the answer has no series; `output` shapes every format;
//! the size limit knows each format's bytes per number.

use std::collections::BTreeMap;

use crate::common::{assert_problem, paper_example, send, send_with, Reply};
use arrow_array::{Array, BooleanArray, Float64Array};
use arrow_ipc::reader::StreamReader;
use axum::body::Body;
use axum::http::{header, Request};
use crusher_cycle::api::routes::LOADED_EXAMPLE;
use crusher_cycle::config::Limits;
use serde_json::{json, Value};

const ARROW: &str = "application/vnd.apache.arrow.stream";

/// A column's values: numbers (as f64 bits, so equality is bit for bit) or booleans.
#[derive(Debug, Clone, PartialEq)]
enum Values {
    Bits(Vec<u64>),
    Bools(Vec<bool>),
}

/// The series of a JSON answer flattened as issue #35 names them, read from the JSON itself.
fn json_columns(answer: &Value) -> BTreeMap<String, Values> {
    let mut columns = BTreeMap::new();
    let numbers =
        |v: &Value| Values::Bits(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap().to_bits()).collect());
    for (key, value) in answer.as_object().unwrap() {
        match (key.as_str(), value) {
            ("pose", Value::Object(m)) => {
                for (name, v) in m {
                    columns.insert(name.clone(), numbers(v));
                }
            }
            ("crushing_wrench", Value::Object(m)) => {
                for (name, v) in m {
                    columns.insert(format!("crushing_wrench_{name}"), numbers(v));
                }
            }
            ("legs", Value::Array(legs)) => {
                for (i, leg) in legs.iter().enumerate() {
                    for (name, v) in leg.as_object().unwrap() {
                        columns.insert(format!("leg{}_{name}", i + 1), numbers(v));
                    }
                }
            }
            ("force_valid", Value::Array(v)) => {
                columns.insert(key.clone(), Values::Bools(v.iter().map(|b| b.as_bool().unwrap()).collect()));
            }
            (_, Value::Array(_)) => {
                columns.insert(key.clone(), numbers(value));
            }
            _ => {}
        }
    }
    columns
}

/// The answer's parts that are not series.
fn json_scalars(answer: &Value) -> Value {
    let parts = ["energy", "summary", "size_reduction", "chamber"];
    Value::Object(
        answer
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, _)| parts.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    )
}

/// CSV text → (header names in order, columns); numbers parsed back to f64 bits.
fn csv_columns(raw: &[u8]) -> (Vec<String>, BTreeMap<String, Values>) {
    let text = std::str::from_utf8(raw).expect("UTF-8");
    assert!(text.ends_with("\r\n"), "RFC 4180 line ends");
    let mut lines = text.split("\r\n").filter(|l| !l.is_empty());
    let names: Vec<String> = lines.next().expect("header").split(',').map(str::to_string).collect();
    let mut cells: Vec<Vec<String>> = vec![Vec::new(); names.len()];
    for line in lines {
        let row: Vec<&str> = line.split(',').collect();
        assert_eq!(row.len(), names.len());
        for (k, cell) in row.into_iter().enumerate() {
            cells[k].push(cell.to_string());
        }
    }
    let columns = names
        .iter()
        .zip(cells)
        .map(|(name, cells)| {
            let values = if name == "force_valid" {
                Values::Bools(cells.iter().map(|c| c.parse().expect("true or false")).collect())
            } else {
                Values::Bits(cells.iter().map(|c| c.parse::<f64>().expect("a number").to_bits()).collect())
            };
            (name.clone(), values)
        })
        .collect();
    (names, columns)
}

/// Arrow IPC stream → (names in order, columns, the `crusher_cycle` metadata as JSON).
fn arrow_columns(raw: &[u8]) -> (Vec<String>, BTreeMap<String, Values>, Value) {
    let reader = StreamReader::try_new(raw, None).expect("an Arrow stream");
    let schema = reader.schema();
    let metadata = serde_json::from_str(schema.metadata().get("crusher_cycle").expect("metadata")).expect("JSON");
    let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    let batches: Vec<_> = reader.collect::<Result<_, _>>().expect("batches");
    assert_eq!(batches.len(), 1, "one record batch");
    let batch = &batches[0];
    let mut columns = BTreeMap::new();
    for (k, name) in names.iter().enumerate() {
        let column = batch.column(k);
        assert_eq!(column.null_count(), 0);
        let values = if let Some(b) = column.as_any().downcast_ref::<BooleanArray>() {
            Values::Bools((0..b.len()).map(|i| b.value(i)).collect())
        } else {
            let f = column.as_any().downcast_ref::<Float64Array>().expect("float64");
            Values::Bits(f.values().iter().map(|x| x.to_bits()).collect())
        };
        columns.insert(name.clone(), values);
    }
    (names, columns, metadata)
}

async fn post(path: &str, body: &Value, accept: Option<&str>) -> Reply {
    let mut request = Request::post(path).header(header::CONTENT_TYPE, "application/json");
    if let Some(accept) = accept {
        request = request.header(header::ACCEPT, accept);
    }
    send(request.body(Body::from(serde_json::to_vec(body).unwrap())).unwrap()).await
}

fn loaded_example() -> Value {
    serde_json::from_str(LOADED_EXAMPLE).unwrap()
}

/// The names a table starts with: t, then the pose's own names, then leg 1's.
fn assert_leading_names(names: &[String]) {
    assert_eq!(&names[..8], ["t", "x", "y", "z", "alpha", "beta", "gamma", "leg1_length"]);
}

#[tokio::test]
async fn csv_and_arrow_carry_the_json_series_bit_for_bit_on_every_route() {
    for (path, request) in [
        ("/v1/kinematics", paper_example()),
        ("/v1/dynamics", paper_example()),
        ("/v1/cycle", paper_example()),
        ("/v1/cycle", loaded_example()),
    ] {
        let json = post(path, &request, None).await;
        assert_eq!(json.status, 200, "{path}: {}", json.short());
        let expected = json_columns(&json.body);
        assert!(expected.len() >= 26, "{path}: {} columns", expected.len());

        let csv = post(path, &request, Some("text/csv")).await;
        assert_eq!(csv.status, 200, "{path}");
        assert!(csv.headers[header::CONTENT_TYPE].to_str().unwrap().starts_with("text/csv"));
        let (names, columns) = csv_columns(&csv.raw);
        assert_leading_names(&names);
        assert_eq!(columns, expected, "{path}: CSV columns");

        let arrow = post(path, &request, Some(ARROW)).await;
        assert_eq!(arrow.status, 200, "{path}");
        assert_eq!(arrow.headers[header::CONTENT_TYPE], ARROW);
        let (arrow_names, columns, metadata) = arrow_columns(&arrow.raw);
        assert_eq!(arrow_names, names, "{path}: one column order for both formats");
        assert_eq!(columns, expected, "{path}: Arrow columns");
        assert_eq!(metadata, json_scalars(&json.body), "{path}: the rest of the answer");
    }
    // The loaded cycle's own columns are there.
    let arrow = post("/v1/cycle", &loaded_example(), Some(ARROW)).await;
    let (names, _, _) = arrow_columns(&arrow.raw);
    for name in ["leg6_power_no_load", "force_valid", "power_no_load", "crushing_wrench_nz"] {
        assert!(names.iter().any(|n| n == name), "{name} in {names:?}");
    }
}

#[tokio::test]
async fn accept_chooses_the_format_and_a_foreign_one_is_a_406() {
    let request = paper_example();
    for (accept, media) in [
        ("*/*", "application/json"),
        ("application/json", "application/json"),
        ("text/csv;q=0.5, application/vnd.apache.arrow.stream", ARROW),
        ("text/html, text/*;q=0.3", "text/csv"),
        ("application/vnd.apache.arrow.stream;q=0.2, application/json;q=0.9", "application/json"),
    ] {
        let reply = post("/v1/kinematics", &request, Some(accept)).await;
        assert_eq!(reply.status, 200, "{accept}");
        assert!(reply.headers[header::CONTENT_TYPE].to_str().unwrap().starts_with(media), "{accept}");
    }
    for accept in ["text/html", "application/xml, image/*", "application/json;q=0"] {
        let reply = post("/v1/dynamics", &request, Some(accept)).await;
        assert_problem(&reply, 406, None);
        assert!(reply.body["detail"].as_str().unwrap().contains("text/csv"), "{}", reply.short());
    }
}

#[tokio::test]
async fn a_summary_only_answer_has_no_table() {
    let mut request = paper_example();
    request["output"] = json!({"fields": ["summary", "energy"]});
    for accept in ["text/csv", ARROW] {
        let reply = post("/v1/cycle", &request, Some(accept)).await;
        assert_problem(&reply, 406, None);
        assert!(reply.body["detail"].as_str().unwrap().contains("application/json"), "{}", reply.short());
    }
    assert_eq!(post("/v1/cycle", &request, None).await.status, 200);
}

#[tokio::test]
async fn output_shapes_every_format_alike() {
    let mut request = paper_example();
    request["output"] = json!({"every": 7, "fields": ["t", "power", "summary"]});
    let json = post("/v1/dynamics", &request, None).await;
    let expected = json_columns(&json.body);
    assert_eq!(expected.keys().collect::<Vec<_>>(), ["power", "t"]);
    let (names, csv) = csv_columns(&post("/v1/dynamics", &request, Some("text/csv")).await.raw);
    assert_eq!(names, ["t", "power"]);
    assert_eq!(csv, expected);
    let (_, arrow, metadata) = arrow_columns(&post("/v1/dynamics", &request, Some(ARROW)).await.raw);
    assert_eq!(arrow, expected);
    assert_eq!(metadata, json_scalars(&json.body));
}

#[tokio::test]
async fn the_size_limit_counts_each_formats_bytes() {
    // 2001 samples × 40 numbers: 2.0 MB as JSON or CSV (25 bytes a number), 0.66 MB as Arrow.
    let mut request = paper_example();
    request["time"] = json!({"start": 0.0, "end": 20.0, "step": 0.01});
    let limits = Limits { max_response_bytes: 1_500_000, ..Limits::default() };
    let ask = |accept: &'static str| {
        Request::post("/v1/dynamics")
            .header(header::CONTENT_TYPE, "application/json")
            .header(header::ACCEPT, accept)
            .body(Body::from(serde_json::to_vec(&request).unwrap()))
            .unwrap()
    };
    assert_problem(&send_with(limits.clone(), ask("application/json")).await, 422, Some("time"));
    assert_problem(&send_with(limits.clone(), ask("text/csv")).await, 422, Some("time"));
    let arrow = send_with(limits, ask(ARROW)).await;
    assert_eq!(arrow.status, 200, "{}", arrow.short());
    assert!(arrow.raw.len() < 1_500_000);
}

#[test]
fn the_cli_writes_the_same_tables() {
    let dir = std::env::temp_dir().join(format!("crusher-cycle-formats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("loaded.json");
    std::fs::write(&input, LOADED_EXAMPLE).unwrap();
    let run = |format: &str| {
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_crusher-cycle"))
            .args(["run", "--format", format, "--input"])
            .arg(&input)
            .output()
            .expect("the CLI runs");
        assert!(output.status.success(), "{format}: {}", String::from_utf8_lossy(&output.stderr));
        output.stdout
    };
    let json: Value = serde_json::from_slice(&run("json")).unwrap();
    let expected = json_columns(&json);
    let (names, csv) = csv_columns(&run("csv"));
    assert_leading_names(&names);
    assert_eq!(csv, expected);
    let (_, arrow, metadata) = arrow_columns(&run("arrow"));
    assert_eq!(arrow, expected);
    assert_eq!(metadata, json_scalars(&json));
    std::fs::remove_dir_all(&dir).ok();
}
