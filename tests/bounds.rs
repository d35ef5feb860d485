//! Issue #19: bounded echoes, errors that name the field, exact numbers, security headers,
//! request ids, API keys and connection limits.

mod common;

use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use axum::http::{header, Request, StatusCode};
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use common::{assert_problem, paper_example, post_json, send, send_with};
use crusher_cycle::api::app;
use crusher_cycle::api::auth::ApiKeys;
use crusher_cycle::config::{AppConfig, ConnectionLimits, Limits};
use crusher_cycle::engine::MAX_LISTED_FIELDS;
use crusher_cycle::model::progress::CancelFlag;
use crusher_cycle::server::{serve_with_options, ServeOptions};

/// Upper bound of every wait in these tests (a hang guard, not a timing assert).
const HANG_GUARD: Duration = Duration::from_secs(30);

fn get(path: &str) -> Request<Body> {
    Request::get(path).body(Body::empty()).unwrap()
}

#[tokio::test]
async fn a_million_unknown_fields_give_one_short_warning() {
    const UNKNOWN: usize = 1_000_000;
    let mut body = paper_example();
    let object = body.as_object_mut().unwrap();
    for k in 0..UNKNOWN {
        object.insert(format!("x{k}"), json!(0));
    }
    let bytes = serde_json::to_vec(&body).unwrap();
    assert!(bytes.len() > 10_000_000, "the body is {} bytes", bytes.len());
    let small = send(
        Request::post("/v1/kinematics")
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(serde_json::to_vec(&paper_example()).unwrap()))
            .unwrap(),
    )
    .await;
    let reply = common::post_raw("/v1/kinematics", bytes).await;
    assert_eq!(reply.status, StatusCode::OK, "{}", reply.short());
    // The answer is the plain answer plus one warning: bounded whatever the body.
    assert!(reply.raw.len() < small.raw.len() + 4096, "{} vs {} bytes", reply.raw.len(), small.raw.len());
    let warnings = reply.body["summary"]["warnings"].as_array().unwrap();
    let unknown: Vec<&Value> = warnings.iter().filter(|w| w["code"] == "unknown_field").collect();
    assert_eq!(unknown.len(), 1, "{unknown:?}");
    assert_eq!(unknown[0]["count"], UNKNOWN);
    let items = unknown[0]["items"].as_array().unwrap();
    assert_eq!(items.len(), MAX_LISTED_FIELDS);
    assert_eq!(items[0], "x0");
}

#[tokio::test]
async fn a_long_string_is_not_echoed_whole_in_the_error() {
    let mut body = paper_example();
    body["leg_model"] = json!("y".repeat(1_000_000));
    let reply = post_json("/v1/kinematics", &body).await;
    assert_problem(&reply, 422, Some("leg_model"));
    assert!(reply.raw.len() < 4000, "a {} byte error", reply.raw.len());
}

/// A change to a request.
type Mutation = fn(&mut Value);

#[tokio::test]
async fn too_many_items_name_the_field() {
    let cases: [(&str, Mutation); 3] = [
        ("design.actuator.stroke", |b| b["design"]["actuator"]["stroke"] = json!([0.5, 0.8, 0.9])),
        ("design.base_joints", |b| {
            let joints = b["design"]["base_joints"].as_array_mut().unwrap();
            let first = joints[0].clone();
            joints.push(first);
        }),
        ("design.home", |b| b["design"]["home"] = json!([0.0, 0.0, 0.45, 1.0])),
    ];
    for (field, mutate) in cases {
        let mut body = paper_example();
        mutate(&mut body);
        let reply = post_json("/v1/kinematics", &body).await;
        assert_problem(&reply, 422, Some(field));
        assert!(reply.body["reason"].as_str().unwrap().contains("too many"), "{}", reply.short());
    }
}

#[tokio::test]
async fn cos_and_sin_need_as_many_rows() {
    let mut body = paper_example();
    let row = body["trajectory"]["harmonic"]["cos"][0].clone();
    body["trajectory"]["harmonic"]["cos"].as_array_mut().unwrap().push(row);
    let reply = post_json("/v1/kinematics", &body).await;
    assert_problem(&reply, 422, Some("trajectory.harmonic.sin"));
}

