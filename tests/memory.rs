//! Issue 13: a summary-only cycle runs in constant memory. The engine keeps one block of the
//! grid and the series the answer returns, so 200,001 samples cost no more than 8,192.
//! (A test of a bound, not of speed: peak resident memory is deterministic enough to assert.)

use std::process::{Command, Stdio};

use crusher_cycle::api::routes::PAPER_EXAMPLE;
use serde_json::{json, Value};

/// The bound issue 13 sets for a 200,001-sample summary-only `crusher-cycle run` (MB).
const PEAK_RESIDENT_LIMIT_MB: f64 = 16.0;

/// Peak resident set of the largest child process waited for so far (MB).
fn children_peak_resident_mb() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a whole `rusage` into the pointer it is given.
    let usage = unsafe {
        assert_eq!(libc::getrusage(libc::RUSAGE_CHILDREN, usage.as_mut_ptr()), 0);
        usage.assume_init()
    };
    // Linux reports ru_maxrss in KiB.
    usage.ru_maxrss as f64 * 1024.0 / 1e6
}

#[test]
fn summary_only_200001_sample_run_peaks_below_16_mb() {
    let mut request: Value = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    // The paper trajectory over 2000 s at 10 ms: 200,001 samples.
    request["time"] = json!({"start": 0.0, "end": 2000.0, "step": 0.01});
    request["output"] = json!({"fields": ["summary", "energy"]});
    let dir = std::env::temp_dir().join(format!("crusher-cycle-memory-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let input = dir.join("long_summary_only.json");
    std::fs::write(&input, serde_json::to_vec(&request).expect("serialises")).expect("written");
    let output = Command::new(env!("CARGO_BIN_EXE_crusher-cycle"))
        .args(["run", "--input"])
        .arg(&input)
        .stderr(Stdio::inherit())
        .output()
        .expect("the CLI runs");
    std::fs::remove_dir_all(&dir).ok();
    assert!(output.status.success(), "exit {:?}", output.status);
    let answer: Value = serde_json::from_slice(&output.stdout).expect("JSON answer");
    assert!(answer.get("t").is_none() && answer["summary"]["force_peak_abs"].is_number());
    assert!(answer["energy"]["integrated_time"].as_f64().unwrap() > 1999.0);
    let peak = children_peak_resident_mb();
    eprintln!("200,001-sample summary-only run: peak resident {peak:.1} MB");
    assert!(peak <= PEAK_RESIDENT_LIMIT_MB, "peak resident {peak:.1} MB > {PEAK_RESIDENT_LIMIT_MB} MB");
}
