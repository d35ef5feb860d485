//! One test against a real server on an ephemeral port, over real HTTP/1.1.

use crate::common;

use crusher_cycle::api::app;
use crusher_cycle::config::Limits;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// Send one request with `Connection: close` and return (status, body).
async fn http(addr: std::net::SocketAddr, method: &str, path: &str, body: &[u8]) -> (u16, String) {
    let mut stream = TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(body).await.unwrap();
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).await.unwrap();
    let text = String::from_utf8(raw).unwrap();
    let status = text[9..12].parse().unwrap();
    let (_, body) = text.split_once("\r\n\r\n").unwrap();
    (status, body.to_string())
}

#[tokio::test]
async fn real_server_answers_health_and_kinematics() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let server = tokio::spawn(async move { axum::serve(listener, app(Limits::default())).await });

    let (status, body) = http(addr, "GET", "/healthz", b"").await;
    assert_eq!(status, 200);
    assert!(body.contains("\"ok\""));

    let request = serde_json::to_vec(&common::paper_example()).unwrap();
    let (status, body) = http(addr, "POST", "/v1/kinematics", &request).await;
    assert_eq!(status, 200);
    // Json responses carry a Content-Length, so the body after the head is the JSON itself.
    let value: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(value["t"].as_array().unwrap().len(), 2001);

    let (status, _) = http(addr, "POST", "/v1/kinematics", b"{").await;
    assert_eq!(status, 400);
    server.abort();
}
