//! What the live twin answers for a chunk: the estimated motion, the legs' no-load and
//! crushing forces, the live settings, the spike events and the running summary, columnar.

use serde::Serialize;
use utoipa::ToSchema;

use crate::engine::{PoseAccelerationSeries, PoseSeries, PoseVelocitySeries, Warning, WrenchSeries};

/// One leg's estimated columns (with measured forces).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct MonitorLeg {
    /// Inverse dynamics of the estimated motion without external load (N), per sample.
    pub force_no_load: Vec<f64>,
}

/// A force spike: a sample where a leg's force departs from its causal prediction by more than
/// `threshold`; a run of consecutive flagged samples is one event, reported at its first sample.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = MonitorEvent)]
pub struct MonitorEvent {
    /// Time of the first flagged sample (s).
    pub t: f64,
    /// Leg number 1–6.
    pub leg: usize,
    /// `force_spike`.
    pub kind: EventKind,
    /// Departure of the measured force from its causal prediction at `t` (N), signed.
    pub value: f64,
    /// `events.factor` × 1.4826 × MAD of the trailing residuals at `t`, or `events.force_resolution`
    /// where that is larger (N).
    pub threshold: f64,
}

/// Kind of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// A leg force departs from its causal prediction beyond the robust threshold.
    ForceSpike,
}

/// One leg's residual statistics since the stream began (with measured forces).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct LegResidualStats {
    /// Mean of measured − no-load force (N): the leg's share of the crushing load.
    pub mean: f64,
    /// RMS of measured − no-load force (N).
    pub rms: f64,
    /// Largest |measured − no-load force| (N).
    pub max_abs: f64,
    /// Robust noise of the measured force about its causal prediction, 1.4826 × MAD of the trailing window (N); 0 before the window fills.
    pub noise: f64,
    /// Samples flagged as spikes (count).
    pub spike_samples: usize,
}

/// A setting's statistics since the stream began (with a chamber).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct SettingStats {
    /// Mean over the samples (m).
    pub mean: f64,
    /// Smallest value (m).
    pub min: f64,
    /// Largest value (m).
    pub max: f64,
    /// Least-squares slope over the samples (m/s); present once the samples span at least three periods of the motion.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub slope: Option<f64>,
}

/// Summary since the stream began (the whole series in a batch call).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = MonitorSummary)]
pub struct MonitorSummary {
    /// Samples estimated so far (count).
    pub samples: usize,
    /// Samples whose forward kinematics did not converge (count).
    pub invalid_samples: usize,
    /// Period of the motion used for the CSS slope (s): `options.period`, else 2π·rms(p − p̄)/rms(ṗ) of O1; absent before the motion is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub period: Option<f64>,
    /// Largest |crushing force| over the samples (N); with forces.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_force_max: Option<f64>,
    /// Mean |crushing force| over the samples (N); with forces.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_force_mean: Option<f64>,
    /// Per leg 1–6, with forces.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub legs: Vec<LegResidualStats>,
    /// Live closed side setting; with a chamber.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub css: Option<SettingStats>,
    /// Live open side setting; with a chamber.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub oss: Option<SettingStats>,
    /// Events so far (count).
    pub events: usize,
}

/// The estimate of a chunk of samples (or of the whole series), columnar like `/v1/cycle`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = MonitorResponse)]
pub struct MonitorReport {
    /// Sample times (s).
    pub t: Vec<f64>,
    /// Pose by forward kinematics (m, rad); a sample that did not converge carries the previous pose.
    pub pose: PoseSeries,
    /// Per sample: forward kinematics converged (false: the pose is the previous one).
    pub valid: Vec<bool>,
    pub pose_velocity: PoseVelocitySeries,
    pub pose_acceleration: PoseAccelerationSeries,
    /// Per leg 1–6, with measured forces: the no-load forces of the estimated motion.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub legs: Vec<MonitorLeg>,
    /// The crushing wrench on the mantle (force of the bed, moment about O1, base frame), −J_xᵀ(f − f_no_load); with forces.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub crushing_wrench: Option<WrenchSeries>,
    /// Live closed side setting per sample: the smallest normal gap at the discharge level over the azimuth sectors (m); with a chamber.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub css: Option<Vec<f64>>,
    /// Live open side setting per sample: the largest normal gap at the discharge level over the azimuth sectors (m); with a chamber.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub oss: Option<Vec<f64>>,
    /// Force spikes found in these samples.
    pub events: Vec<MonitorEvent>,
    pub summary: MonitorSummary,
    /// Lengths outside the stroke, non-converged samples, a varying time step, liner contact (for these samples).
    pub warnings: Vec<Warning>,
}
