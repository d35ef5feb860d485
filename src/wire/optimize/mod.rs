//! `POST /v1/optimize` (and `crusher-cycle optimize`): the request (a base cycle request,
//! numeric variables with their boxes, the sweep's objective with one goal) and its conversion
//! to a [`CycleOptimization`] over the JSON base ([`study`]); the answer ([`report`]). A point is
//! evaluated as a sweep point (`evaluator`); the method is `engine::optimize`, which sees no JSON.

mod report;
mod study;

pub use report::{Evaluation, OptimizeEnd, OptimizeReport, OptimumPoint, StartReport};
pub use study::{CycleOptimization, PathVariable};

use serde::Deserialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::sweep::{check_answer_size, summary_output};
use super::{CycleRequest, ObjectiveDto, TimeDto};
use crate::config::Limits;
use crate::engine::optimize::{OptimizeLimits, Variable};
use crate::model::validation::ValidationError;

/// Evaluations when the request does not say.
pub const DEFAULT_MAX_EVALUATIONS: usize = 100;

/// Choose numbers of a cycle request (design or trajectory) that minimise or maximise one
/// result under constraints.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OptimizeRequest {
    /// The cycle request every point starts from (the body of `POST /v1/cycle`). Without
    /// `output.fields`, each point returns `summary` and `energy`, plus `size_reduction` when
    /// there is a `crushing` section (as a sweep point).
    #[schema(value_type = CycleRequest)]
    pub base: Value,
    /// The optimised request fields (1–16), each a number in its box.
    #[schema(min_items = 1, max_items = 16)]
    pub variables: Vec<VariableDto>,
    /// One goal (`minimize` or `maximize`, one pointer into the point's result) and the limits
    /// a feasible point meets (`min`/`max` are constraints of the method; `equals` is a hard test).
    pub objective: ObjectiveDto,
    /// Most cycle evaluations in all (dimensionless, default 100; at most
    /// `--max-optimize-evaluations`); the starts share them in a fixed split.
    #[serde(default)]
    pub max_evaluations: Option<usize>,
    /// Start points (dimensionless, 1–64, default 1): the first is `start` (else the middle of
    /// each box), the others the Halton sequence over the box (bases 2, 3, 5, …).
    #[serde(default)]
    pub starts: Option<usize>,
}

/// One optimised request field.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = OptimizeVariable)]
pub struct VariableDto {
    /// RFC 6901 JSON Pointer into the request to a number, e.g. `/trajectory/gyration/omega`,
    /// `/design/home/2`. Its parent must exist (as a sweep axis).
    pub path: String,
    /// The box `[lower, upper]`, lower < upper, in the field's own SI unit.
    pub bounds: [f64; 2],
    /// The first start point (the field's SI unit, within the bounds); default the middle of the box.
    #[serde(default)]
    pub start: Option<f64>,
}

impl OptimizeRequest {
    /// Validate into the engine's optimisation under the limits; field paths relative to the
    /// request (`variables[k].path`, `variables[k].bounds`, `objective.…`, `max_evaluations`).
    pub fn to_model(&self, limits: &Limits) -> Result<CycleOptimization, ValidationError> {
        let objective = self.objective.to_model().map_err(|e| e.at("objective"))?;
        let variables = self
            .variables
            .iter()
            .map(|v| PathVariable {
                path: v.path.clone(),
                variable: Variable { lower: v.bounds[0], upper: v.bounds[1], start: v.start },
            })
            .collect();
        let max_evaluations = self.max_evaluations.unwrap_or(DEFAULT_MAX_EVALUATIONS);
        let base = summary_output(&self.base);
        let optimization = CycleOptimization::new(
            base.clone(),
            variables,
            objective,
            max_evaluations,
            self.starts.unwrap_or(1),
            OptimizeLimits { max_evaluations: limits.max_optimize_evaluations },
        )?;
        // The work and the answer, from the first start point's grid (a whole-periods grid has
        // the same samples at every point).
        let first = optimization.request(&optimization.first_start())?;
        let samples = first
            .get("time")
            .and_then(|t| serde_json::from_value::<TimeDto>(t.clone()).ok())
            .and_then(|t| t.sample_count())
            .filter(|n| n.is_finite() && *n >= 1.0)
            .unwrap_or(1.0) as u64;
        let total = samples.saturating_mul(max_evaluations as u64);
        if total > limits.max_sweep_samples {
            return Err(ValidationError::new(
                "max_evaluations",
                format!(
                    "{max_evaluations} evaluations of {samples} samples exceed the limit of {} samples per \
                     optimisation (--max-sweep-samples)",
                    limits.max_sweep_samples
                ),
            ));
        }
        // Only the best point carries its result.
        check_answer_size(optimization.paths(), samples, 1, &[], base.get("output"), limits.max_response_bytes)?;
        Ok(optimization)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn request(body: Value) -> Result<CycleOptimization, ValidationError> {
        serde_json::from_value::<OptimizeRequest>(body).unwrap().to_model(&Limits::default())
    }

    fn body() -> Value {
        json!({
            "base": {"time": {"end": 1.0, "step": 0.1}, "trajectory": {"gyration": {"omega": 30.0}}},
            "variables": [{"path": "/trajectory/gyration/omega", "bounds": [20.0, 40.0]}],
            "objective": {"minimize": "/energy/specific_energy"}
        })
    }

    #[test]
    fn defaults_and_field_paths() {
        let optimization = request(body()).unwrap();
        assert_eq!(optimization.max_evaluations(), DEFAULT_MAX_EVALUATIONS);
        assert_eq!(optimization.first_start(), vec![30.0]);
        let with = |pointer: &str, value: Value| {
            let mut b = body();
            *b.pointer_mut(pointer).unwrap() = value;
            request(b).unwrap_err().field
        };
        assert_eq!(with("/variables/0/path", json!("/trajectory/nothing/omega")), "variables[0].path");
        assert_eq!(with("/variables/0/bounds", json!([40.0, 20.0])), "variables[0].bounds");
        assert_eq!(with("/objective/minimize", json!(["/a", "/b"])), "objective.minimize");
        let mut b = body();
        b["max_evaluations"] = json!(1001);
        assert_eq!(request(b).unwrap_err().field, "max_evaluations");
        let mut b = body();
        b["base"]["output"] = json!({"fields": ["t", "summary"]});
        b["base"]["time"] = json!({"end": 1.0, "step": 1e-6});
        assert_eq!(request(b).unwrap_err().field, "max_evaluations");
    }
}
