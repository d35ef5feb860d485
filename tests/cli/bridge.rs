//! `crusher-cycle bridge` against a real Mosquitto broker on loopback (issue #47): the example
//! in chunks equals `/v1/monitor`'s batch answer, the sequence rules, a broker restart, SIGKILL
//! and SIGTERM, a flood, and the setting's trend. Each test starts its own broker on a free port
//! and the bridge as a child process. They need `mosquitto` (`apt-get install mosquitto`, or
//! `MOSQUITTO=/path`): `#[ignore]`d, `.ci/run` installs it and runs them with `-- --ignored`.

use std::collections::HashSet;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};
use serde_json::{json, Value};
use tokio::sync::mpsc;

use crusher_cycle::config::Limits;
use crusher_cycle::engine::IgnoredFields;
use crusher_cycle::wire::{analysis, MonitorRequest};

const BIN: &str = env!("CARGO_BIN_EXE_crusher-cycle");
const EXAMPLE: &str = include_str!("../../data/monitor_example.json");
/// Samples a chunk (the issue's target).
const CHUNK: usize = 100;
/// Poses of the stream against the batch (m): the issue's target.
const POSE_TOLERANCE: f64 = 1e-9;
/// A generous bound for anything the tests wait for (2 shared cores).
const PATIENCE: Duration = Duration::from_secs(60);
/// The issue's bound after a broker restart: every later chunk answered within it.
const AFTER_RESTART: Duration = Duration::from_secs(10);

/// A Mosquitto broker on a free loopback port, killed on drop.
struct Broker {
    child: Child,
    port: u16,
    conf: PathBuf,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crusher-bridge-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

impl Broker {
    fn start(dir: &std::path::Path) -> Self {
        let port = free_port();
        let conf = dir.join("mosquitto.conf");
        // Queues large enough for the flood: the broker drops nothing, so every chunk reaches
        // the bridge and is answered or counted dropped there.
        std::fs::write(
            &conf,
            format!(
                "listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\nmax_queued_messages 100000\nmax_inflight_messages 100\n"
            ),
        )
        .unwrap();
        Self::spawn(port, conf)
    }

    fn spawn(port: u16, conf: PathBuf) -> Self {
        let program = std::env::var("MOSQUITTO").unwrap_or_else(|_| {
            ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"]
                .into_iter()
                .find(|p| std::path::Path::new(p).exists())
                .unwrap_or("mosquitto")
                .to_string()
        });
        let child = Command::new(&program)
            .arg("-c")
            .arg(&conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {program} (apt-get install mosquitto, or MOSQUITTO=path): {e}"));
        let deadline = Instant::now() + PATIENCE;
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(Instant::now() < deadline, "mosquitto does not listen on {port}");
            std::thread::sleep(Duration::from_millis(20));
        }
        Self { child, port, conf }
    }

