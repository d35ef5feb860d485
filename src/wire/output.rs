//! Response shaping (`output` of a cycle request), decided before anything is computed: the
//! engine keeps only what an answer returns ([`OutputSpec`]: every k-th sample of the selected
//! series, the selected summaries and reports) and its report leaves out the rest. Summaries and
//! energies always cover every sample.

use std::sync::{Mutex, PoisonError};

use serde::Serialize;

use super::problem::RequestError;
use super::{CrushingDto, OutputDto};
use crate::engine::{Analysis, CrushingInput, CrushingZones, Field, FieldSet, OutputSpec};
use crate::model::chamber::heights::MAX_PROFILE_LEVELS;
use crate::model::chamber::zones::MAX_ZONES as MAX_CHAMBER_ZONES;
use crate::model::comminution::MAX_SIEVES;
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

/// The parts of an answer that grow neither with the samples nor with the crushing section
/// (summary, energy, warnings with their bounded items, the answer's frame): 2–13 kB in the
/// examples, bounded here by 16 KiB. The size reduction and chamber are [`SectionBytes`].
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

/// JSON bytes of the parts of a cycle answer that grow with its `crushing` section rather than
/// with the samples (issue #41): the size reduction (zones × sieves: every zone's distribution,
/// and a warning per zone at most) and the chamber report (its zones' columns, the gap profile).
/// Upper bounds counted from the validated section before anything is computed: a chamber's
/// zones are known only once stacked, so it counts the most a chamber may stack (200).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SectionBytes {
    pub size_reduction: u64,
    pub chamber: u64,
}

/// A warning's JSON (code, message of at most a few formatted numbers, count, items' frame).
const WARNING_BYTES: u64 = 512;
/// The size reduction's warnings that do not come one per zone (quantiles in the pan, the
/// default law's range, the selection law, the frequency).
const SIZE_REDUCTION_WARNINGS: u64 = 8;
/// The chamber report's warnings (falls through, throughput against capacity).
const CHAMBER_WARNINGS: u64 = 4;
/// Keys, brackets and scalars besides the counted arrays (either section: ~1 kB measured).
const SECTION_FRAME_BYTES: u64 = 2048;
/// Keys and brackets of one zone's outcome (`{"retained":[…],"passing":[…],"energy":…}`).
const ZONE_FRAME_BYTES: u64 = 96;
/// Columns of a chamber report's zones (`top` … `fill`).
const CHAMBER_ZONE_COLUMNS: u64 = 17;

impl SectionBytes {
    /// The sections of a cycle with `crushing` (`None`: none).
    pub fn of(crushing: Option<&CrushingInput>) -> Self {
        crushing.map_or_else(Self::default, |c| Self::with_sieves(c, c.classes.sieve_count()))
    }

    /// The sections of `crushing` as a request gives it, with the most sieves a feed may have
    /// when `most_sieves` (an optimiser's variable under `/crushing/feed` may change their
    /// number); zero when it is not a valid section (that cycle is refused before computing).
    pub fn of_dto(crushing: &CrushingDto, most_sieves: bool) -> Self {
        let Ok(c) = crushing.to_model() else { return Self::default() };
        Self::with_sieves(&c, if most_sieves { MAX_SIEVES } else { c.classes.sieve_count() })
    }

    fn with_sieves(crushing: &CrushingInput, sieves: usize) -> Self {
        let (zones, levels) = match &crushing.zones {
            CrushingZones::ByHand(zones) => (zones.len(), None),
            CrushingZones::Chamber(c) => (MAX_CHAMBER_ZONES, Some(c.profile_levels.min(MAX_PROFILE_LEVELS) as u64)),
        };
        Self::bound(zones as u64, sieves as u64, levels)
    }

    /// The bytes of a `/v1/size-reduction` answer of `zones` zones over `sieves` sieves.
    pub fn size_reduction_only(zones: usize, sieves: usize) -> u64 {
        Self::bound(zones as u64, sieves as u64, None).size_reduction
    }

