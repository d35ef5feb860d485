//! Response shaping (`output` of a cycle request), decided before anything is computed: the
//! engine keeps only the series a response returns ([`SeriesSpec`]: every k-th sample of the
//! selected columns) and the response leaves out the fields `output.fields` does not name.
//! Summaries and energies always cover every sample.

use serde::Serialize;

use super::problem::RequestError;
use super::OutputDto;
use crate::engine::SeriesSpec;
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

/// What a response returns: the fields named by `output.fields` (all by default), the series
/// decimated to every `output.every`-th sample.
#[derive(Debug, Clone)]
pub struct Shape {
    fields: Option<Vec<String>>,
    every: usize,
}

impl Shape {
    /// Everything, every sample.
    pub const FULL: Shape = Shape { fields: None, every: 1 };

    /// The shape `output` asks of a response with the top-level fields `known`; a name that is
    /// not one of them is a 422 naming `output.fields[i]` and listing the valid ones.
    pub fn new(output: Option<&OutputDto>, known: &[&str]) -> Result<Self, RequestError> {
        let Some(output) = output else { return Ok(Self::FULL) };
        let fields = output.fields.clone();
        if let Some((i, unknown)) = fields.iter().flatten().enumerate().find(|(_, f)| !known.contains(&f.as_str())) {
            return Err(ValidationError::new(
                format!("output.fields[{i}]"),
                format!("`{unknown}` is not a field of this response; choose from {}", known.join(", ")),
            )
            .into());
        }
        Ok(Self { fields, every: output.every.max(1) })
    }

    /// The field `key` is returned.
    pub fn wants(&self, key: &str) -> bool {
        self.fields.as_ref().is_none_or(|f| f.iter().any(|name| name == key))
    }

    /// `value` when the field `key` is returned.
    pub fn keep<T>(&self, key: &str, value: impl FnOnce() -> T) -> Option<T> {
        self.wants(key).then(value)
    }

    /// Keep every `every`-th sample (≥ 1).
    pub fn every(&self) -> usize {
        self.every
    }

    /// The series the engine keeps for this shape.
    pub fn series(&self) -> SeriesSpec {
        SeriesSpec {
            every: self.every,
            t: self.wants("t"),
            pose: self.wants("pose"),
            legs: self.wants("legs"),
            jacobian_condition: self.wants("jacobian_condition"),
            force_valid: self.wants("force_valid"),
            power: self.wants("power"),
            power_no_load: self.wants("power_no_load"),
        }
    }
}

/// A response as JSON bytes (compact, or indented for people).
pub fn to_json<T: Serialize + ?Sized>(value: &T, pretty: bool) -> Result<Vec<u8>, RequestError> {
    let bytes = if pretty { serde_json::to_vec_pretty(value) } else { serde_json::to_vec(value) };
    bytes.map_err(|e| RequestError::Internal(format!("serialising the response: {e}")))
}
