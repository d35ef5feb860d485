//! Response of `POST /v1/kinematics`: columnar time series plus a summary.

use serde::Serialize;
use utoipa::ToSchema;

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

/// A condition found over part of the cycle (or in the request).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = Warning)]
pub struct WarningDto {
    /// Stable identifier: `stroke_below_min`, `stroke_above_max`, `near_singular`, `unknown_field`, …
    pub code: String,
    /// Human-readable description with times (s) and values (SI).
    pub message: String,
    /// Leg number 1–6 when the warning concerns one leg.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leg: Option<usize>,
    /// Number of samples concerned (0 for request-level warnings).
    pub count: usize,
    /// First time concerned (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_time: Option<f64>,
    /// Last time concerned (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_time: Option<f64>,
    /// Indices (0-based) of the items concerned, e.g. the zones of `outside_calibrated_range`; absent when none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub items: Vec<usize>,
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
    pub warnings: Vec<WarningDto>,
}

/// Kinematics of a cycle, columnar: every array has one value per sample of `t`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct KinematicsResponse {
    /// Sample times (s).
    pub t: Vec<f64>,
    pub pose: PoseSeriesDto,
    /// Six legs, leg 1 first.
    pub legs: Vec<LegKinematicsDto>,
    /// Condition number of the twist Jacobian J_x per sample (dimensionless; clamped at 1/ε ≈ 4.5e15 when singular).
    pub jacobian_condition: Vec<f64>,
    pub summary: KinematicsSummaryDto,
}

impl From<&Warning> for WarningDto {
    fn from(w: &Warning) -> Self {
        Self {
            code: w.code.as_str().to_string(),
            message: w.message.clone(),
            leg: w.leg.map(|i| i + 1),
            count: w.count,
            first_time: w.first_time,
            last_time: w.last_time,
            items: Vec::new(),
        }
    }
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
            warnings: s.warnings.iter().map(WarningDto::from).collect(),
        }
    }
}

impl From<LegSeries> for LegKinematicsDto {
    fn from(l: LegSeries) -> Self {
        Self { length: l.length, velocity: l.velocity, acceleration: l.acceleration }
    }
}

impl From<KinematicsSeries> for KinematicsResponse {
    fn from(k: KinematicsSeries) -> Self {
        let [x, y, z, alpha, beta, gamma] = k.pose;
        Self {
            t: k.t,
            pose: PoseSeriesDto { x, y, z, alpha, beta, gamma },
            legs: k.legs.into_iter().map(LegKinematicsDto::from).collect(),
            jacobian_condition: k.jacobian_condition,
            summary: k.summary.into(),
        }
    }
}
