//! `GET /v1/monitor/ws` with a real WebSocket client against the real server loop: the stream in
//! chunks gives the batch answer, the bounds (idle, samples per chunk, API key) hold, and the
//! drain closes the socket with a close frame.

use crate::common;

use std::time::Duration;

use crusher_cycle::api::app;
use crusher_cycle::config::{AppConfig, Limits};
use crusher_cycle::keys::ApiKeys;
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio::net::TcpListener;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::Message;

/// Chunk size of the target.
const CHUNK: usize = 100;
/// Poses of the stream equal the batch ones within this (m, rad): everything is causal.
const POSE_MATCH: f64 = 1e-9;
/// Longest wait for any answer in these tests (generous: the machine is shared).
const WAIT: Duration = Duration::from_secs(60);

type Socket = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A server on port 0 with `config`; its address and the trigger of its shutdown.
async fn server(config: AppConfig) -> (String, tokio::sync::oneshot::Sender<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let shutdown = async move {
        let _ = rx.await;
    };
    tokio::spawn(crusher_cycle::server::serve_with(listener, app(config), shutdown, Duration::from_secs(5)));
    (format!("ws://{addr}/v1/monitor/ws"), tx)
}

fn example() -> Value {
    serde_json::from_str(crusher_cycle::api::monitor::MONITOR_EXAMPLE).unwrap()
}

fn config_of(example: &Value) -> Value {
    json!({"design": example["design"], "crushing": example["crushing"]})
}

/// Samples `start..end` of the example's measurements as a chunk.
fn chunk(example: &Value, start: usize, end: usize) -> Value {
    let m = &example["measured"];
    let slice = |v: &Value| Value::Array(v.as_array().unwrap()[start..end].to_vec());
    let legs: Vec<Value> = (0..6)
        .map(|i| json!({"length": slice(&m["legs"][i]["length"]), "force": slice(&m["legs"][i]["force"])}))
        .collect();
    json!({"t": slice(&m["t"]), "legs": legs})
}

async fn receive(socket: &mut Socket) -> Message {
    tokio::time::timeout(WAIT, socket.next()).await.expect("an answer in time").expect("open").expect("a frame")
}

async fn receive_json(socket: &mut Socket) -> Value {
    match receive(socket).await {
        Message::Text(text) => serde_json::from_str(text.as_str()).unwrap(),
        other => panic!("expected a text message, got {other:?}"),
    }
}

async fn send_json(socket: &mut Socket, value: &Value) {
    socket.send(Message::Text(value.to_string().into())).await.unwrap();
}

/// The close frame that ends the stream (skipping nothing else).
async fn close_code(socket: &mut Socket) -> CloseCode {
    match receive(socket).await {
        Message::Close(Some(frame)) => frame.code,
        other => panic!("expected a close frame, got {other:?}"),
    }
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[tokio::test]
async fn chunks_of_100_give_the_batch_answer() {
    let (url, _stop) = server(AppConfig::default()).await;
    let example = example();
    let parsed: crusher_cycle::wire::MonitorRequest = serde_json::from_value(example.clone()).unwrap();
    let batch = crusher_cycle::wire::analysis::monitor(
        &parsed,
        &crusher_cycle::engine::IgnoredFields::default(),
        &Limits::default(),
    )
    .unwrap();
    let batch = serde_json::to_value(&batch).unwrap();
    let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    send_json(&mut socket, &config_of(&example)).await;
    assert_eq!(receive_json(&mut socket).await["status"], "ready");
    let n = example["measured"]["t"].as_array().unwrap().len();
    let (mut pose, mut events) = (vec![Vec::new(); 6], Vec::new());
    let names = ["x", "y", "z", "alpha", "beta", "gamma"];
    let mut last = Value::Null;
    for start in (0..n).step_by(CHUNK) {
        send_json(&mut socket, &chunk(&example, start, (start + CHUNK).min(n))).await;
        let answer = receive_json(&mut socket).await;
        assert!(answer["status"].is_null(), "a problem: {answer}");
        for (j, name) in names.iter().enumerate() {
            pose[j].extend(numbers(&answer["pose"][name]));
        }
        events.extend(answer["events"].as_array().unwrap().iter().cloned());
        last = answer;
    }
    for (j, name) in names.iter().enumerate() {
        let reference = numbers(&batch["pose"][name]);
        assert_eq!(pose[j].len(), reference.len());
        let worst = pose[j].iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst <= POSE_MATCH, "pose.{name}: stream differs from the batch by {worst:e}");
    }
    assert_eq!(Value::Array(events), batch["events"]);
    assert_eq!(last["summary"], batch["summary"]);
    socket.close(None).await.unwrap();
}

