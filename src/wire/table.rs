//! Series answers as tables (issue #35): the columns of a `/v1/kinematics`, `/v1/dynamics` or
//! `/v1/cycle` answer under their JSON names, flattened (`x` … `gamma` for the pose,
//! `leg{i}_{name}` for the legs counted from 1, `{object}_{name}` for the crushing wrench), as
//! CSV (RFC 4180, the JSON answer's shortest round-trip numbers) or as an Arrow IPC stream (one
//! record batch, the rest of the answer as JSON in the schema's metadata).

use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, RecordBatch};
use arrow_ipc::writer::StreamWriter;
use arrow_schema::{DataType, Field, Schema};
use serde::Serialize;
use serde_json::{Map, Value};

use super::output::Format;
use super::problem::RequestError;
use crate::engine::{CycleLeg, CycleReport, DynamicsSeries, ForceColumns, KinematicsSeries, LegDynamics, NoLoadEnergy};
use crate::engine::{LegSeries, PoseSeries, Warning};

/// Key of the Arrow schema's custom metadata holding the answer's parts that are not series.
pub const ARROW_METADATA_KEY: &str = "crusher_cycle";

/// The values of one column, moved out of the answer (no copy).
#[derive(Debug, Clone)]
pub enum ColumnData {
    F64(Vec<f64>),
    Bool(Vec<bool>),
}

impl ColumnData {
    fn len(&self) -> usize {
        match self {
            ColumnData::F64(v) => v.len(),
            ColumnData::Bool(v) => v.len(),
        }
    }
}

/// One column: its flattened name and values.
#[derive(Debug, Clone)]
pub struct Column {
    pub name: String,
    pub data: ColumnData,
}

/// An answer with series: its columns in the JSON answer's order (series the answer leaves out
/// are not columns), moved out of it, and its other parts as a JSON object.
pub trait Table {
    fn take_columns(&mut self) -> Vec<Column>;
    /// The parts that are not series (summary with its warnings, energy, size reduction, chamber).
    fn scalars(&self) -> Result<Map<String, Value>, RequestError>;
}

/// Moves `values` out as a column named `name` when the answer has it.
fn push(columns: &mut Vec<Column>, name: impl Into<String>, values: &mut Vec<f64>) {
    if !values.is_empty() {
        columns.push(Column { name: name.into(), data: ColumnData::F64(std::mem::take(values)) });
    }
}

fn push_pose(columns: &mut Vec<Column>, pose: &mut PoseSeries) {
    for (name, values) in [
        ("x", &mut pose.x),
        ("y", &mut pose.y),
        ("z", &mut pose.z),
        ("alpha", &mut pose.alpha),
        ("beta", &mut pose.beta),
        ("gamma", &mut pose.gamma),
    ] {
        push(columns, name, values);
    }
}

/// A leg's columns under their JSON names.
trait LegColumns {
    fn named(&mut self) -> Vec<(&'static str, &mut Vec<f64>)>;
}

impl LegColumns for LegSeries {
    fn named(&mut self) -> Vec<(&'static str, &mut Vec<f64>)> {
        vec![("length", &mut self.length), ("velocity", &mut self.velocity), ("acceleration", &mut self.acceleration)]
    }
}

impl LegColumns for LegDynamics {
    fn named(&mut self) -> Vec<(&'static str, &mut Vec<f64>)> {
        let mut named = self.kinematics.named();
        named.extend([("force", &mut self.force), ("power", &mut self.power)]);
        named
    }
}

impl LegColumns for CycleLeg {
    fn named(&mut self) -> Vec<(&'static str, &mut Vec<f64>)> {
        let mut named = self.forces.named();
        for (name, values) in [("force_no_load", &mut self.force_no_load), ("power_no_load", &mut self.power_no_load)] {
            if let Some(values) = values {
                named.push((name, values));
            }
        }
        named
    }
}

fn push_legs<L: LegColumns>(columns: &mut Vec<Column>, legs: &mut [L]) {
    for (i, leg) in legs.iter_mut().enumerate() {
        for (name, values) in leg.named() {
            push(columns, format!("leg{}_{name}", i + 1), values);
        }
    }
}

fn push_forces<L: LegColumns>(columns: &mut Vec<Column>, c: &mut ForceColumns<L>) {
    push(columns, "t", &mut c.t);
    push_pose(columns, &mut c.pose);
    push_legs(columns, &mut c.legs);
    push(columns, "jacobian_condition", &mut c.jacobian_condition);
    if !c.force_valid.is_empty() {
        columns.push(Column { name: "force_valid".into(), data: ColumnData::Bool(std::mem::take(&mut c.force_valid)) });
    }
    push(columns, "power", &mut c.power);
}

/// `{key: part}` for the parts present, in order.
fn object<const N: usize>(parts: [(&str, Option<Value>); N]) -> Map<String, Value> {
    parts.into_iter().filter_map(|(key, part)| part.map(|v| (key.to_string(), v))).collect()
}

/// The answer's request-level warnings, when it has any.
fn warnings(warnings: &[Warning]) -> Result<Option<Value>, RequestError> {
    part(&Some(warnings).filter(|w| !w.is_empty()))
}

/// A part of an answer as a JSON value, when the answer has it.
fn part<T: Serialize>(value: &Option<T>) -> Result<Option<Value>, RequestError> {
    value
        .as_ref()
        .map(serde_json::to_value)
        .transpose()
        .map_err(|e| RequestError::Internal(format!("serialising the answer: {e}")))
}

impl Table for KinematicsSeries {
    fn take_columns(&mut self) -> Vec<Column> {
        let mut columns = Vec::new();
        push(&mut columns, "t", &mut self.t);
        push_pose(&mut columns, &mut self.pose);
        push_legs(&mut columns, &mut self.legs);
        push(&mut columns, "jacobian_condition", &mut self.jacobian_condition);
        columns
    }

