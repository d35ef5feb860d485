//! Issue 13: a summary-only cycle runs in constant memory. The engine keeps a few blocks of the
//! grid in flight (4,096 samples each) and the series the answer returns, so 200,001 samples
//! cost no more than 40,960. (A test of a bound, not of speed: peak resident memory is
//! deterministic enough to assert.) The long run is measured against the 40,960-sample run of
//! the same binary in the same test, so the binary's own size (dependencies, debug info) cancels
//! out. The child runs on one CPU (its affinity is set before it starts, so the engine sees one
//! core and computes the blocks in turn): with a second thread, how many blocks wait for their
//! turn depends on the schedule, and over the long run's 49 blocks the worst schedule is met
//! more often than over ten (a failure by 0.1 MB above the bound, 2026-12-21).

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};

use crusher_cycle::api::routes::PAPER_EXAMPLE;
use serde_json::{json, Value};

/// What 200,001 samples may add to the peak resident set of a 40,960-sample run (MB): the
/// allocator's slack; a series kept over the grid would add ≥ 159,041 × 8 B = 1.3 MB per column.
const GROWTH_LIMIT_MB: f64 = 1.0;

/// Runs the paper example over `samples` samples at 10 ms, summary and energy only, through
/// `crusher-cycle run`, checks the answer covers the span, and gives that child's own peak
/// resident set (MB, `wait4`'s rusage).
// The child is reaped by `wait4` (for its own rusage), which std's `Child` cannot see.
#[allow(clippy::zombie_processes)]
fn run_summary_only(samples: usize) -> f64 {
    let mut request: Value = serde_json::from_str(PAPER_EXAMPLE).expect("example parses");
    let end = 0.01 * (samples - 1) as f64;
    request["time"] = json!({"start": 0.0, "end": end, "step": 0.01});
    request["output"] = json!({"fields": ["summary", "energy"]});
    let dir = std::env::temp_dir().join(format!("crusher-cycle-memory-{}-{samples}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let input = dir.join("summary_only.json");
    std::fs::write(&input, serde_json::to_vec(&request).expect("serialises")).expect("written");
    let mut command = Command::new(env!("CARGO_BIN_EXE_crusher-cycle"));
    command.args(["run", "--input"]).arg(&input).stdout(Stdio::piped());
    // SAFETY: between fork and exec the closure only calls sched_getaffinity/sched_setaffinity
    // on stack memory (async-signal-safe, no allocation).
    unsafe { command.pre_exec(pin_to_one_cpu) };
    let mut child = command.stderr(Stdio::inherit()).spawn().expect("the CLI runs");
    let mut stdout = Vec::new();
    child.stdout.take().expect("piped").read_to_end(&mut stdout).expect("answer read");
    let mut status = 0;
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: wait4 writes the status and a whole `rusage` into the pointers it is given; the
    // child is ours and not yet waited for.
    let usage = unsafe {
        assert_eq!(libc::wait4(child.id() as libc::pid_t, &mut status, 0, usage.as_mut_ptr()), child.id() as i32);
        usage.assume_init()
    };
    std::fs::remove_dir_all(&dir).ok();
    assert!(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "wait status {status}");
    let answer: Value = serde_json::from_slice(&stdout).expect("JSON answer");
    assert!(answer.get("t").is_none() && answer["summary"]["force_peak_abs"].is_number());
    assert!(answer["energy"]["integrated_time"].as_f64().unwrap() > 0.999 * end);
    // Linux reports ru_maxrss in KiB.
    usage.ru_maxrss as f64 * 1024.0 / 1e6
}

/// Restrict this (child) process to the first CPU it may run on.
fn pin_to_one_cpu() -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is an empty set; the calls get its exact size.
    unsafe {
        let mut allowed: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut allowed) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let first = (0..libc::CPU_SETSIZE as usize).find(|&c| libc::CPU_ISSET(c, &allowed)).unwrap_or(0);
        let mut one: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(first, &mut one);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &one) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// The least peak of three runs: the allocator's slack moves a run's peak by a few hundred kB,
/// the least is the run's need.
fn least_peak_mb(samples: usize) -> f64 {
    (0..3).map(|_| run_summary_only(samples)).fold(f64::INFINITY, f64::min)
}

#[test]
fn summary_only_200001_sample_run_peaks_as_40960_samples() {
    let short = least_peak_mb(40_960);
    let long = least_peak_mb(200_001);
    eprintln!("summary-only run: least peak resident {short:.1} MB at 40,960 samples, {long:.1} MB at 200,001");
    assert!(
        long <= short + GROWTH_LIMIT_MB,
        "200,001 samples peak at {long:.1} MB, {:.1} MB above 40,960 samples'",
        long - short
    );
}