#[tokio::test]
async fn an_overflow_is_reported_as_one_not_as_a_singular_pose() {
    for mutate in [(|b: &mut Value| b["design"]["mantle"]["mass"] = json!(1e308)) as fn(&mut Value), |b| {
        b["gravity"] = json!([0.0, 0.0, -1e308])
    }] {
        let mut body = paper_example();
        mutate(&mut body);
        let reply = post_json("/v1/dynamics", &body).await;
        assert_problem(&reply, 422, None);
        let detail = reply.body["detail"].as_str().unwrap();
        assert!(detail.contains("not a finite number") && !detail.contains("singular"), "{detail}");
    }
}

#[test]
fn parsed_floats_are_correctly_rounded() {
    // 20 000 doubles spread over the exponent range, each written in its shortest round-trip
    // form (Rust's Display), must parse back to the same bits.
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut values = Vec::new();
    while values.len() < 20_000 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let x = f64::from_bits(state);
        if x.is_finite() {
            values.push(x);
        }
    }
    values.extend((0..1000).map(|k| 0.001 * k as f64 + 1.0 / 3.0));
    let text = format!("[{}]", values.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(","));
    let parsed: Vec<f64> = crusher_cycle::wire::parse_json(text.as_bytes()).ok().unwrap().value;
    let off = values.iter().zip(&parsed).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
    assert_eq!(off, 0, "{off} of {} values not correctly rounded", values.len());
}

#[tokio::test]
async fn docs_404_is_problem_json_and_pages_carry_their_policy() {
    let reply = send(get("/docs/no-such-file.js")).await;
    assert_problem(&reply, 404, None);
    for path in ["/docs/", "/ui/"] {
        let reply = send(get(path)).await;
        assert_eq!(reply.status, StatusCode::OK, "{path}");
        let csp = reply.headers[header::CONTENT_SECURITY_POLICY].to_str().unwrap();
        assert!(csp.contains("frame-ancestors 'none'") && !csp.contains("unsafe-inline"), "{path}: {csp}");
        assert_eq!(reply.headers[header::X_CONTENT_TYPE_OPTIONS], "nosniff", "{path}");
    }
    for request in [get("/healthz"), get("/metrics"), get("/nowhere")] {
        let reply = send(request).await;
        assert_eq!(reply.headers[header::X_CONTENT_TYPE_OPTIONS], "nosniff");
    }
    let reply = post_json("/v1/kinematics", &paper_example()).await;
    assert_eq!(reply.headers[header::X_CONTENT_TYPE_OPTIONS], "nosniff");
}

#[tokio::test]
async fn request_ids_are_capped() {
    let with_id = |id: &str| Request::get("/healthz").header("x-request-id", id).body(Body::empty()).unwrap();
    let kept = "a".repeat(128);
    let reply = send(with_id(&kept)).await;
    assert_eq!(reply.headers["x-request-id"], kept.as_str());
    let long = "b".repeat(100_000);
    let reply = send(with_id(&long)).await;
    let id = reply.headers["x-request-id"].to_str().unwrap();
    assert!(!id.is_empty() && id.len() <= 128 && !id.starts_with('b'), "{id}");
}

fn keyed(metrics_require_key: bool) -> AppConfig {
    AppConfig {
        api_keys: Some(Arc::new(ApiKeys::from_keys(["k-one", "k-two"]))),
        metrics_require_key,
        ..AppConfig::default()
    }
}

#[tokio::test]
async fn api_keys_guard_the_analyses_and_leave_the_probes_open() {
    let request = |key: Option<&str>| {
        let mut r = Request::post("/v1/kinematics").header(header::CONTENT_TYPE, "application/json");
        if let Some(key) = key {
            r = r.header(header::AUTHORIZATION, format!("Bearer {key}"));
        }
        r.body(Body::from(serde_json::to_vec(&paper_example()).unwrap())).unwrap()
    };
    let none = send_with(keyed(false), request(None)).await;
    assert_problem(&none, 401, None);
    assert!(none.headers[header::WWW_AUTHENTICATE].to_str().unwrap().starts_with("Bearer"));
    let wrong = send_with(keyed(false), request(Some("k-three"))).await;
    assert_problem(&wrong, 401, None);
    assert!(wrong.headers[header::WWW_AUTHENTICATE].to_str().unwrap().contains("invalid_token"));
    assert_eq!(send_with(keyed(false), request(Some("k-two"))).await.status, StatusCode::OK);
    for path in ["/healthz", "/readyz", "/metrics", "/openapi.json"] {
        assert_eq!(send_with(keyed(false), get(path)).await.status, StatusCode::OK, "{path}");
    }
    assert_eq!(send_with(keyed(true), get("/metrics")).await.status, StatusCode::UNAUTHORIZED);
    // Without keys configured everything is open.
    assert_eq!(send(request(None)).await.status, StatusCode::OK);
}

