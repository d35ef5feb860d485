//! Response shaping (`output` of a cycle request), decided before anything is computed: the
//! engine keeps only what an answer returns ([`OutputSpec`]: every k-th sample of the selected
//! series, the selected summaries and reports) and its report leaves out the rest. Summaries and
//! energies always cover every sample.

use std::sync::{Mutex, PoisonError};

use serde::Serialize;

use super::problem::RequestError;
use super::OutputDto;
use crate::engine::{Analysis, Field, FieldSet, OutputSpec};
use crate::model::validation::{FieldPath, ValidationError};

/// The longest JSON of one number and its comma: a shortest round-trip f64 such as
/// `-2.2250738585072014e-308,` (25 bytes); `false,` is shorter.
pub const MAX_NUMBER_BYTES: u64 = 25;

/// The formats of a series answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Json,
    Csv,
    Arrow,
}

impl Format {
    pub const ALL: [Format; 3] = [Format::Json, Format::Csv, Format::Arrow];

    /// The media type of the answer.
    pub fn media_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Csv => "text/csv",
            Format::Arrow => "application/vnd.apache.arrow.stream",
        }
    }

    /// The name of `--format` (`json`, `csv`, `arrow`).
    pub fn name(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Csv => "csv",
            Format::Arrow => "arrow",
        }
    }

    pub fn from_name(name: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The most bytes one number of a series takes (the answer-size estimate): a JSON or CSV
    /// number with its separator, or Arrow's 8-byte float (a boolean takes less in each).
    pub fn number_bytes(self) -> u64 {
        match self {
            Format::Json | Format::Csv => MAX_NUMBER_BYTES,
            Format::Arrow => 8,
        }
    }
}
/// The parts of an answer that do not grow with the samples (summary, energy, size reduction,
/// chamber, warnings with their bounded items): 2–13 kB in the examples, bounded here by 16 KiB.
pub const FIXED_ANSWER_BYTES: usize = 16 * 1024;

/// Estimated JSON bytes of an answer with `series` over `samples` samples, shaped by `output`
/// (`output.fields`, `output.every`): the one estimate of every analysis, the CLI and sweeps.
pub fn answer_bytes(output: Option<&OutputDto>, analysis: Analysis, samples: u64) -> u64 {
    answer_bytes_as(output, analysis, samples, Format::Json)
}

/// [`answer_bytes`] in `format`: its bytes per number ([`Format::number_bytes`]).
pub fn answer_bytes_as(output: Option<&OutputDto>, analysis: Analysis, samples: u64, format: Format) -> u64 {
    let every = output.map_or(1, |o| o.every.max(1)) as u64;
    let numbers: u64 = asked_series(output, analysis).map(|(_, n)| n).sum();
    samples
        .div_ceil(every)
        .saturating_mul(numbers.saturating_mul(format.number_bytes()))
        .saturating_add(FIXED_ANSWER_BYTES as u64)
}

/// The series of `analysis` that `output.fields` asks for (all without `fields`).
fn asked_series(output: Option<&OutputDto>, analysis: Analysis) -> impl Iterator<Item = &'static (Field, u64)> {
    let asked = asked_fields(output);
    analysis.series().iter().filter(move |(field, _)| asked.contains(*field))
}

/// The fields `output.fields` names (every field without `fields`; a name that is no field is
/// left out here and refused by [`output_spec`]).
fn asked_fields(output: Option<&OutputDto>) -> FieldSet {
    match output.and_then(|o| o.fields.as_deref()) {
        None => FieldSet::ALL,
        Some(names) => names.iter().filter_map(|n| Field::from_name(n)).fold(FieldSet::EMPTY, FieldSet::with),
    }
}

/// Refuse, before computing, an answer in `format` estimated over `max_response_bytes` (422
/// naming `output.fields` when it names the series, else `time`), and a CSV or Arrow answer
/// without any series (406: those formats carry the series only).
pub fn check_answer_size(
    output: Option<&OutputDto>,
    analysis: Analysis,
    samples: u64,
    max_response_bytes: usize,
    format: Format,
) -> Result<(), RequestError> {
    if format != Format::Json && asked_series(output, analysis).next().is_none() {
        return Err(RequestError::NotAcceptable(format!(
            "`output.fields` asks for no series, and a {} answer carries the series only: ask for one of {}, or for \
             application/json (the summary, energy, size reduction and chamber)",
            format.media_type(),
            analysis.series().iter().map(|(field, _)| field.name()).collect::<Vec<_>>().join(", ")
        )));
    }
    let estimate = answer_bytes_as(output, analysis, samples, format);
    if estimate <= max_response_bytes as u64 {
        return Ok(());
    }
    let field = match output.is_some_and(|o| o.fields.is_some()) {
        true => "output.fields",
        false => "time",
    };
    Err(ValidationError::new(
        field,
        format!(
            "the answer would be about {estimate} bytes ({samples} samples), over the limit of {max_response_bytes} \
             bytes (--max-response-bytes): ask for fewer samples, `output.every` > 1 or fewer series in `output.fields`"
        ),
    )
    .into())
}

/// What `output` asks of an answer of `analysis`: the fields named by `output.fields` (all by
/// default), the series decimated to every `output.every`-th sample. A name that is not one of
/// the analysis' fields is a 422 naming `output.fields[i]` and listing the valid ones.
pub fn output_spec(output: Option<&OutputDto>, analysis: Analysis) -> Result<OutputSpec, RequestError> {
    let Some(output) = output else { return Ok(OutputSpec::ALL) };
    for (i, name) in output.fields.iter().flatten().enumerate() {
        if !Field::from_name(name).is_some_and(|f| analysis.has(f)) {
            let known: Vec<&str> = analysis.fields().iter().map(|f| f.name()).collect();
            return Err(ValidationError::new(
                FieldPath::name("output").then("fields").item(i),
                format!("`{name}` is not a field of this response; choose from {}", known.join(", ")),
            )
            .into());
        }
    }
    Ok(OutputSpec { every: output.every.max(1), fields: asked_fields(Some(output)) })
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
