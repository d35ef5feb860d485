//! Response of `POST /v1/kinematics`: columnar time series plus a summary.

use serde::Serialize;
use utoipa::ToSchema;

use super::output::Shape;
use crate::engine::{KinematicsSeries, KinematicsSummary, LegSeries, Warning};

/// Pose columns, one value per sample.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = PoseSeries)]
pub struct PoseSeriesDto {
    /// Position x of O1, base frame (m).
    pub x: Vec<f64>,
    /// Position y of O1, base frame (m).
    pub y: Vec<f64>,
    /// Position z of O1, base frame (m).
    pub z: Vec<f64>,
    /// Euler angle α about X (rad), R = Rz(γ) Ry(β) Rx(α).
    pub alpha: Vec<f64>,
    /// Euler angle β about Y (rad).
    pub beta: Vec<f64>,
    /// Euler angle γ about Z (rad).
    pub gamma: Vec<f64>,
}

/// One leg's kinematic columns.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = LegKinematics)]
pub struct LegKinematicsDto {
    /// Leg length l_i between the joint centres (m).
    pub length: Vec<f64>,
    /// Extension rate l̇_i (m/s), positive = extending.
    pub velocity: Vec<f64>,
    /// Extension acceleration l̈_i (m/s²).
    pub acceleration: Vec<f64>,
}

/// Per-leg extremes (arrays of six, leg 1 first) and warnings.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = KinematicsSummary)]
pub struct KinematicsSummaryDto {
    /// Shortest length of each leg over the cycle (m).
    pub length_min: [f64; 6],
    /// Longest length of each leg over the cycle (m).
    pub length_max: [f64; 6],
    /// Largest |l̇_i| of each leg (m/s).
    pub velocity_max_abs: [f64; 6],
    /// Largest |l̈_i| of each leg (m/s²).
    pub acceleration_max_abs: [f64; 6],
    /// Share of the available stroke each leg travels, (max l − min l)/(l_max − l_min) (dimensionless, 1 = all of it).
    pub stroke_used: [f64; 6],
    /// Smallest distance of each leg to either stroke end (m); negative where the stroke is exceeded.
    pub stroke_margin: [f64; 6],
    /// Worst Jacobian condition number cond(J_x) over the cycle (dimensionless).
    pub jacobian_condition_max: f64,
    /// Time of the worst condition number (s).
    pub jacobian_condition_max_time: f64,
    /// True when every sample is inside the stroke and below the condition bound.
    pub feasible: bool,
    /// Stroke, singularity and request warnings.
    pub warnings: Vec<Warning>,
}

/// Kinematics of a cycle, columnar: every array has one value per returned sample of `t`. A
/// field is absent when `output.fields` leaves it out (all are present by default).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct KinematicsResponse {
    /// Sample times (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub t: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub pose: Option<PoseSeriesDto>,
    /// Six legs, leg 1 first.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub legs: Option<Vec<LegKinematicsDto>>,
    /// Condition number of the twist Jacobian J_x per sample (dimensionless; clamped at 1/ε ≈ 4.5e15 when singular).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub jacobian_condition: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub summary: Option<KinematicsSummaryDto>,
}

impl From<KinematicsSummary> for KinematicsSummaryDto {
    fn from(s: KinematicsSummary) -> Self {
        Self {
            length_min: s.length_min,
            length_max: s.length_max,
            velocity_max_abs: s.velocity_max_abs,
            acceleration_max_abs: s.acceleration_max_abs,
            stroke_used: s.stroke_used,
            stroke_margin: s.stroke_margin,
            jacobian_condition_max: s.jacobian_condition_max,
            jacobian_condition_max_time: s.jacobian_condition_max_time,
            feasible: s.feasible,
            warnings: s.warnings,
        }
    }
}

impl From<LegSeries> for LegKinematicsDto {
    fn from(l: LegSeries) -> Self {
        Self { length: l.length, velocity: l.velocity, acceleration: l.acceleration }
    }
}

impl From<[Vec<f64>; 6]> for PoseSeriesDto {
    fn from([x, y, z, alpha, beta, gamma]: [Vec<f64>; 6]) -> Self {
        PoseSeriesDto { x, y, z, alpha, beta, gamma }
    }
}

impl KinematicsResponse {
    /// The response `shape` asks for (the engine kept only the series it returns).
    pub fn new(k: KinematicsSeries, shape: &Shape) -> Self {
        let KinematicsSeries { t, pose, legs, jacobian_condition, summary } = k;
        Self {
            t: shape.keep("t", || t),
            pose: shape.keep("pose", || pose.into()),
            legs: shape.keep("legs", || legs.into_iter().map(LegKinematicsDto::from).collect()),
            jacobian_condition: shape.keep("jacobian_condition", || jacobian_condition),
            summary: shape.keep("summary", || summary.into()),
        }
    }
}