    /// Stop it (SIGTERM, wait) and start it again on the same port.
    fn restart(mut self) -> Self {
        signal(&self.child, libc::SIGTERM);
        self.child.wait().unwrap();
        // The port is free once the process is gone; the new one binds it.
        let (port, conf) = (self.port, self.conf.clone());
        std::mem::forget(self);
        Self::spawn(port, conf)
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

/// The bridge as a child process, killed on drop.
struct Bridge {
    child: Child,
    metrics: u16,
}

impl Bridge {
    fn start(broker: &Broker, dir: &std::path::Path, config: &Value, extra: &[&str]) -> Self {
        let file = dir.join("bridge.json");
        std::fs::write(&file, config.to_string()).unwrap();
        let metrics = free_port();
        let child = Command::new(BIN)
            .arg("bridge")
            .arg("--config")
            .arg(&file)
            .args(["--mqtt", &format!("mqtt://127.0.0.1:{}", broker.port), "--topic-prefix", "plant"])
            .args(["--metrics-addr", &format!("127.0.0.1:{metrics}")])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        Self { child, metrics }
    }

    /// `GET /metrics`, the value of the series `name` (with its labels), 0 if absent.
    fn metric(&self, name: &str) -> f64 {
        let mut stream = TcpStream::connect(("127.0.0.1", self.metrics)).unwrap();
        write!(stream, "GET /metrics HTTP/1.0\r\nHost: x\r\n\r\n").unwrap();
        let mut text = String::new();
        stream.read_to_string(&mut text).unwrap();
        text.lines()
            .find_map(|l| l.strip_prefix(name).and_then(|rest| rest.strip_prefix(' ')))
            .map(|v| v.trim().parse().unwrap())
            .unwrap_or(0.0)
    }

    /// The largest resident set of the process so far (bytes).
    fn peak_rss(&self) -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).unwrap();
        let kb: u64 = status
            .lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .map(|v| v.trim().trim_end_matches("kB").trim().parse().unwrap())
            .unwrap();
        kb * 1024
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A message the test client received.
#[derive(Debug, Clone)]
struct Received {
    topic: String,
    payload: Vec<u8>,
}

impl Received {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.payload).unwrap()
    }
}

/// The plant's side: publishes chunks, hears everything under `plant/`; resubscribes on every
/// reconnect (the broker may restart).
struct Plant {
    client: AsyncClient,
    rx: mpsc::UnboundedReceiver<Received>,
}

impl Plant {
    async fn connect(broker: &Broker) -> Self {
        let mut options = MqttOptions::new(format!("plant-test-{}", std::process::id()), "127.0.0.1", broker.port);
        options.set_keep_alive(Duration::from_secs(5));
        options.set_max_packet_size(64 << 20, 64 << 20);
        let (client, mut eventloop) = AsyncClient::new(options, 20_000);
        let (tx, rx) = mpsc::unbounded_channel();
        let resubscribe = client.clone();
        tokio::spawn(async move {
            loop {
                match eventloop.poll().await {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        let c = resubscribe.clone();
                        tokio::spawn(async move { c.subscribe("plant/#", QoS::AtLeastOnce).await });
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) => {
                        let _ = tx.send(Received { topic: p.topic.clone(), payload: p.payload.to_vec() });
                    }
                    Ok(_) => {}
                    Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
                }
            }
        });
        Self { client, rx }
    }

    async fn publish(&self, payload: Vec<u8>) {
        self.client.publish("plant/measured", QoS::AtLeastOnce, false, payload).await.unwrap();
    }

    /// The next message on `topic` (others are kept in `seen`), within `within`.
    async fn next_on(&mut self, topic: &str, within: Duration, seen: &mut Vec<Received>) -> Received {
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let m = tokio::time::timeout_at(deadline, self.rx.recv())
                .await
                .unwrap_or_else(|_| panic!("nothing on {topic} within {within:?}; before: {:?}", summary(seen)))
                .unwrap();
            if m.topic == topic {
                return m;
            }
            seen.push(m);
        }
    }

    /// Wait for `status` on `plant/status`.
    async fn wait_status(&mut self, status: &str, within: Duration) {
        let mut seen = Vec::new();
        loop {
            if self.next_on("plant/status", within, &mut seen).await.payload == status.as_bytes() {
                return;
            }
        }
    }

    /// Messages until `done` says the last has arrived, within `within`.
    async fn collect(&mut self, within: Duration, mut done: impl FnMut(&[Received]) -> bool) -> Vec<Received> {
        let deadline = tokio::time::Instant::now() + within;
        let mut all = Vec::new();
        while !done(&all) {
            match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(m)) => all.push(m),
                _ => panic!("incomplete after {within:?}: {:?}", summary(&all)),
            }
        }
        all
    }
}

fn summary(messages: &[Received]) -> Vec<String> {
    messages
        .iter()
        .rev()
        .take(8)
        .map(|m| format!("{}: {:.200}", m.topic, String::from_utf8_lossy(&m.payload)))
        .collect()
}

/// How many of `messages` are on `topic` (without parsing them: `collect` asks after each one).
fn count_on(messages: &[Received], topic: &str) -> usize {
    messages.iter().filter(|m| m.topic == topic).count()
}

fn on<'a>(messages: &'a [Received], topic: &'a str) -> impl Iterator<Item = Value> + 'a {
    messages.iter().filter(move |m| m.topic == topic).map(Received::json)
}

/// A test's broker, its bridge (with `config` and the `extra` flags) and the plant's client,
/// once the bridge says `online`.
struct Rig {
    dir: PathBuf,
    broker: Broker,
    bridge: Bridge,
    plant: Plant,
}

