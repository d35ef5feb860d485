//! JSON request bodies: the field path of shape errors (serde_path_to_error) and the ignored
//! (unknown) fields, counted with the first few paths kept for one `unknown_field` warning.

use serde::de::DeserializeOwned;

use super::problem::{clip, RequestError};
use crate::engine::IgnoredFields;

/// A parsed request body of type `T`, with the fields that were not recognised.
pub struct Parsed<T> {
    pub value: T,
    pub ignored_fields: IgnoredFields,
}

/// Parse JSON bytes into `T`: syntax errors are [`RequestError::MalformedJson`] (400), shape
/// errors [`RequestError::Shape`] (422) with the field path. Shared by the HTTP extractor and
/// the CLI so both report the same errors.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<Parsed<T>, RequestError> {
    let mut ignored_fields = IgnoredFields::default();
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: Result<T, _> = {
        // Paths are formatted only while they are listed: memory stays bounded for any body.
        let mut record = |path: serde_ignored::Path<'_>| ignored_fields.record(|| clip(&path.to_string()));
        let ignoring = serde_ignored::Deserializer::new(&mut de, &mut record);
        serde_path_to_error::deserialize(ignoring)
    };
    let value = value.map_err(|e| {
        // The root has no segments (serde_path_to_error writes it ".").
        let field = if e.path().iter().next().is_none() { String::new() } else { e.path().to_string() };
        let inner = e.into_inner();
        let message = inner.to_string();
        // A number too large for f64 (1e999) is a syntax error to serde_json, but to the user it
        // is a non-finite value at a known field.
        let out_of_range = message.starts_with("number out of range");
        // A fixed-size array given too many items: serde_json reports the unread rest as
        // "trailing characters" at the array's path (too few is a data error already).
        let too_many = message.starts_with("trailing characters") && !field.is_empty();
        match inner.classify() {
            serde_json::error::Category::Data => RequestError::Shape { field, reason: strip_position(&message) },
            serde_json::error::Category::Syntax if out_of_range => RequestError::Shape {
                field,
                reason: "must be a finite number (it overflows a 64-bit float)".to_string(),
            },
            serde_json::error::Category::Syntax if too_many => {
                RequestError::Shape { field, reason: "has too many items for its fixed length".to_string() }
            }
            _ => RequestError::MalformedJson(message),
        }
    })?;
    de.end().map_err(|e| RequestError::MalformedJson(e.to_string()))?;
    Ok(Parsed { value, ignored_fields })
}

/// serde_json appends " at line L column C" to data errors; the field path says more.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}
