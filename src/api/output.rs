//! Response shaping (`output` of a cycle request): decimated series and selected fields.
//!
//! The analysis always runs on every sample, so summaries and energies stay exact; shaping only
//! drops what is written. Without `output` the response is serialised directly (the fast path).

use serde::Serialize;
use serde_json::{Map, Value};

use super::dto::OutputDto;
use super::error::ApiError;
use crate::model::validation::ValidationError;

/// Top-level response sections that are not time series and are never decimated.
const NOT_SERIES: [&str; 5] = ["summary", "energy", "size_reduction", "chamber", "warnings"];

/// Serialise `response` as JSON bytes, shaped by `output`.
pub fn render<T: Serialize>(response: &T, output: Option<&OutputDto>, pretty: bool) -> Result<Vec<u8>, ApiError> {
    let Some(output) = output.filter(|o| !o.is_identity()) else {
        return to_bytes(response, pretty);
    };
    let value = serde_json::to_value(response).map_err(|e| ApiError::Internal(format!("serialising the response: {e}")))?;
    let Value::Object(mut map) = value else {
        return Err(ApiError::Internal("a cycle response is a JSON object".to_string()));
    };
    if output.every > 1 {
        let samples = map.get("t").and_then(Value::as_array).map(Vec::len).unwrap_or(0);
        for (key, value) in map.iter_mut() {
            if !NOT_SERIES.contains(&key.as_str()) {
                decimate(value, samples, output.every);
            }
        }
    }
    if let Some(fields) = &output.fields {
        map = select(map, fields)?;
    }
    to_bytes(&Value::Object(map), pretty)
}

/// Keep every `every`-th element (the first, then every k-th) of each array of `samples` elements.
fn decimate(value: &mut Value, samples: usize, every: usize) {
    match value {
        Value::Array(items) if items.len() == samples => {
            let kept: Vec<Value> = std::mem::take(items).into_iter().step_by(every).collect();
            *items = kept;
        }
        Value::Array(items) => items.iter_mut().for_each(|v| decimate(v, samples, every)),
        Value::Object(map) => map.values_mut().for_each(|v| decimate(v, samples, every)),
        _ => {}
    }
}

/// The requested top-level fields, in response order; an unknown name is a 422 listing the valid ones.
fn select(map: Map<String, Value>, fields: &[String]) -> Result<Map<String, Value>, ApiError> {
    if let Some((i, unknown)) = fields.iter().enumerate().find(|(_, f)| !map.contains_key(f.as_str())) {
        let known: Vec<&str> = map.keys().map(String::as_str).collect();
        return Err(ValidationError::new(
            format!("output.fields[{i}]"),
            format!("`{unknown}` is not a field of this response; choose from {}", known.join(", ")),
        )
        .into());
    }
    Ok(map.into_iter().filter(|(k, _)| fields.iter().any(|f| f == k)).collect())
}

fn to_bytes<T: Serialize + ?Sized>(value: &T, pretty: bool) -> Result<Vec<u8>, ApiError> {
    let bytes = if pretty { serde_json::to_vec_pretty(value) } else { serde_json::to_vec(value) };
    bytes.map_err(|e| ApiError::Internal(format!("serialising the response: {e}")))
}
