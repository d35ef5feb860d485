//! Response shaping (`output` of a cycle request): decimated series and selected fields.
//!
//! The analysis always runs on every sample, so summaries and energies stay exact; shaping only
//! drops what is written. Without `output` the response is serialised directly (the fast path).

use serde::ser::Impossible;
use serde::Serialize;
use serde_json::{Map, Value};

use super::problem::RequestError;
use super::OutputDto;
use crate::model::validation::ValidationError;

/// Top-level response sections that are not time series and are never decimated.
const NOT_SERIES: [&str; 5] = ["summary", "energy", "size_reduction", "chamber", "warnings"];

/// Serialise `response` as JSON bytes, shaped by `output`.
///
/// With `output` set, only the selected top-level sections are converted to a `Value` (the rest
/// are never serialised: a summary-only cycle skips its ~80k series numbers), then decimated.
pub fn render<T: Serialize>(response: &T, output: Option<&OutputDto>, pretty: bool) -> Result<Vec<u8>, RequestError> {
    let Some(output) = output.filter(|o| !o.is_identity()) else {
        return to_bytes(response, pretty);
    };
    let fields = output.fields.as_deref();
    let wanted = |key: &str| fields.is_none_or(|f| f.iter().any(|name| name == key));
    // `t` is also kept when decimating: its length is the sample count.
    let keep = |key: &str| wanted(key) || (output.every > 1 && key == "t");
    let Sections { mut map, known } = response
        .serialize(SectionSerializer { keep: &keep })
        .map_err(|e| RequestError::Internal(format!("serialising the response: {e}")))?;
    if let Some((i, unknown)) = fields.into_iter().flatten().enumerate().find(|(_, f)| !known.contains_key(f.as_str()))
    {
        let known: Vec<&str> = known.keys().map(String::as_str).collect();
        return Err(ValidationError::new(
            format!("output.fields[{i}]"),
            format!("`{unknown}` is not a field of this response; choose from {}", known.join(", ")),
        )
        .into());
    }
    if output.every > 1 {
        let samples = map.get("t").and_then(Value::as_array).map(Vec::len).unwrap_or(0);
        for (key, value) in map.iter_mut() {
            if !NOT_SERIES.contains(&key.as_str()) {
                decimate(value, samples, output.every);
            }
        }
        if !wanted("t") {
            map.remove("t");
        }
    }
    to_bytes(&Value::Object(map), pretty)
}

/// The kept top-level sections as `Value`s, and every top-level name (values `Null`; a `Map`, so
/// listed in the same order as the response object).
struct Sections {
    map: Map<String, Value>,
    known: Map<String, Value>,
}

/// Serialises a struct or map (flattened fields included) into [`Sections`], converting only the
/// fields `keep` accepts.
struct SectionSerializer<'k> {
    keep: &'k dyn Fn(&str) -> bool,
}

/// Collects the fields of one top-level object for [`SectionSerializer`].
struct SectionCollector<'k> {
    keep: &'k dyn Fn(&str) -> bool,
    sections: Sections,
    key: Option<String>,
}

impl SectionCollector<'_> {
    fn field<V: Serialize + ?Sized>(&mut self, key: String, value: &V) -> Result<(), serde_json::Error> {
        if (self.keep)(&key) {
            self.sections.map.insert(key.clone(), serde_json::to_value(value)?);
        }
        self.sections.known.insert(key, Value::Null);
        Ok(())
    }
}

impl serde::ser::SerializeStruct for SectionCollector<'_> {
    type Ok = Sections;
    type Error = serde_json::Error;
    fn serialize_field<V: Serialize + ?Sized>(&mut self, key: &'static str, value: &V) -> Result<(), Self::Error> {
        self.field(key.to_string(), value)
    }
    fn end(self) -> Result<Sections, Self::Error> {
        Ok(self.sections)
    }
}

impl serde::ser::SerializeMap for SectionCollector<'_> {
    type Ok = Sections;
    type Error = serde_json::Error;
    fn serialize_key<K: Serialize + ?Sized>(&mut self, key: &K) -> Result<(), Self::Error> {
        match serde_json::to_value(key)? {
            Value::String(key) => self.key = Some(key),
            _ => return Err(serde::ser::Error::custom("response keys are strings")),
        }
        Ok(())
    }
    fn serialize_value<V: Serialize + ?Sized>(&mut self, value: &V) -> Result<(), Self::Error> {
        let key = self.key.take().ok_or_else(|| serde::ser::Error::custom("a map value without a key"))?;
        self.field(key, value)
    }
    fn end(self) -> Result<Sections, Self::Error> {
        Ok(self.sections)
    }
}

/// The error for anything but an object at the top level.
fn not_an_object<T>() -> Result<T, serde_json::Error> {
    Err(serde::ser::Error::custom("a shaped response is a JSON object"))
}

macro_rules! not_an_object {
    ($($method:ident($($arg:ty),*)),* $(,)?) => {
        $(fn $method(self, $(_: $arg),*) -> Result<Sections, serde_json::Error> { not_an_object() })*
    };
}

impl<'k> serde::Serializer for SectionSerializer<'k> {
    type Ok = Sections;
    type Error = serde_json::Error;
    type SerializeSeq = Impossible<Sections, serde_json::Error>;
    type SerializeTuple = Impossible<Sections, serde_json::Error>;
    type SerializeTupleStruct = Impossible<Sections, serde_json::Error>;
    type SerializeTupleVariant = Impossible<Sections, serde_json::Error>;
    type SerializeMap = SectionCollector<'k>;
    type SerializeStruct = SectionCollector<'k>;
    type SerializeStructVariant = Impossible<Sections, serde_json::Error>;

    not_an_object!(
        serialize_bool(bool),
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_i32(i32),
        serialize_i64(i64),
        serialize_u8(u8),
        serialize_u16(u16),
        serialize_u32(u32),
        serialize_u64(u64),
        serialize_f32(f32),
        serialize_f64(f64),
        serialize_char(char),
        serialize_str(&str),
        serialize_bytes(&[u8]),
        serialize_none(),
        serialize_unit(),
        serialize_unit_struct(&'static str),
        serialize_unit_variant(&'static str, u32, &'static str),
    );

    fn serialize_some<V: Serialize + ?Sized>(self, _: &V) -> Result<Sections, Self::Error> {
        not_an_object()
    }
    fn serialize_newtype_struct<V: Serialize + ?Sized>(self, _: &'static str, _: &V) -> Result<Sections, Self::Error> {
        not_an_object()
    }
    fn serialize_newtype_variant<V: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &V,
    ) -> Result<Sections, Self::Error> {
        not_an_object()
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Self::Error> {
        not_an_object()
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Self::Error> {
        not_an_object()
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, Self::Error> {
        not_an_object()
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Self::Error> {
        not_an_object()
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Self::Error> {
        Ok(self.collector())
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeStruct, Self::Error> {
        Ok(self.collector())
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Self::Error> {
        not_an_object()
    }
}

impl<'k> SectionSerializer<'k> {
    fn collector(self) -> SectionCollector<'k> {
        SectionCollector { keep: self.keep, sections: Sections { map: Map::new(), known: Map::new() }, key: None }
    }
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

fn to_bytes<T: Serialize + ?Sized>(value: &T, pretty: bool) -> Result<Vec<u8>, RequestError> {
    let bytes = if pretty { serde_json::to_vec_pretty(value) } else { serde_json::to_vec(value) };
    bytes.map_err(|e| RequestError::Internal(format!("serialising the response: {e}")))
}