async fn rig(name: &str, config: &Value, extra: &[&str]) -> Rig {
    let dir = scratch(name);
    let broker = Broker::start(&dir);
    let bridge = Bridge::start(&broker, &dir, config, extra);
    let mut plant = Plant::connect(&broker).await;
    plant.wait_status("online", PATIENCE).await;
    Rig { dir, broker, bridge, plant }
}

/// The example's configuration (its design and chamber) and its measurements.
fn example() -> (Value, Value) {
    let request: Value = serde_json::from_str(EXAMPLE).unwrap();
    let config = json!({"design": request["design"], "crushing": request["crushing"]});
    (config, request["measured"].clone())
}

/// Samples `range` of `measured` as the chunk `seq`, each length shifted by `shift` (m) and the
/// times by `dt` (s); without forces unless `forces`.
fn chunk(measured: &Value, seq: u64, range: std::ops::Range<usize>, dt: f64, shift: f64, forces: bool) -> Vec<u8> {
    let t: Vec<f64> =
        measured["t"].as_array().unwrap()[range.clone()].iter().map(|t| t.as_f64().unwrap() + dt).collect();
    let legs: Vec<Value> = measured["legs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|leg| {
            let cut = |name: &str| -> Vec<f64> {
                leg[name].as_array().unwrap()[range.clone()].iter().map(|v| v.as_f64().unwrap()).collect()
            };
            let length: Vec<f64> = cut("length").iter().map(|l| l + shift).collect();
            if forces {
                json!({"length": length, "force": cut("force")})
            } else {
                json!({"length": length})
            }
        })
        .collect();
    json!({"seq": seq, "t": t, "legs": legs}).to_string().into_bytes()
}

/// The example's chunk `k` of [`CHUNK`] samples, with forces.
fn example_chunk(measured: &Value, k: usize) -> Vec<u8> {
    let n = measured["t"].as_array().unwrap().len();
    chunk(measured, k as u64, k * CHUNK..((k + 1) * CHUNK).min(n), 0.0, 0.0, true)
}

fn chunks_of_example(measured: &Value) -> usize {
    measured["t"].as_array().unwrap().len().div_ceil(CHUNK)
}