#[tokio::test]
async fn the_openapi_document_declares_the_bearer_scheme() {
    let doc = send(get("/openapi.json")).await.body;
    assert_eq!(doc["components"]["securitySchemes"]["bearer"]["scheme"], "bearer");
    assert!(doc["paths"]["/v1/cycle"]["post"]["security"].is_array());
    assert!(doc["paths"]["/healthz"]["get"]["security"].is_null());
}

#[tokio::test]
async fn keys_file_is_read_and_reloaded() {
    let path = std::env::temp_dir().join(format!("crusher-keys-{}", std::process::id()));
    std::fs::write(&path, "# comment\n\nfirst\n  second  \n").unwrap();
    let keys = ApiKeys::load(&path).unwrap();
    assert_eq!(keys.len(), 2);
    assert!(keys.accepts(b"second") && !keys.accepts(b"third") && !keys.accepts(b""));
    std::fs::write(&path, "third\n").unwrap();
    assert_eq!(keys.reload().unwrap(), 1);
    assert!(keys.accepts(b"third") && !keys.accepts(b"first"));
    std::fs::remove_file(&path).unwrap();
    // A failed read keeps the keys in force.
    assert!(keys.reload().is_err());
    assert!(keys.accepts(b"third"));
}

/// Serve the app on a loopback port with `connections`; returns the address.
async fn serve(connections: ConnectionLimits) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let options = ServeOptions { drain_timeout: Duration::from_secs(1), connections, cancel: CancelFlag::new() };
    tokio::spawn(serve_with_options(listener, app(Limits::default()), std::future::pending(), options));
    addr
}

/// Read until the server closes the connection; the bytes it sent.
async fn read_to_close(stream: &mut tokio::net::TcpStream) -> Vec<u8> {
    let mut seen = Vec::new();
    let closed = tokio::time::timeout(HANG_GUARD, async {
        let mut buf = [0u8; 1024];
        loop {
            match stream.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => seen.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    assert!(closed.is_ok(), "the connection is still open after {HANG_GUARD:?}");
    seen
}

#[tokio::test]
async fn a_connection_stalled_in_its_headers_is_closed() {
    let addr =
        serve(ConnectionLimits { header_read_timeout_ms: 200, idle_timeout_ms: 60_000, ..ConnectionLimits::default() })
            .await;
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ").await.unwrap();
    let seen = read_to_close(&mut stream).await;
    // hyper answers 408 or just closes; never a 200 for a request that never ended.
    assert!(!String::from_utf8_lossy(&seen).contains("200 OK"), "{}", String::from_utf8_lossy(&seen));
}

#[tokio::test]
async fn an_idle_keep_alive_connection_is_closed() {
    let addr =
        serve(ConnectionLimits { header_read_timeout_ms: 60_000, idle_timeout_ms: 200, ..ConnectionLimits::default() })
            .await;
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
    let seen = read_to_close(&mut stream).await;
    assert!(String::from_utf8_lossy(&seen).starts_with("HTTP/1.1 200"), "{}", String::from_utf8_lossy(&seen));
}

#[tokio::test]
async fn connections_beyond_the_cap_wait_until_one_closes() {
    let addr = serve(ConnectionLimits { max_connections: 2, ..ConnectionLimits::default() }).await;
    let request = b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n";
    // Two keep-alive connections, each answered once, hold both slots.
    let mut held = Vec::new();
    for _ in 0..2 {
        let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
        stream.write_all(request).await.unwrap();
        let mut buf = [0u8; 1024];
        let n = tokio::time::timeout(HANG_GUARD, stream.read(&mut buf)).await.unwrap().unwrap();
        assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 200"));
        held.push(stream);
    }
    // A third client is queued by the kernel but not served while the slots are taken.
    let mut third = tokio::net::TcpStream::connect(addr).await.unwrap();
    third.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").await.unwrap();
    let mut buf = [0u8; 1024];
    let early = tokio::time::timeout(Duration::from_millis(300), third.read(&mut buf)).await;
    assert!(early.is_err(), "the third connection was served while two were open: {early:?}");
    // Closing one frees its slot: the queued client gets its answer.
    drop(held.pop());
    let seen = read_to_close(&mut third).await;
    assert!(String::from_utf8_lossy(&seen).starts_with("HTTP/1.1 200"), "{}", String::from_utf8_lossy(&seen));
}
