//! Issue #19: bounded echoes, errors that name the field, exact numbers, security headers,
//! request ids, API keys and connection limits.

use crate::common;

use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use axum::http::{header, Request, StatusCode};
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::common::{assert_problem, paper_example, post_json, send, send_with};
use crusher_cycle::api::app;
use crusher_cycle::config::{AppConfig, ConnectionLimits, Limits};
use crusher_cycle::engine::MAX_LISTED_FIELDS;
use crusher_cycle::keys::ApiKeys;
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
    let warnings = reply.body["warnings"].as_array().unwrap();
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
async fn an_overflow_is_refused_at_its_input_not_reported_as_a_singular_pose() {
    // Magnitudes that would overflow the forces are refused by their bound, naming the field
    // (issue #41: no overflow to null or to a misleading "singular").
    for (mutate, field) in [
        ((|b: &mut Value| b["design"]["mantle"]["mass"] = json!(1e308)) as fn(&mut Value), "design.mantle.mass"),
        (|b| b["gravity"] = json!([0.0, 0.0, -1e308]), "gravity[2]"),
    ] {
        let mut body = paper_example();
        mutate(&mut body);
        let reply = post_json("/v1/dynamics", &body).await;
        assert_problem(&reply, 422, Some(field));
        let detail = reply.body["detail"].as_str().unwrap();
        assert!(detail.contains("must be within") && !detail.contains("singular"), "{detail}");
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
    // The long id is replaced, not echoed whole or cut (any cut of it is a prefix of it). A fresh
    // UUID may well start with `b`: that says nothing, so only the prefix is tested.
    assert!(!id.is_empty() && id.len() <= 128, "{id}");
    assert!(!long.starts_with(id), "the long id was echoed: {id}");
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
    serve_app(connections, AppConfig::default(), std::future::pending()).await
}

/// Serve `config` on a loopback port with `connections` until `shutdown`; returns the address.
pub(crate) async fn serve_app(
    connections: ConnectionLimits,
    config: AppConfig,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let options = ServeOptions {
        drain_timeout: Duration::from_secs(2),
        connections,
        cancel: config.shutdown.clone(),
        draining: config.draining.clone(),
    };
    tokio::spawn(serve_with_options(listener, app(config), shutdown, options));
    addr
}

/// Read until the server closes the connection; the bytes it sent.
pub(crate) async fn read_to_close(stream: &mut tokio::net::TcpStream) -> Vec<u8> {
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

// ---- Issue #26: no request, and no handful of cheap connections, takes the service down ----

/// The loaded example request.
fn loaded_example() -> Value {
    serde_json::from_str(crusher_cycle::api::routes::LOADED_EXAMPLE).unwrap()
}

fn sweep_body(axes: Value) -> Value {
    json!({"base": loaded_example(), "axes": axes})
}

#[tokio::test]
async fn range_counts_are_checked_before_any_value_is_built() {
    for count in [json!(20_000_000_000u64), json!(u64::MAX), json!(100_000_000u64)] {
        let body = sweep_body(
            json!([{"path": "/trajectory/gyration/omega", "range": {"start": 1, "end": 2, "count": count}}]),
        );
        let reply = post_json("/v1/sweep", &body).await;
        assert_problem(&reply, 422, Some("axes[0].range.count"));
    }
    // Too large for the type: the same 422 naming the field, never a panic.
    let body = sweep_body(json!([{"path": "/x", "range": {"start": 1, "end": 2, "count": 1e30}}]));
    assert_problem(&post_json("/v1/sweep", &body).await, 422, Some("axes[0].range.count"));
    // Values that overflow in the middle are refused, never echoed as null.
    let body = sweep_body(json!([{"path": "/x", "range": {"start": -1e308, "end": 1e308, "count": 3}}]));
    assert_problem(&post_json("/v1/sweep", &body).await, 422, Some("axes[0].range"));
    let body = sweep_body(json!([{"path": "/x", "values": (0..1025).collect::<Vec<_>>()}]));
    assert_problem(&post_json("/v1/sweep", &body).await, 422, Some("axes[0].values"));
}

#[tokio::test]
async fn what_a_sweep_echoes_counts_against_the_answer_size() {
    let long = "x".repeat(30_000);
    let values: Vec<String> = (0..32).map(|i| format!("{long}{i}")).collect();
    let mut body = sweep_body(json!([{"path": "/a", "values": values}, {"path": "/b", "values": values}]));
    // Without the size reduction, whose bound alone would exceed the limit: the echoes do.
    body["base"].as_object_mut().unwrap().remove("crushing");
    let limits = Limits { max_response_bytes: 8 << 20, ..Limits::default() };
    let request = Request::post("/v1/sweep")
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(serde_json::to_vec(&body).unwrap()))
        .unwrap();
    let reply = send_with(limits, request).await;
    assert_problem(&reply, 422, None);
    let field = reply.body["field"].as_str().unwrap();
    assert!(field == "axes[0].values" || field == "axes[1].values", "{}", reply.short());
}

#[tokio::test]
async fn output_fields_do_not_bypass_the_answer_size_limit() {
    let mut body = paper_example();
    body["time"] = json!({"start": 0.0, "end": 99.9999, "step": 0.0001}); // 1,000,000 samples
    for route in ["/v1/kinematics", "/v1/dynamics", "/v1/cycle"] {
        assert_problem(&post_json(route, &body).await, 422, Some("time"));
        body["output"] = json!({"fields": ["t", "pose", "legs", "jacobian_condition", "summary"]});
        assert_problem(&post_json(route, &body).await, 422, Some("output.fields"));
        // A summary of the same grid is small: it is not refused for its size.
        body["output"] = json!({"fields": ["summary"], "every": 1});
        let e = crusher_cycle::wire::output::answer_bytes(
            Some(&serde_json::from_value(body["output"].clone()).unwrap()),
            crusher_cycle::engine::Analysis::Cycle,
            1_000_000,
        );
        assert!(e < 1 << 20, "{e}");
        body.as_object_mut().unwrap().remove("output");
    }
}

#[tokio::test]
async fn a_duplicated_key_in_a_sweep_base_is_each_points_422_as_on_cycle() {
    let base = serde_json::to_string(&loaded_example()).unwrap();
    let time = serde_json::to_string(&loaded_example()["time"]).unwrap();
    let duplicated = format!("{}, \"time\": {time}}}", &base[..base.len() - 1]);
    let cycle = common::post_raw("/v1/cycle", duplicated.clone().into_bytes()).await;
    assert_problem(&cycle, 422, None);
    assert!(cycle.body["reason"].as_str().unwrap().contains("duplicate field `time`"), "{}", cycle.short());
    let sweep =
        format!(r#"{{"base": {duplicated}, "axes": [{{"path": "/trajectory/gyration/omega", "values": [28, 30]}}]}}"#);
    let reply = common::post_raw("/v1/sweep", sweep.into_bytes()).await;
    assert_eq!(reply.status, StatusCode::OK, "{}", reply.short());
    for point in reply.body["points"].as_array().unwrap() {
        assert_eq!(point["status"], 422);
        assert_eq!(point["problem"], cycle.body, "the point's problem is the cycle's");
    }
}

#[tokio::test]
async fn odd_methods_share_one_metrics_label() {
    let router = app(AppConfig::default());
    for i in 0..500 {
        let method = axum::http::Method::from_bytes(format!("M{i:05}").as_bytes()).unwrap();
        let reply = common::send_to(
            router.clone(),
            Request::builder().method(method).uri("/v1/cycle").body(Body::empty()).unwrap(),
        )
        .await;
        assert_eq!(reply.status, StatusCode::METHOD_NOT_ALLOWED);
    }
    let metrics = common::send_to(router.clone(), get("/metrics")).await;
    let text = String::from_utf8(metrics.raw).unwrap();
    assert!(!text.contains("M00001"), "an odd method became a label");
    assert!(text.contains(r#"method="other",route="/v1/cycle",status="405""#), "{text}");
    assert!(text.len() < 64 * 1024, "the exposition grew to {} bytes", text.len());
}

#[tokio::test]
async fn readyz_says_no_when_every_analysis_is_refused() {
    let maintenance = Limits { max_concurrent: 0, ..Limits::default() };
    assert_eq!(send_with(maintenance, get("/readyz")).await.status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(send(get("/readyz")).await.status, StatusCode::OK);
}

#[tokio::test]
async fn a_survey_name_is_clipped_where_it_is_echoed() {
    let mut body: Value = serde_json::from_str(include_str!("../../data/calibration_example.json")).unwrap();
    body["surveys"][0]["name"] = json!("n".repeat(100_000));
    let reply = post_json("/v1/calibrate", &body).await;
    assert_eq!(reply.status, StatusCode::OK, "{}", reply.short());
    assert!(!String::from_utf8_lossy(&reply.raw).contains(&"n".repeat(101)), "the name was echoed whole");
}

#[tokio::test]
async fn a_million_empty_surveys_are_refused_while_parsing() {
    // Each a well-formed survey as far as the parser can tell (its fields are checked later).
    let body = format!("{{\"surveys\": [{}]}}", vec![r#"{"product":{}}"#; 1_000_000].join(","));
    let reply = common::post_raw("/v1/calibrate", body.into_bytes()).await;
    assert_problem(&reply, 422, Some("surveys"));
    assert!(reply.body["reason"].as_str().unwrap().contains("more than 50"), "{}", reply.short());
}

/// Send raw bytes on a fresh connection to `addr`; what the server sent until it closed.
pub(crate) async fn exchange(addr: std::net::SocketAddr, bytes: &[u8]) -> String {
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream.write_all(bytes).await.unwrap();
    String::from_utf8_lossy(&read_to_close(&mut stream).await).into_owned()
}

#[tokio::test]
async fn content_length_with_transfer_encoding_is_refused() {
    let addr = serve(ConnectionLimits::default()).await;
    let seen = exchange(
        addr,
        b"POST /v1/cycle HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 5\r\n\
          Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n",
    )
    .await;
    assert!(seen.starts_with("HTTP/1.1 400"), "{seen}");
}

#[tokio::test]
async fn a_stalled_body_is_answered_408_and_a_slow_one_is_capped() {
    let limits = Limits { body_stall_ms: 200, ..Limits::default() };
    let addr = serve_app(ConnectionLimits::default(), limits.into(), std::future::pending()).await;
    // Declares 16 MiB and stops one byte short... here after 10 bytes: no byte for 200 ms → 408.
    let seen = exchange(
        addr,
        b"POST /v1/cycle HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 16777216\r\n\r\n{\"design\"",
    )
    .await;
    assert!(seen.starts_with("HTTP/1.1 408"), "{seen}");
    assert!(seen.contains("stalled"), "{seen}");
    // A trickle that never stalls still meets the total cap, whatever the declared length.
    let limits = Limits { body_stall_ms: 5_000, body_total_timeout_ms: 300, ..Limits::default() };
    let addr = serve_app(ConnectionLimits::default(), limits.into(), std::future::pending()).await;
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream
        .write_all(
            b"POST /v1/cycle HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000000\r\n\r\n",
        )
        .await
        .unwrap();
    let trickle = async {
        for _ in 0..300 {
            if stream.write_all(b" ").await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    let _ = tokio::time::timeout(HANG_GUARD, trickle).await;
    let seen = String::from_utf8_lossy(&read_to_close(&mut stream).await).into_owned();
    assert!(seen.starts_with("HTTP/1.1 408"), "{seen}");
}

/// A sweep of the paper example whose points each return about a megabyte of series.
fn heavy_stream_body(points: usize) -> Vec<u8> {
    let mut base = paper_example();
    base["output"] = json!({"fields": ["t", "pose", "legs"]});
    let omegas: Vec<f64> = (0..points).map(|k| 1.0 + k as f64 * 1e-3).collect();
    let body = json!({"base": base, "axes": [{"path": "/trajectory/harmonic/omega", "values": omegas}]});
    serde_json::to_vec(&body).unwrap()
}

/// Start an NDJSON sweep on `addr` from a client with a small receive window that then reads
/// nothing; returns the socket (kept open).
async fn unread_stream(addr: std::net::SocketAddr, body: &[u8]) -> tokio::net::TcpStream {
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let mut stream = socket.connect(addr).await.unwrap();
    let head = format!(
        "POST /v1/sweep HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nAccept: application/x-ndjson\r\n\
         Content-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(body).await.unwrap();
    stream
}

/// Poll `/v1/cycle` on fresh connections until it is not a 503 (the permits are back).
async fn permits_come_back(addr: std::net::SocketAddr) {
    let body =
        serde_json::to_vec(&json!({"design": paper_example()["design"], "trajectory": paper_example()["trajectory"],
        "time": {"start": 0.0, "end": 0.1, "step": 0.01}}))
        .unwrap();
    let request = |body: &[u8]| {
        let mut r = format!(
            "POST /v1/cycle HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nConnection: close\r\nContent-Length: {}\r\n\r\n",
            body.len()
        )
        .into_bytes();
        r.extend_from_slice(body);
        r
    };
    let back = tokio::time::timeout(HANG_GUARD, async {
        loop {
            let seen = exchange(addr, &request(&body)).await;
            if seen.starts_with("HTTP/1.1 200") {
                return;
            }
            assert!(seen.starts_with("HTTP/1.1 503"), "{}", &seen[..seen.len().min(300)]);
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    assert!(back.is_ok(), "the stream still holds the permits after {HANG_GUARD:?}");
}

/// Serve with `limits` and `connections`, start a heavy NDJSON sweep nobody reads, and wait
/// until its permits are back.
async fn unread_stream_frees_its_permits(limits: Limits, connections: ConnectionLimits) {
    let addr = serve_app(connections, limits.into(), std::future::pending()).await;
    let _held = unread_stream(addr, &heavy_stream_body(64)).await;
    permits_come_back(addr).await;
}

#[tokio::test]
async fn a_stream_nobody_reads_gives_its_permits_back_at_the_write_timeout() {
    let limits = Limits { max_concurrent: 1, sweep_threads: 1, ..Limits::default() };
    let connections = ConnectionLimits { write_timeout_ms: 300, ..ConnectionLimits::default() };
    unread_stream_frees_its_permits(limits, connections).await;
}

#[tokio::test]
async fn a_stream_nobody_reads_gives_its_permits_back_at_the_sweep_timeout() {
    let limits = Limits { max_concurrent: 1, sweep_threads: 1, sweep_timeout_ms: 300, ..Limits::default() };
    let connections = ConnectionLimits { write_timeout_ms: 600_000, ..ConnectionLimits::default() };
    unread_stream_frees_its_permits(limits, connections).await;
}

#[tokio::test]
async fn sigterm_ends_a_stream_with_its_final_line() {
    let (trigger, triggered) = tokio::sync::oneshot::channel::<()>();
    let limits = Limits { sweep_threads: 1, ..Limits::default() };
    let addr = serve_app(ConnectionLimits::default(), limits.into(), async {
        let _ = triggered.await;
    })
    .await;
    let mut base = paper_example();
    base["output"] = json!({"fields": ["summary"]});
    let omegas: Vec<f64> = (0..200).map(|k| 1.0 + k as f64 * 1e-3).collect();
    let body =
        serde_json::to_vec(&json!({"base": base, "axes": [{"path": "/trajectory/harmonic/omega", "values": omegas}]}))
            .unwrap();
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST /v1/sweep HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nAccept: application/x-ndjson\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(&body).await.unwrap();
    // The first point line arrives, then the drain starts.
    let mut seen = Vec::new();
    let mut buf = [0u8; 65536];
    let first = tokio::time::timeout(HANG_GUARD, async {
        while !String::from_utf8_lossy(&seen).contains("\"index\"") {
            let n = stream.read(&mut buf).await.unwrap();
            assert!(n > 0, "closed before the first point");
            seen.extend_from_slice(&buf[..n]);
        }
    })
    .await;
    assert!(first.is_ok());
    trigger.send(()).unwrap();
    seen.extend(read_to_close(&mut stream).await);
    let text = String::from_utf8_lossy(&seen);
    let last = text.lines().rev().find(|l| l.contains("\"done\"")).unwrap_or_else(|| panic!("no final line: {text}"));
    let end: Value =
        serde_json::from_str(last.trim_start_matches(|c: char| c.is_ascii_hexdigit() || c.is_whitespace())).unwrap();
    assert_eq!(end["done"], false, "{last}");
    assert_eq!(end["problem"]["status"], 503, "{last}");
    assert!(end["count"].as_u64().unwrap() < 200, "the drain did not stop the stream: {last}");
}

/// `body` POSTed to `path` under `--max-response-bytes limit`.
async fn post_limited(path: &str, body: &Value, limit: usize) -> common::Reply {
    let request = Request::post(path)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(serde_json::to_vec(body).unwrap()))
        .unwrap();
    send_with(Limits { max_response_bytes: limit, ..Limits::default() }, request).await
}

/// Forward kinematics and the monitor answer a few numbers per sample: a request whose answer
/// would pass `--max-response-bytes` is refused before computing, naming the samples, and one
/// under it is answered within the limit (the estimate bounds the real answer).
#[tokio::test]
async fn per_sample_answers_keep_to_the_answer_size_limit() {
    const LIMIT: usize = 100_000;
    let paper = paper_example();
    let mut kinematics = paper.clone();
    kinematics["output"] = json!({"fields": ["legs"]});
    let legs = post_json("/v1/kinematics", &kinematics).await;
    let row: Vec<Value> = (0..6).map(|i| legs.body["legs"][i]["length"][0].clone()).collect();
    let forward = |rows: usize| json!({"design": paper["design"], "lengths": vec![row.clone(); rows]});
    let small = post_limited("/v1/forward-kinematics", &forward(100), LIMIT).await;
    assert_eq!(small.status, StatusCode::OK, "{}", small.short());
    assert!(small.raw.len() < LIMIT, "{} bytes", small.raw.len());
    assert_problem(&post_limited("/v1/forward-kinematics", &forward(1000), LIMIT).await, 422, Some("lengths"));
    // The estimate bounds the answer: a limit a byte short of the real answer refuses it.
    let short = small.raw.len() - 1;
    assert_problem(&post_limited("/v1/forward-kinematics", &forward(100), short).await, 422, Some("lengths"));

    let monitor: Value = serde_json::from_str(crusher_cycle::api::monitor::MONITOR_EXAMPLE).unwrap();
    let samples = monitor["measured"]["t"].as_array().unwrap().len();
    let answered = post_limited("/v1/monitor", &monitor, 40 * LIMIT).await;
    assert_eq!(answered.status, StatusCode::OK, "{}", answered.short());
    assert!(answered.raw.len() < 40 * LIMIT, "{} bytes for {samples} samples", answered.raw.len());
    let short = answered.raw.len() - 1;
    assert_problem(&post_limited("/v1/monitor", &monitor, short).await, 422, Some("measured.t"));
}