fn column(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Chunks of 100 samples of the example: the states' poses are the batch answer's within 1e-9 m
/// (the estimator is bit for bit the same), and the 20 kN spike is exactly one message on
/// `P/events`; a metrics scrape names every series of the issue.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs mosquitto (apt-get install mosquitto); CI runs it"]
async fn bridge_states_equal_the_batch_answer() {
    let (config, measured) = example();
    let Rig { dir: _dir, broker: _broker, bridge, mut plant } = rig("batch", &config, &[]).await;
    let count = chunks_of_example(&measured);
    for k in 0..count {
        plant.publish(example_chunk(&measured, k)).await;
    }
    let all = plant.collect(PATIENCE, |m| count_on(m, "plant/state") == count).await;
    let states: Vec<Value> = on(&all, "plant/state").collect();
    let request: MonitorRequest = serde_json::from_str(EXAMPLE).unwrap();
    let batch = analysis::monitor(&request, &IgnoredFields::default(), &Limits::default()).unwrap();
    let batch = serde_json::to_value(&batch).unwrap();
    let mut worst: f64 = 0.0;
    for axis in ["x", "y", "z"] {
        let stream: Vec<f64> = states.iter().flat_map(|s| column(&s["pose"][axis])).collect();
        let whole = column(&batch["pose"][axis]);
        assert_eq!(stream.len(), whole.len(), "samples of pose.{axis}");
        worst = stream.iter().zip(&whole).map(|(a, b)| (a - b).abs()).fold(worst, f64::max);
    }
    assert!(worst <= POSE_TOLERANCE, "largest pose difference {worst:e} m");
    for (k, s) in states.iter().enumerate() {
        assert_eq!(s["seq"], k as u64);
        assert_eq!(s["missing_chunks"], 0);
        assert!(s["css_trend"]["window_hours"].is_number(), "{}", s["css_trend"]);
    }
    // The last state has seen every chunk: its events total is the batch's.
    assert_eq!(states[count - 1]["summary"]["events"], batch["summary"]["events"]);
    // Each event is also alone on P/events; the stream's events arrive within the states'.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut settle = Vec::new();
    while let Ok(m) = plant.rx.try_recv() {
        settle.push(m);
    }
    let events: Vec<Value> = on(&all, "plant/events").chain(on(&settle, "plant/events")).collect();
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(events[0]["kind"], "force_spike");
    assert_eq!(events[0]["leg"], 2);
    assert!(events[0]["seq"].is_u64());
    assert_eq!(bridge.metric("crusher_bridge_chunks_total{outcome=\"answered\"}"), count as f64);
    assert_eq!(bridge.metric("crusher_bridge_events_total{kind=\"force_spike\"}"), 1.0);
    assert_eq!(bridge.metric("crusher_bridge_connected"), 1.0);
    let css = bridge.metric("crusher_bridge_css_meters");
    let last_css = column(&states[count - 1]["css"]).into_iter().fold(f64::INFINITY, f64::min);
    assert!((css - last_css).abs() <= 1e-12 * last_css.abs(), "{css} vs {last_css}");
    assert!(bridge.metric("crusher_bridge_crushing_force_newtons{stat=\"max\"}") > 0.0);
}

/// A redelivered `seq` gives no second state; a skipped one gives `missing_chunks: 1` and
/// `stream_restarted` on the next; a lower one is refused on `P/errors` as `out_of_order`; `seq`
/// 0 after others starts a new stream; a chunk that cannot be analysed is a problem with its `seq`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs mosquitto (apt-get install mosquitto); CI runs it"]
async fn bridge_sequence_rules() {
    let (config, measured) = example();
    let Rig { dir: _dir, broker: _broker, bridge, mut plant } = rig("sequence", &config, &[]).await;
    for k in [0, 1, 1, 2, 4] {
        plant.publish(example_chunk(&measured, k)).await;
    }
    plant.publish(example_chunk(&measured, 3)).await; // lower than 4: out of order
    plant.publish(br#"{"seq": 5, "t": [1.0], "legs": []}"#.to_vec()).await; // not six legs
    let all = plant.collect(PATIENCE, |m| count_on(m, "plant/errors") == 2).await;
    let seqs: Vec<u64> = on(&all, "plant/state").map(|s| s["seq"].as_u64().unwrap()).collect();
    assert_eq!(seqs, [0, 1, 2, 4]);
    let states: Vec<Value> = on(&all, "plant/state").collect();
    assert_eq!(states[2]["missing_chunks"], 0);
    assert_eq!(states[3]["missing_chunks"], 1);
    let restarted = |s: &Value| s["warnings"].as_array().unwrap().iter().any(|w| w["code"] == "stream_restarted");
    assert!(!restarted(&states[2]) && restarted(&states[3]), "{}", states[3]["warnings"]);
    let errors: Vec<Value> = on(&all, "plant/errors").collect();
    assert_eq!((errors[0]["seq"].as_u64(), errors[0]["code"].as_str()), (Some(3), Some("out_of_order")));
    assert_eq!((errors[1]["seq"].as_u64(), errors[1]["field"].as_str()), (Some(5), Some("legs")));
    assert_eq!(errors[1]["status"], 422);
    assert_eq!(bridge.metric("crusher_bridge_chunks_total{outcome=\"duplicate\"}"), 1.0);
    assert_eq!(bridge.metric("crusher_bridge_chunks_total{outcome=\"refused\"}"), 2.0);
    assert_eq!(bridge.metric("crusher_bridge_missing_chunks_total"), 1.0);
    // seq 0 again: a new stream, answered from a fresh estimator (its first samples warm up).
    plant.publish(example_chunk(&measured, 0)).await;
    let next = plant.next_on("plant/state", PATIENCE, &mut Vec::new()).await.json();
    assert_eq!((next["seq"].as_u64(), next["missing_chunks"].as_u64()), (Some(0), Some(0)));
    assert_eq!(next["pose"], states[0]["pose"]);
}

/// The broker restarted mid-stream (no persistence): `online` again, and every chunk published
/// after that answered, in order, within 10 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs mosquitto (apt-get install mosquitto); CI runs it"]
async fn bridge_survives_a_broker_restart() {
    let (config, measured) = example();
    let Rig { dir: _dir, broker, bridge: _bridge, mut plant } = rig("restart", &config, &[]).await;
    for k in 0..3 {
        plant.publish(example_chunk(&measured, k)).await;
    }
    plant.collect(PATIENCE, |m| count_on(m, "plant/state") == 3).await;
    let broker = broker.restart();
    // The bridge (back-off ≤ 2 s) and this client reconnect; the bridge says `online` again.
    plant.wait_status("online", PATIENCE).await;
    let start = Instant::now();
    let count = chunks_of_example(&measured);
    for k in 3..count {
        plant.publish(example_chunk(&measured, k)).await;
    }
    let all = plant.collect(PATIENCE, |m| count_on(m, "plant/state") == count - 3).await;
    let elapsed = start.elapsed();
    let seqs: Vec<u64> = on(&all, "plant/state").map(|s| s["seq"].as_u64().unwrap()).collect();
    assert_eq!(seqs, (3..count as u64).collect::<Vec<_>>());
    assert!(elapsed <= AFTER_RESTART, "answered in {elapsed:?}");
    drop(broker);
}

/// SIGKILL: the broker publishes the retained `offline` will at once (the socket closes; the
/// issue allows 1.5 × keep-alive); SIGTERM: the bridge publishes `offline` itself and exits 0.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs mosquitto (apt-get install mosquitto); CI runs it"]
async fn bridge_goes_offline_when_killed_or_stopped() {
    let (config, _) = example();
    let keep_alive = 4;
    let Rig { dir, broker, mut bridge, mut plant } =
        rig("offline", &config, &["--keep-alive", &keep_alive.to_string()]).await;
    signal(&bridge.child, libc::SIGKILL);
    let start = Instant::now();
    plant.wait_status("offline", PATIENCE).await;
    let elapsed = start.elapsed();
    assert!(elapsed.as_secs_f64() <= 1.5 * keep_alive as f64, "offline after {elapsed:?}");
    let _ = bridge.child.wait();
    let mut bridge = Bridge::start(&broker, &dir, &config, &[]);
    plant.wait_status("online", PATIENCE).await;
    signal(&bridge.child, libc::SIGTERM);
    plant.wait_status("offline", PATIENCE).await;
    assert_eq!(bridge.child.wait().unwrap().code(), Some(0));
}

/// 10,000 one-sample chunks as fast as the client publishes: every chunk answered or counted
/// dropped, none answered twice, the resident set bounded.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs mosquitto (apt-get install mosquitto); CI runs it"]
async fn bridge_flood_is_bounded() {
    const FLOOD: usize = 10_000;
    /// The bridge's peak resident set under the flood (bytes): its queue holds at most 64
    /// chunks here; the process is some 20 MB at rest.
    const MAX_RSS: u64 = 200 << 20;
    let (config, measured) = example();
    let Rig { dir: _dir, broker: _broker, bridge, mut plant } =
        rig("flood", &config, &["--max-queued-chunks", "64"]).await;
    let n = measured["t"].as_array().unwrap().len();
    let step = measured["t"][1].as_f64().unwrap();
    for k in 0..FLOOD {
        // Sample k mod n of the example at time k·step: one continuing stream.
        let i = k % n;
        let dt = k as f64 * step - measured["t"][i].as_f64().unwrap();
        plant.publish(chunk(&measured, k as u64, i..i + 1, dt, 0.0, true)).await;
    }
    let deadline = Instant::now() + Duration::from_secs(600);
    let (answered, dropped) = loop {
        let answered = bridge.metric("crusher_bridge_chunks_total{outcome=\"answered\"}");
        let dropped = bridge.metric("crusher_bridge_chunks_total{outcome=\"dropped\"}");
        if answered + dropped >= FLOOD as f64 || Instant::now() > deadline {
            break (answered as usize, dropped as usize);
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(answered + dropped, FLOOD, "answered {answered}, dropped {dropped}");
    let all = plant.collect(PATIENCE, |m| count_on(m, "plant/state") == answered).await;
    let mut seen = HashSet::new();
    for s in on(&all, "plant/state") {
        assert!(seen.insert(s["seq"].as_u64().unwrap()), "seq {} answered twice", s["seq"]);
    }
    let rss = bridge.peak_rss();
    eprintln!("flood: {answered} answered, {dropped} dropped, peak RSS {} MiB", rss >> 20);
    assert!(rss <= MAX_RSS, "peak RSS {rss} bytes");
}

/// A drifting setting: the example's lengths shifted by a slow ramp, one chunk every 5 min of
/// `t`: the trend's slope is within 5 % of a straight-line fit of the states' own smallest CSS,
/// and `hours_to_limit` within 5 % of that line's hours to the limit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs mosquitto (apt-get install mosquitto); CI runs it"]
async fn bridge_trend_follows_a_drifting_setting() {
    const CHUNKS: usize = 30;
    const SPACING: f64 = 300.0; // s of `t` between chunks
    const RAMP: f64 = 2e-3 / (CHUNKS as f64 * SPACING); // m of leg length per s: 2 mm over the run
    const TOLERANCE: f64 = 0.05; // the issue's target
    let (mut config, measured) = example();
    let n = measured["t"].as_array().unwrap().len();
    // The limit: as far beyond the last chunk's CSS as the run moves it (from the engine alone).
    let batch_css = |shift: f64| {
        let mut request: Value = serde_json::from_str(EXAMPLE).unwrap();
        for leg in request["measured"]["legs"].as_array_mut().unwrap() {
            leg["length"] = json!(column(&leg["length"]).iter().map(|l| l + shift).collect::<Vec<_>>());
        }
        let request: MonitorRequest = serde_json::from_value(request).unwrap();
        let report = analysis::monitor(&request, &IgnoredFields::default(), &Limits::default()).unwrap();
        report.css.unwrap().into_iter().fold(f64::INFINITY, f64::min)
    };
    let total = RAMP * SPACING * (CHUNKS - 1) as f64;
    let (first, last) = (batch_css(0.0), batch_css(total));
    let limit = last + (last - first);
    config["css_limit"] = json!(limit);
    config["css_trend_window_hours"] = json!(24.0);
    let Rig { dir: _dir, broker: _broker, bridge: _bridge, mut plant } = rig("trend", &config, &[]).await;
    for c in 0..CHUNKS {
        let dt = c as f64 * SPACING;
        plant.publish(chunk(&measured, c as u64, 0..n, dt, RAMP * dt, false)).await;
    }
    let all = plant.collect(PATIENCE, |m| count_on(m, "plant/state") == CHUNKS).await;
    let states: Vec<Value> = on(&all, "plant/state").collect();
    // The states' own smallest CSS and its time, and their least-squares line.
    let points: Vec<(f64, f64)> = states
        .iter()
        .map(|s| {
            let (t, css) = (column(&s["t"]), column(&s["css"]));
            let k = (0..css.len()).min_by(|a, b| css[*a].total_cmp(&css[*b])).unwrap();
            (t[k], css[k])
        })
        .collect();
    let m = points.len() as f64;
    let (mt, my) = (points.iter().map(|p| p.0).sum::<f64>() / m, points.iter().map(|p| p.1).sum::<f64>() / m);
    let stt: f64 = points.iter().map(|p| (p.0 - mt).powi(2)).sum();
    let sty: f64 = points.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let slope = sty / stt; // m/s
    let t_last = points[points.len() - 1].0;
    let level = my + slope * (t_last - mt);
    let hours = (limit - level) / (slope * 3600.0);
    let trend = &states[CHUNKS - 1]["css_trend"];
    let got = trend["slope"].as_f64().unwrap();
    assert!(
        ((got - slope * 3600.0) / (slope * 3600.0)).abs() <= TOLERANCE,
        "slope {got} m/h vs the fit's {} m/h",
        slope * 3600.0
    );
    let got = trend["hours_to_limit"].as_f64().unwrap();
    assert!(((got - hours) / hours).abs() <= TOLERANCE, "hours_to_limit {got} vs the fit's {hours}");
    assert!(hours > 1.0, "the limit lies ahead: {hours} h");
}

/// The Kubernetes overlay's stream configuration (deploy/overlays/bridge/stream.json) is one the
/// bridge accepts whole: its design and chamber are the monitor example's, no field unread.
#[test]
fn the_deployed_stream_configuration_is_accepted_whole() {
    let bytes = include_bytes!("../../deploy/overlays/bridge/stream.json");
    let setup = crusher_cycle::bridge::setup::BridgeSetup::parse(bytes).expect("a valid --config file");
    assert_eq!(setup.ignored, IgnoredFields::default(), "every field is read");
    let example: Value = serde_json::from_str(EXAMPLE).unwrap();
    let stream: Value = serde_json::from_slice(bytes).unwrap();
    assert_eq!(stream["design"], example["design"]);
    assert_eq!(stream["crushing"], example["crushing"]);
}
