//! The CLI runs the same analysis as the HTTP API and prints the same JSON.

use crate::common;

use std::io::Write;
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_crusher-cycle");
const EXAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/paper_example.json");

#[tokio::test]
async fn run_prints_the_same_json_as_the_endpoint() {
    let output = Command::new(BIN).args(["run", "--input", EXAMPLE]).output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let cli: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let http = common::post_json(common::CLI_ENDPOINT, &common::paper_example()).await;
    assert_eq!(http.status, 200);
    assert_eq!(cli, http.body);
}

#[test]
fn run_reads_stdin_and_reports_bad_input_as_problem_json() {
    let mut child = Command::new(BIN)
        .args(["run", "--input", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(br#"{"design": 1}"#).unwrap();
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(2));
    let problem: serde_json::Value = serde_json::from_slice(&output.stderr).unwrap();
    assert_eq!(problem["status"], 422);
    assert_eq!(problem["field"], "design");
}

#[test]
fn missing_file_is_an_error_not_a_panic() {
    let output = Command::new(BIN).args(["run", "--input", "/nonexistent/request.json"]).output().unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("nonexistent"));
}

#[test]
fn help_explains_the_options() {
    let output = Command::new(BIN).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&output.stdout);
    for word in ["serve", "run", "--addr", "CRUSHER_ADDR", "--max-samples"] {
        assert!(help.contains(word), "--help mentions {word}:\n{help}");
    }
}
