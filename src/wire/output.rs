//! Response shaping (`output` of a cycle request), decided before anything is computed: the
//! engine keeps only what an answer returns ([`OutputSpec`]: every k-th sample of the selected
//! series, the selected summaries and reports) and its report leaves out the rest. Summaries and
//! energies always cover every sample.

use std::sync::{Mutex, PoisonError};

use serde::Serialize;

use super::problem::RequestError;
use super::OutputDto;
use crate::engine::OutputSpec;
use crate::model::validation::ValidationError;

/// Top-level fields of a `/v1/kinematics` answer, in order.
pub const KINEMATICS_FIELDS: &[&str] = &["t", "pose", "legs", "jacobian_condition", "summary"];
/// Top-level fields of a `/v1/dynamics` answer, in order.
pub const DYNAMICS_FIELDS: &[&str] =
    &["t", "pose", "legs", "jacobian_condition", "force_valid", "power", "energy", "summary"];
/// Top-level fields of a `/v1/cycle` answer, in order.
pub const CYCLE_FIELDS: &[&str] = &[
    "t",
    "pose",
    "legs",
    "jacobian_condition",
    "force_valid",
    "power",
    "power_no_load",
    "crushing_wrench",
    "energy",
    "summary",
    "size_reduction",
    "chamber",
];

/// Upper bounds of the JSON bytes per returned sample with every series (the golden answers of
/// the examples: 505–529 B kinematics, 755–782 B dynamics, 759–1165 B cycle, plus a margin for
/// longer numbers): the answer-size estimates of the analyses and of sweeps.
pub const KINEMATICS_BYTES_PER_SAMPLE: usize = 650;
pub const DYNAMICS_BYTES_PER_SAMPLE: usize = 950;
pub const CYCLE_BYTES_PER_SAMPLE: usize = 1400;

/// Fields of a `/v1/cycle` answer that hold a value per (kept) sample.
pub const CYCLE_SERIES_FIELDS: &[&str] =
    &["t", "pose", "legs", "jacobian_condition", "force_valid", "power", "power_no_load", "crushing_wrench"];

/// What `output` asks of an answer with the top-level fields `known`: the fields named by
/// `output.fields` (all by default), the series decimated to every `output.every`-th sample. A
/// name that is not one of `known` is a 422 naming `output.fields[i]` and listing the valid ones.
pub fn output_spec(output: Option<&OutputDto>, known: &[&str]) -> Result<OutputSpec, RequestError> {
    let Some(output) = output else { return Ok(OutputSpec::ALL) };
    let fields = output.fields.as_deref();
    if let Some((i, unknown)) = fields.iter().copied().flatten().enumerate().find(|(_, f)| !known.contains(&f.as_str()))
    {
        return Err(ValidationError::new(
            format!("output.fields[{i}]"),
            format!("`{unknown}` is not a field of this response; choose from {}", known.join(", ")),
        )
        .into());
    }
    let wants = |key: &str| fields.is_none_or(|f| f.iter().any(|name| name == key));
    Ok(OutputSpec {
        every: output.every.max(1),
        t: wants("t"),
        pose: wants("pose"),
        legs: wants("legs"),
        jacobian_condition: wants("jacobian_condition"),
        force_valid: wants("force_valid"),
        power: wants("power"),
        power_no_load: wants("power_no_load"),
        crushing_wrench: wants("crushing_wrench"),
        summary: wants("summary"),
        energy: wants("energy"),
        size_reduction: wants("size_reduction"),
        chamber: wants("chamber"),
    })
}

/// A response as JSON bytes (compact, or indented for people), in a buffer kept from an earlier
/// answer when there is one (give it back with [`recycle`]).
pub fn to_json<T: Serialize + ?Sized>(value: &T, pretty: bool) -> Result<Vec<u8>, RequestError> {
    let mut bytes = KEPT.lock().unwrap_or_else(PoisonError::into_inner).pop().unwrap_or_default();
    let written =
        if pretty { serde_json::to_writer_pretty(&mut bytes, value) } else { serde_json::to_writer(&mut bytes, value) };
    written.map_err(|e| RequestError::Internal(format!("serialising the response: {e}")))?;
    Ok(bytes)
}

/// Response buffers kept for the next answers. A full cycle's answer (1.5 MB) is above glibc's
/// mapping threshold (1 MiB, server.rs), so a new buffer is a fresh mapping whose page faults
/// cost a quarter of the full-cycle throughput (docs/PERFORMANCE.md). Bounded: at most
/// [`KEPT_BUFFERS`] of at most [`KEPT_CAPACITY`] bytes, and [`release_kept_buffers`] frees them
/// (the server does so every few seconds, so an idle server holds none).
static KEPT: Mutex<Vec<Vec<u8>>> = Mutex::new(Vec::new());
/// Most buffers kept (the default `--max-concurrent`).
const KEPT_BUFFERS: usize = 4;
/// Buffers from this capacity are kept (smaller ones cost little to allocate).
const KEPT_FROM: usize = 256 << 10;
/// Buffers up to this capacity are kept.
const KEPT_CAPACITY: usize = 4 << 20;

/// An answer's buffer, sent: kept for a later [`to_json`] when there is room.
pub fn recycle(mut bytes: Vec<u8>) {
    if (KEPT_FROM..=KEPT_CAPACITY).contains(&bytes.capacity()) {
        let mut kept = KEPT.lock().unwrap_or_else(PoisonError::into_inner);
        if kept.len() < KEPT_BUFFERS {
            bytes.clear();
            kept.push(bytes);
        }
    }
}

/// Free the kept buffers.
pub fn release_kept_buffers() {
    let released = std::mem::take(&mut *KEPT.lock().unwrap_or_else(PoisonError::into_inner));
    drop(released);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recycled buffer starts empty: the answer is serde_json's, byte for byte; the kept
    /// buffers stay within their bounds.
    #[test]
    fn recycled_buffers_give_the_same_json_and_stay_bounded() {
        let value = serde_json::json!({ "t": (0..1000).map(|k| k as f64 * 0.1).collect::<Vec<_>>(), "name": "x" });
        for _ in 0..2 * KEPT_BUFFERS {
            let mut dirty = Vec::with_capacity(KEPT_FROM);
            dirty.extend_from_slice(b"stale bytes of an earlier answer");
            recycle(dirty);
        }
        recycle(Vec::with_capacity(KEPT_CAPACITY + 1));
        {
            let kept = KEPT.lock().unwrap();
            assert!(kept.len() <= KEPT_BUFFERS);
            assert!(kept.iter().all(|b| b.is_empty() && b.capacity() <= KEPT_CAPACITY));
        }
        assert_eq!(to_json(&value, false).unwrap(), serde_json::to_vec(&value).unwrap());
        assert_eq!(to_json(&value, true).unwrap(), serde_json::to_vec_pretty(&value).unwrap());
        release_kept_buffers();
    }
}
