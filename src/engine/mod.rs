//! Orchestration: runs the physics core over the sample grid and collects columnar results.
//!
//! Synchronous and pure; the HTTP layer calls it on a blocking thread and the CLI calls it
//! directly, so both give the same numbers. One file per analysis.

mod batches;
mod blocks;
pub mod calibration;
mod chamber_cycle;
mod chamber_report;
mod columns;
mod cycle;
mod cycle_energy;
mod dynamics;
mod fields;
mod geometry_zones;
mod kinematics;
mod measured;
pub mod monitor;
pub mod optimize;
mod pose_series;
mod size_reduction;
pub mod sweep;
mod warning;
mod workspace;

pub use blocks::{OutputSpec, BLOCK_SAMPLES};
pub use chamber_report::{CapacityReport, ChamberReport, ChamberZones, GapProfile};
pub use cycle::{
    crushing_period, run_cycle, ChamberInput, CrushingInput, CrushingZones, CycleLeg, CycleReport, LoadResolution,
    WrenchSeries, MAX_PEAK_ERROR,
};
pub use cycle_energy::{CycleEnergy, ThroughputBasis, TotalBasis};
pub use fields::{Analysis, Field, FieldSet};
pub use geometry_zones::{geometry_zone_error, geometry_zones, geometry_zones_fed, GeometryZones};
pub use size_reduction::{
    size_reduction, CrushingEnergy, SizeDistribution, SizeReductionReport, SizeSpread, ZoneOutcome,
};

pub use crate::model::progress;
pub use chamber_cycle::{
    half_sector_wrenches, period, quarter_sector_wrenches, wrenches, ChamberPeriod, LoadError, MAX_PERIOD_INTERVALS,
    MIN_PERIOD_INTERVALS,
};
pub use dynamics::{
    run_dynamics, run_loaded_dynamics, run_loaded_dynamics_with_reference, DynamicsSeries, DynamicsSummary,
    ForceColumns, LegDynamics, NoLoadEnergy,
};
pub use kinematics::{run_kinematics, KinematicsCollector, KinematicsSeries, KinematicsSummary, LegSeries};
pub use measured::{
    fit_trajectory, forward_kinematics, ForwardKinematicsError, ForwardKinematicsReport, HarmonicCoefficients,
    TrajectoryFitReport,
};
pub use pose_series::{PoseAccelerationSeries, PoseColumns, PoseQuantity, PoseSeries, PoseVelocitySeries};
pub use warning::{IgnoredFields, Warning, WarningCode, MAX_LISTED_FIELDS};
pub use workspace::{workspace, WorkspaceLeg, WorkspaceReport};

use crate::model::design::Design;
use crate::model::dynamics::LegModel;
use crate::model::math::Vec3;
use crate::model::trajectory::{TimeGrid, Trajectory};
use crate::model::validation::ValidationError;

/// Default bound on `cond(J_x)` above which a pose counts as near-singular (SI units).
/// The reference design stays below ~10 over the seed trajectory; 1e4 leaves ample room while
/// still flagging poses where forces are amplified by four orders of magnitude.
pub const DEFAULT_MAX_CONDITION: f64 = 1e4;

/// A validated cycle request: what every analysis needs.
#[derive(Debug, Clone)]
pub struct CycleInput {
    pub design: Design,
    pub trajectory: Trajectory,
    pub time: TimeGrid,
    /// Gravity vector (m/s²), base frame.
    pub gravity: Vec3,
    /// `cond(J_x)` above this flags a near-singular pose (no forces are computed there).
    pub max_condition: f64,
    /// Leg model of the dynamics (MODEL.md §4).
    pub leg_model: LegModel,
    /// Regeneration efficiency η ∈ [0, 1] of the no-load energy `E0` (MODEL.md §5).
    pub regeneration_efficiency: f64,
}

/// An input that passed validation but cannot be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Invalid(ValidationError),
    /// A leg has zero length at time `t`.
    #[error("leg {} has zero length at t = {t} s: top joint on base joint", leg + 1)]
    DegenerateLeg { t: f64, leg: usize },
    /// Every sample is singular (cond(J_x) at the numerical cap): nothing meaningful to return.
    #[error("every sample is a singular pose (cond(J_x) ≥ {max_condition:e}): the platform cannot hold the mantle")]
    Singular { max_condition: f64 },
    /// A computed quantity overflowed (inputs so extreme that the result is not a number).
    #[error("{quantity} is not a finite number{}: the inputs are outside the range the model can represent", at_time(*t))]
    NonFinite { quantity: String, t: Option<f64> },
    /// The computation was cancelled (request timed out or abandoned, drain over), at sample
    /// time `t` when known; see [`progress`].
    #[error("{}", progress::Cancelled { t: *t })]
    Cancelled { t: Option<f64> },
}

impl From<ValidationError> for EngineError {
    /// A validation error that is really a cancellation ([`ValidationError::cancelled`]) stays one.
    fn from(e: ValidationError) -> Self {
        if e.is_cancelled() {
            return EngineError::Cancelled { t: None };
        }
        EngineError::Invalid(e)
    }
}

impl From<progress::Cancelled> for EngineError {
    fn from(e: progress::Cancelled) -> Self {
        EngineError::Cancelled { t: e.t }
    }
}

/// ` at t = … s` when the time is known.
fn at_time(t: Option<f64>) -> String {
    t.map(|t| format!(" at t = {t} s")).unwrap_or_default()
}

/// Every value of `column` finite, else [`EngineError::NonFinite`] naming the quantity and, when
/// `t` holds the sample times of the column, the time.
/// Run on every output column so the JSON never carries `null` for a number.
pub fn check_finite(quantity: &str, column: &[f64], t: &[f64]) -> Result<(), EngineError> {
    match columns::first_non_finite(column) {
        Some(k) => Err(EngineError::NonFinite { quantity: quantity.to_string(), t: t.get(k).copied() }),
        None => Ok(()),
    }
}
