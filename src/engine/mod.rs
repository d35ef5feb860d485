//! Orchestration: runs the physics core over the sample grid and collects columnar results.
//!
//! Synchronous and pure; the HTTP layer calls it on a blocking thread and the CLI calls it
//! directly, so both give the same numbers. One file per analysis.

mod columns;
mod cycle;
mod dynamics;
mod kinematics;

pub use cycle::{period, wrenches, ChamberPeriod, LoadError, MAX_PERIOD_INTERVALS, MIN_PERIOD_INTERVALS};
pub use dynamics::{run_dynamics, run_loaded_dynamics, DynamicsCollector, DynamicsSeries, DynamicsSummary};
pub use kinematics::{run_kinematics, KinematicsCollector, KinematicsSeries, KinematicsSummary, LegSeries};

use std::fmt;

pub use crate::model::progress;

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
#[derive(Debug, Clone, PartialEq)]
pub enum EngineError {
    Invalid(ValidationError),
    /// A leg has zero length at time `t`.
    DegenerateLeg {
        t: f64,
        leg: usize,
    },
    /// Every sample is singular (cond(J_x) at the numerical cap): nothing meaningful to return.
    Singular {
        max_condition: f64,
    },
    /// A computed quantity overflowed (inputs so extreme that the result is not a number).
    NonFinite {
        quantity: String,
        t: Option<f64>,
    },
    /// The computation was cancelled (request timed out or abandoned, drain over), at sample
    /// time `t` when known; see [`progress`].
    Cancelled {
        t: Option<f64>,
    },
}

impl fmt::Display for EngineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EngineError::Invalid(e) => e.fmt(f),
            EngineError::DegenerateLeg { t, leg } => {
                write!(f, "leg {} has zero length at t = {t} s: top joint on base joint", leg + 1)
            }
            EngineError::Singular { max_condition } => write!(
                f,
                "every sample is a singular pose (cond(J_x) ≥ {max_condition:e}): the platform cannot hold the mantle"
            ),
            EngineError::NonFinite { quantity, t } => {
                write!(f, "{quantity} is not a finite number")?;
                if let Some(t) = t {
                    write!(f, " at t = {t} s")?;
                }
                write!(f, ": the inputs are outside the range the model can represent")
            }
            EngineError::Cancelled { t } => progress::Cancelled { t: *t }.fmt(f),
        }
    }
}

impl std::error::Error for EngineError {}

impl From<ValidationError> for EngineError {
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

/// Kind of a warning; stable identifiers for dashboards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WarningCode {
    /// A leg is shorter than the stroke minimum.
    StrokeBelowMin,
    /// A leg is longer than the stroke maximum.
    StrokeAboveMax,
    /// `cond(J_x)` above the bound.
    NearSingular,
    /// A request field was not recognised and was ignored.
    UnknownField,
    /// An actuator force exceeds `design.actuator.max_force`.
    ForceAboveMax,
    /// Samples above the condition bound carry no forces (force and power 0, `force_valid` false).
    ForcesOmitted,
}

impl WarningCode {
    pub fn as_str(self) -> &'static str {
        match self {
            WarningCode::StrokeBelowMin => "stroke_below_min",
            WarningCode::StrokeAboveMax => "stroke_above_max",
            WarningCode::NearSingular => "near_singular",
            WarningCode::UnknownField => "unknown_field",
            WarningCode::ForceAboveMax => "force_above_max",
            WarningCode::ForcesOmitted => "forces_omitted",
        }
    }
}

/// A condition that holds over some samples; reported once with its extent.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    pub code: WarningCode,
    pub message: String,
    /// Leg index (0-based) when the warning concerns one leg.
    pub leg: Option<usize>,
    /// Number of samples concerned (0 for request-level warnings).
    pub count: usize,
    /// First and last time concerned (s).
    pub first_time: Option<f64>,
    pub last_time: Option<f64>,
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
