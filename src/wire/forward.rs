//! `POST /v1/forward-kinematics`: measured leg lengths and the solver's bounds.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::cycle::DesignDto;
use crate::engine::DEFAULT_MAX_CONDITION;
use crate::model::design::Design;
use crate::model::forward_kinematics::{FkOptions, DEFAULT_FK_ITERATIONS, DEFAULT_FK_TOLERANCE};
use crate::model::math::Vec6;
use crate::model::validation::{finite_slice, positive, ValidationError};

/// Measured leg lengths: one set of six, or a time series of sets.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
#[schema(as = LegLengths)]
pub enum LegLengthsDto {
    /// One set [l1 … l6] (m).
    One([f64; 6]),
    /// A series of sets, one row [l1 … l6] (m) per sample.
    Series(Vec<[f64; 6]>),
}

/// Forward kinematics: the mantle pose(s) from measured leg lengths (Newton–Raphson on SO(3)).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ForwardKinematicsRequest {
    pub design: DesignDto,
    /// Leg lengths between the joint centres (m): `[l1, …, l6]` or `[[l1, …, l6], …]`.
    pub lengths: LegLengthsDto,
    /// Sample times (s), one per set of lengths; echoed in the response.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<Vec<f64>>,
    /// Start pose [x, y, z, α, β, γ] (m, rad) of the first solve; default home with R = I. Later samples start from the previous solution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_pose: Option<[f64; 6]>,
    /// Convergence bound on the largest leg-length residual (m); default 1e-12.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Newton iterations per sample (count, 1 … 500); default 50.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_iterations: Option<usize>,
    /// Solutions with cond(J_x) above this are refused as singular (dimensionless); default 1e4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jacobian_condition: Option<f64>,
}

impl ForwardKinematicsRequest {
    /// Validated parts: design, length rows, start pose, options.
    #[allow(clippy::type_complexity)]
    pub fn to_model(
        &self,
        max_samples: usize,
    ) -> Result<(Design, Vec<[f64; 6]>, Option<Vec6>, FkOptions), ValidationError> {
        let design = self.design.to_model().map_err(|e| e.at("design"))?;
        let rows = match &self.lengths {
            LegLengthsDto::One(l) => vec![*l],
            LegLengthsDto::Series(rows) => rows.clone(),
        };
        if rows.is_empty() || rows.len() > max_samples {
            return Err(ValidationError::new(
                "lengths",
                format!("give 1 … {max_samples} sets of six lengths, got {}", rows.len()),
            ));
        }
        for (k, row) in rows.iter().enumerate() {
            let at = match self.lengths {
                LegLengthsDto::One(_) => "lengths".to_string(),
                LegLengthsDto::Series(_) => format!("lengths[{k}]"),
            };
            crate::model::forward_kinematics::check_lengths(row).map_err(|e| e.at(&at))?;
        }
        if let Some(t) = &self.t {
            if t.len() != rows.len() {
                return Err(ValidationError::new(
                    "t",
                    format!("must have one time per set of lengths: {} times, {} sets", t.len(), rows.len()),
                ));
            }
            finite_slice("t", t)?;
        }
        let start = match &self.initial_pose {
            Some(q) => {
                finite_slice("initial_pose", q)?;
                Some(Vec6::from_column_slice(q))
            }
            None => None,
        };
        let options = fk_options(self.tolerance, self.max_iterations, self.max_jacobian_condition)?;
        Ok((design, rows, start, options))
    }
}

/// The forward-kinematics bounds of a request (`tolerance`, `max_iterations`,
/// `max_jacobian_condition`, each optional with its default); field paths are those names.
pub fn fk_options(
    tolerance: Option<f64>,
    max_iterations: Option<usize>,
    max_jacobian_condition: Option<f64>,
) -> Result<FkOptions, ValidationError> {
    let max_condition = match max_jacobian_condition {
        Some(c) => positive("max_jacobian_condition", c)?,
        None => DEFAULT_MAX_CONDITION,
    };
    FkOptions::new(
        tolerance.unwrap_or(DEFAULT_FK_TOLERANCE),
        max_iterations.unwrap_or(DEFAULT_FK_ITERATIONS),
        max_condition,
    )
}