#[tokio::test]
async fn a_bad_chunk_is_a_problem_and_the_stream_goes_on() {
    let limits = Limits {
        stream: crusher_cycle::config::StreamLimits { ws_max_chunk_samples: 50, ..Default::default() },
        ..Limits::default()
    };
    let (url, _stop) = server(limits.into()).await;
    let example = example();
    let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    send_json(&mut socket, &config_of(&example)).await;
    assert_eq!(receive_json(&mut socket).await["max_chunk_samples"], 50);
    send_json(&mut socket, &chunk(&example, 0, 51)).await;
    let problem = receive_json(&mut socket).await;
    assert_eq!((problem["status"].as_u64(), problem["field"].as_str()), (Some(422), Some("t")));
    let mut bad = chunk(&example, 0, 10);
    bad["legs"].as_array_mut().unwrap().pop();
    send_json(&mut socket, &bad).await;
    let problem = receive_json(&mut socket).await;
    assert_eq!((problem["status"].as_u64(), problem["field"].as_str()), (Some(422), Some("legs")));
    // The state was not touched: the first samples still come.
    send_json(&mut socket, &chunk(&example, 0, 40)).await;
    let answer = receive_json(&mut socket).await;
    assert_eq!(answer["t"].as_array().unwrap().len(), 40);
    // Time must go on across chunks.
    send_json(&mut socket, &chunk(&example, 39, 45)).await;
    let problem = receive_json(&mut socket).await;
    assert_eq!(problem["field"], "t[0]");
}

#[tokio::test]
async fn an_idle_socket_is_closed_with_a_close_frame() {
    let limits = Limits {
        stream: crusher_cycle::config::StreamLimits { ws_idle_timeout_ms: 200, ..Default::default() },
        ..Limits::default()
    };
    let (url, _stop) = server(limits.into()).await;
    let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    send_json(&mut socket, &config_of(&example())).await;
    assert_eq!(receive_json(&mut socket).await["status"], "ready");
    assert_eq!(close_code(&mut socket).await, CloseCode::Normal);
}

#[tokio::test]
async fn the_drain_closes_the_socket_with_a_close_frame() {
    let (url, stop) = server(AppConfig::default()).await;
    let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    send_json(&mut socket, &config_of(&example())).await;
    assert_eq!(receive_json(&mut socket).await["status"], "ready");
    stop.send(()).unwrap();
    assert_eq!(close_code(&mut socket).await, CloseCode::Away);
}

#[tokio::test]
async fn with_keys_the_first_message_or_the_header_must_carry_one() {
    let config =
        AppConfig { api_keys: Some(std::sync::Arc::new(ApiKeys::from_keys(["s3cret"]))), ..AppConfig::default() };
    let (url, _stop) = server(config).await;
    let example = example();
    // No key: refused with a problem and a close frame.
    let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    send_json(&mut socket, &config_of(&example)).await;
    assert_eq!(receive_json(&mut socket).await["status"], 401);
    assert_eq!(close_code(&mut socket).await, CloseCode::Policy);
    // The key in the first message.
    let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    let mut config = config_of(&example);
    config["api_key"] = json!("s3cret");
    send_json(&mut socket, &config).await;
    assert_eq!(receive_json(&mut socket).await["status"], "ready");
    // A wrong key in the header: 401 before the upgrade.
    let mut request =
        tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(url.as_str()).unwrap();
    request.headers_mut().insert("authorization", "Bearer wrong".parse().unwrap());
    assert!(tokio_tungstenite::connect_async(request).await.is_err());
}

/// A plain GET (no upgrade headers) is the documented 426 problem naming the failed check, with
/// `Upgrade: websocket` (schemathesis found axum's plain 400 here).
#[tokio::test]
async fn a_request_without_the_upgrade_is_a_426_problem() {
    let reply = common::get("/v1/monitor/ws").await;
    common::assert_problem(&reply, 426, None);
    assert_eq!(reply.headers["upgrade"], "websocket");
    assert!(reply.body["detail"].as_str().unwrap().contains("upgrade"), "{}", reply.short());
}
