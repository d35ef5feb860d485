//! `POST /v1/sweep` request: a base cycle request, axes, and an optional objective.

use serde::Deserialize;
use serde_json::Value;
use utoipa::ToSchema;

use crate::engine::sweep::{Axis, Combine, Constraint, Goal, Objective, Sense, Sweep, SweepLimits};
use crate::model::validation::ValidationError;

/// A design study: the base cycle request evaluated at every point of the axes.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// The cycle request every point starts from (the body of `POST /v1/cycle`). Without
    /// `output.fields`, each point returns `summary` and `energy`, plus `size_reduction` when
    /// there is a `crushing` section.
    #[schema(value_type = super::CycleRequest)]
    pub base: Value,
    /// The swept request fields (1–16), each a JSON Pointer with its values.
    #[schema(min_items = 1, max_items = 16)]
    pub axes: Vec<AxisDto>,
    /// `grid` (default): every combination, row-major (the last axis fastest); `zip`: the i-th
    /// values of every axis together.
    #[serde(default)]
    pub combine: Combine,
    /// What to optimise: gives `best`, and with two goals `pareto`.
    #[serde(default)]
    pub objective: Option<ObjectiveDto>,
}

/// One swept request field.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = SweepAxis)]
pub struct AxisDto {
    /// RFC 6901 JSON Pointer into the request, e.g. `/trajectory/gyration/omega`,
    /// `/crushing/chamber/feed_level`, `/design/home/2`. Its parent must exist; the member is
    /// set, or added when absent.
    pub path: String,
    /// The values, in the field's own unit (SI) and type (any JSON; integers for integer fields).
    #[serde(default)]
    #[schema(value_type = Option<Vec<Object>>)]
    pub values: Option<Vec<Value>>,
    /// Evenly spaced floats instead of `values`.
    #[serde(default)]
    pub range: Option<RangeDto>,
}

/// `count` evenly spaced floats from `start` to `end`, both included.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = SweepRange)]
pub struct RangeDto {
    /// First value (the field's SI unit).
    pub start: f64,
    /// Last value (the field's SI unit).
    pub end: f64,
    /// Number of values (dimensionless, ≥ 1; 1 gives `start`).
    pub count: usize,
}

/// One or two JSON Pointers into a point's result.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum PointersDto {
    /// One pointer, e.g. `/summary/dynamics/peak_force`.
    One(String),
    /// One or two pointers.
    Many(Vec<String>),
}

impl PointersDto {
    fn list(&self) -> Vec<String> {
        match self {
            PointersDto::One(p) => vec![p.clone()],
            PointersDto::Many(v) => v.clone(),
        }
    }
}

/// Goals and limits over the results. With both `minimize` and `maximize`, the `minimize`
/// goals come first; the first goal decides `best`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = SweepObjective)]
pub struct ObjectiveDto {
    /// Pointer(s) into the result to make small (one or two goals in all).
    #[serde(default)]
    pub minimize: Option<PointersDto>,
    /// Pointer(s) into the result to make large.
    #[serde(default)]
    pub maximize: Option<PointersDto>,
    /// Limits a feasible point meets (up to 16); a point that failed, or lacks a number at a
    /// goal or limited pointer, is not feasible.
    #[serde(default)]
    #[schema(max_items = 16)]
    pub subject_to: Vec<ConstraintDto>,
}

/// A limit on one value of the result.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = SweepConstraint)]
pub struct ConstraintDto {
    /// JSON Pointer into the point's result.
    pub pointer: String,
    /// Smallest allowed value (the quantity's SI unit).
    #[serde(default)]
    pub min: Option<f64>,
    /// Largest allowed value (the quantity's SI unit).
    #[serde(default)]
    pub max: Option<f64>,
    /// The exact value required (any JSON; numbers compare as numbers).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub equals: Option<Value>,
}

/// Most axes in one sweep.
pub const MAX_AXES: usize = 16;
/// Most constraints of an objective.
pub const MAX_CONSTRAINTS: usize = 16;