    fn scalars(&self) -> Result<Map<String, Value>, RequestError> {
        Ok(object([("summary", part(&self.summary)?), ("warnings", warnings(&self.warnings)?)]))
    }
}

impl Table for DynamicsSeries {
    fn take_columns(&mut self) -> Vec<Column> {
        let mut columns = Vec::new();
        push_forces(&mut columns, &mut self.columns);
        columns
    }

    fn scalars(&self) -> Result<Map<String, Value>, RequestError> {
        Ok(object([
            ("energy", part(&self.energy.map(NoLoadEnergy::from))?),
            ("summary", part(&self.summary)?),
            ("warnings", warnings(&self.warnings)?),
        ]))
    }
}

impl Table for CycleReport {
    fn take_columns(&mut self) -> Vec<Column> {
        let mut columns = Vec::new();
        push_forces(&mut columns, &mut self.columns);
        push(&mut columns, "power_no_load", &mut self.power_no_load);
        if let Some(w) = &mut self.crushing_wrench {
            for (name, values) in [
                ("fx", &mut w.fx),
                ("fy", &mut w.fy),
                ("fz", &mut w.fz),
                ("nx", &mut w.nx),
                ("ny", &mut w.ny),
                ("nz", &mut w.nz),
            ] {
                push(&mut columns, format!("crushing_wrench_{name}"), values);
            }
        }
        columns
    }

    fn scalars(&self) -> Result<Map<String, Value>, RequestError> {
        Ok(object([
            ("energy", part(&self.energy)?),
            ("summary", part(&self.summary)?),
            ("size_reduction", part(&self.size_reduction)?),
            ("chamber", part(&self.chamber)?),
            ("warnings", warnings(&self.warnings)?),
        ]))
    }
}

/// The answer in `format`: JSON as `/v1/cycle` answers it, or its series as CSV or Arrow (the
/// series moved out of it, not copied).
pub fn render<T: Table + Serialize>(mut answer: T, format: Format, pretty: bool) -> Result<Vec<u8>, RequestError> {
    match format {
        Format::Json => super::output::to_json(&answer, pretty),
        Format::Csv => Ok(to_csv(&answer.take_columns())),
        Format::Arrow => {
            let scalars = answer.scalars()?;
            to_arrow(answer.take_columns(), &scalars)
        }
    }
}

/// RFC 4180: a header row of the names, then one row per sample, CRLF line ends; numbers as
/// the JSON answer writes them (shortest round-trip, `zmij` as serde_json), booleans `true`/`false`.
/// Row by row: formatting each column first and assembling the rows after measured slower
/// (scripts/format_timing.py: 1.8× the JSON time against 1.3×).
pub fn to_csv(columns: &[Column]) -> Vec<u8> {
    let rows = columns.first().map_or(0, |c| c.data.len());
    let mut out = Vec::with_capacity((rows + 1) * columns.len() * 20);
    let names: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
    out.extend_from_slice(names.join(",").as_bytes());
    out.extend_from_slice(b"\r\n");
    let mut buffer = zmij::Buffer::new();
    for row in 0..rows {
        for (k, column) in columns.iter().enumerate() {
            if k > 0 {
                out.push(b',');
            }
            match &column.data {
                ColumnData::F64(v) => out.extend_from_slice(buffer.format_finite(v[row]).as_bytes()),
                ColumnData::Bool(v) => out.extend_from_slice(if v[row] { b"true" } else { b"false" }),
            }
        }
        out.extend_from_slice(b"\r\n");
    }
    out
}

/// An Arrow IPC stream: the schema (float64 columns, `force_valid` boolean, none nullable, the
/// scalar parts as JSON under [`ARROW_METADATA_KEY`]) and one record batch of every column.
pub fn to_arrow(columns: Vec<Column>, scalars: &Map<String, Value>) -> Result<Vec<u8>, RequestError> {
    let internal = |e: arrow_schema::ArrowError| RequestError::Internal(format!("writing the Arrow stream: {e}"));
    let fields: Vec<Field> = columns
        .iter()
        .map(|c| {
            let kind = match &c.data {
                ColumnData::F64(_) => DataType::Float64,
                ColumnData::Bool(_) => DataType::Boolean,
            };
            Field::new(c.name.as_str(), kind, false)
        })
        .collect();
    let metadata = serde_json::to_string(scalars).map_err(|e| RequestError::Internal(e.to_string()))?;
    let schema =
        Arc::new(Schema::new(fields).with_metadata(BTreeMap::from([(ARROW_METADATA_KEY.to_string(), metadata)])));
    let width = columns.len();
    // A float64 array takes the Vec's buffer as it is; booleans are bit-packed.
    let arrays: Vec<ArrayRef> = columns
        .into_iter()
        .map(|c| match c.data {
            ColumnData::F64(v) => Arc::new(Float64Array::from(v)) as ArrayRef,
            ColumnData::Bool(v) => Arc::new(BooleanArray::from(v)) as ArrayRef,
        })
        .collect();
    let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(internal)?;
    let rows = batch.num_rows();
    let mut writer = StreamWriter::try_new(Vec::with_capacity(rows * width * 8 + 4096), &schema).map_err(internal)?;
    writer.write(&batch).map_err(internal)?;
    writer.finish().map_err(internal)?;
    writer.into_inner().map_err(internal)
}