    /// `zones` zones over `sieves` sieves, with a chamber reporting `profile_levels` heights.
    fn bound(zones: u64, sieves: u64, profile_levels: Option<u64>) -> Self {
        let n = sieves;
        // sieves, class sizes, feed and product (retained N+1, passing N), the scalars; each
        // zone's retained and passing, energy, σ, P80, and its E1_k in `energy.per_zone`.
        let numbers = (n + (n + 1) + 2 * (2 * n + 1) + 16).saturating_add(zones.saturating_mul(2 * n + 1 + 3 + 1));
        // Per zone: its frame, a `closed_gap_limited` warning and its number in the items of
        // `outside_calibrated_range`.
        let per_zone = ZONE_FRAME_BYTES + WARNING_BYTES + 8;
        let size_reduction = (numbers.saturating_mul(MAX_NUMBER_BYTES))
            .saturating_add(zones.saturating_mul(per_zone))
            .saturating_add(SIZE_REDUCTION_WARNINGS * WARNING_BYTES + SECTION_FRAME_BYTES);
        let chamber = profile_levels.map_or(0, |levels| {
            let numbers = CHAMBER_ZONE_COLUMNS * zones + 3 * levels + 16;
            numbers * MAX_NUMBER_BYTES + CHAMBER_WARNINGS * WARNING_BYTES + SECTION_FRAME_BYTES
        });
        Self { size_reduction, chamber }
    }

    /// The bytes of the sections `output.fields` asks for in `format` (CSV carries the series
    /// only; Arrow carries the rest as JSON in its metadata).
    pub fn asked(self, output: Option<&OutputDto>, format: Format) -> u64 {
        if format == Format::Csv {
            return 0;
        }
        let asked = asked_fields(output);
        let part = |field, bytes| if asked.contains(field) { bytes } else { 0 };
        part(Field::SizeReduction, self.size_reduction).saturating_add(part(Field::Chamber, self.chamber))
    }

    /// Both sections of `self` and `other` (summed over the points of a sweep).
    pub fn plus(self, other: Self) -> Self {
        Self {
            size_reduction: self.size_reduction.saturating_add(other.size_reduction),
            chamber: self.chamber.saturating_add(other.chamber),
        }
    }

    /// The sections of `count` points like this one.
    pub fn times(self, count: u64) -> Self {
        Self { size_reduction: self.size_reduction.saturating_mul(count), chamber: self.chamber.saturating_mul(count) }
    }
}

/// Refuse, before computing, a JSON answer of `rows` samples of `numbers_per_row` numbers each
/// (forward kinematics' poses and residuals, the monitor's estimated columns) over
/// `max_response_bytes`: a 422 naming `field`, whose samples make it.
pub fn check_rows_size(
    field: &str,
    rows: usize,
    numbers_per_row: u64,
    max_response_bytes: usize,
) -> Result<(), RequestError> {
    let estimate = (rows as u64).saturating_mul(numbers_per_row.saturating_mul(MAX_NUMBER_BYTES));
    let estimate = estimate.saturating_add(FIXED_ANSWER_BYTES as u64);
    if estimate <= max_response_bytes as u64 {
        return Ok(());
    }
    Err(ValidationError::new(
        field,
        format!(
            "the answer would be about {estimate} bytes ({rows} samples of {numbers_per_row} numbers), over the limit \
             of {max_response_bytes} bytes (--max-response-bytes): send fewer samples per request"
        ),
    )
    .into())
}

/// Refuse, before computing, an answer in `format` estimated over `max_response_bytes` (422
/// naming `crushing` when its size reduction and chamber ([`SectionBytes`]) make most of it,
/// else `output.fields` when it names the series, else `time`), and a CSV or Arrow answer
/// without any series (406: those formats carry the series only).
pub fn check_answer_size(
    output: Option<&OutputDto>,
    analysis: Analysis,
    samples: u64,
    sections: SectionBytes,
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
    let series = answer_bytes_as(output, analysis, samples, format);
    let sections = sections.asked(output, format);
    let estimate = series.saturating_add(sections);
    if estimate <= max_response_bytes as u64 {
        return Ok(());
    }
    let over = format!("the answer would be about {estimate} bytes, over the limit of {max_response_bytes} bytes (--max-response-bytes)");
    if sections > series {
        return Err(ValidationError::new(
            "crushing",
            format!(
                "{over}: its size reduction and chamber take about {sections} bytes (every zone's distribution over \
                 the sieves): give fewer zones or sieves, or leave `size_reduction` and `chamber` out of `output.fields`"
            ),
        )
        .into());
    }
    let field = match output.is_some_and(|o| o.fields.is_some()) {
        true => "output.fields",
        false => "time",
    };
    Err(ValidationError::new(
        field,
        format!(
            "{over} ({samples} samples): ask for fewer samples, `output.every` > 1 or fewer series in `output.fields`"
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