/// The output the points get when the base asks for no `output.fields`: a summary-sized answer.
fn default_fields(base: &Value) -> Vec<&'static str> {
    let crushing = base.get("crushing").is_some_and(|c| !c.is_null());
    let mut fields = vec!["summary", "energy"];
    if crushing {
        fields.push("size_reduction");
    }
    fields
}

impl SweepRequest {
    /// Validate into the engine's sweep; field paths relative to the sweep request.
    pub fn to_model(&self, limits: SweepLimits) -> Result<Sweep, ValidationError> {
        if self.axes.len() > MAX_AXES {
            return Err(ValidationError::new("axes", format!("at most {MAX_AXES} axes")));
        }
        let axes = self
            .axes
            .iter()
            .enumerate()
            .map(|(k, a)| a.to_model().map_err(|e| e.at(&format!("axes[{k}]"))))
            .collect::<Result<Vec<_>, _>>()?;
        let objective = self.objective.as_ref().map(|o| o.to_model().map_err(|e| e.at("objective"))).transpose()?;
        let mut base = self.base.clone();
        if let Value::Object(map) = &mut base {
            let output = map.entry("output").or_insert_with(|| Value::Object(Default::default()));
            if let Value::Object(output) = output {
                if output.get("fields").is_none_or(Value::is_null) {
                    output.insert("fields".into(), default_fields(&self.base).into());
                }
            }
        }
        Sweep::new(base, axes, self.combine, objective, limits)
    }
}

impl AxisDto {
    fn to_model(&self) -> Result<Axis, ValidationError> {
        match (&self.values, &self.range) {
            (Some(values), None) => Ok(Axis { path: self.path.clone(), values: values.clone() }),
            (None, Some(r)) => Axis::range(self.path.clone(), r.start, r.end, r.count),
            _ => Err(ValidationError::new("values", "give the axis `values` or a `range`, one of the two")),
        }
    }
}

impl ObjectiveDto {
    pub fn to_model(&self) -> Result<Objective, ValidationError> {
        let mut goals = Vec::new();
        for (name, list, sense) in
            [("minimize", &self.minimize, Sense::Minimize), ("maximize", &self.maximize, Sense::Maximize)]
        {
            for (i, pointer) in list.iter().flat_map(PointersDto::list).enumerate() {
                check_pointer(&pointer).map_err(|r| ValidationError::new(format!("{name}[{i}]"), r))?;
                goals.push(Goal { pointer, sense });
            }
        }
        if goals.is_empty() || goals.len() > 2 {
            return Err(ValidationError::new(
                "minimize",
                format!("give one or two goals in `minimize` and `maximize` together ({} given)", goals.len()),
            ));
        }
        if self.subject_to.len() > MAX_CONSTRAINTS {
            return Err(ValidationError::new("subject_to", format!("at most {MAX_CONSTRAINTS} constraints")));
        }
        let mut subject_to = Vec::with_capacity(self.subject_to.len());
        for (i, c) in self.subject_to.iter().enumerate() {
            let at = |field: &str, reason: String| ValidationError::new(format!("subject_to[{i}].{field}"), reason);
            check_pointer(&c.pointer).map_err(|r| at("pointer", r))?;
            if c.min.is_none() && c.max.is_none() && c.equals.is_none() {
                return Err(at("min", "give `min`, `max` or `equals`".into()));
            }
            for (field, bound) in [("min", c.min), ("max", c.max)] {
                if bound.is_some_and(|b| !b.is_finite()) {
                    return Err(at(field, "must be a finite number".into()));
                }
            }
            subject_to.push(Constraint {
                pointer: c.pointer.clone(),
                min: c.min,
                max: c.max,
                equals: c.equals.clone(),
            });
        }
        Ok(Objective { goals, subject_to })
    }
}

/// A pointer into a result: `/` then the path (the whole result is not a number).
fn check_pointer(pointer: &str) -> Result<(), String> {
    if pointer.starts_with('/') {
        Ok(())
    } else {
        Err(format!("`{pointer}` is not a JSON Pointer (RFC 6901) into the result, e.g. `/summary/energy`"))
    }
}
