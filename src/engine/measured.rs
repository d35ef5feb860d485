//! The use cases on measured data: a harmonic trajectory fitted to sampled poses (MODEL.md §2)
//! and poses from measured leg lengths (forward kinematics, warm-started sample to sample).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{check_finite, EngineError, PoseSeries, Warning, WarningCode};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::forward_kinematics::{forward_kinematics_series, FkError, FkOptions};
use crate::model::math::Vec6;
use crate::model::trajectory::{fit_harmonic, Harmonic, OmegaChoice};

/// Fourier series per pose coordinate (MODEL.md §2; seed eq. 51 is first order):
/// `q_j(t) = mean_j + Σ_k cos[k][j]·cos((k+1)ωt) + sin[k][j]·sin((k+1)ωt)`.
/// Pose order x, y, z (m), α, β, γ (rad); absolute, not relative to `home`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Harmonic)]
pub struct HarmonicCoefficients {
    /// Fundamental angular frequency ω (rad/s), ≥ 0.
    pub omega: f64,
    /// Mean pose [x, y, z, α, β, γ] (m, m, m, rad, rad, rad).
    pub mean: [f64; 6],
    /// Cosine coefficients, row k = harmonic k+1, columns x, y, z (m), α, β, γ (rad). At most 64 rows.
    #[serde(default)]
    pub cos: Vec<[f64; 6]>,
    /// Sine coefficients, row k = harmonic k+1, columns x, y, z (m), α, β, γ (rad). At most 64 rows.
    #[serde(default)]
    pub sin: Vec<[f64; 6]>,
}

impl From<&Harmonic> for HarmonicCoefficients {
    fn from(h: &Harmonic) -> Self {
        Self {
            omega: h.omega,
            mean: h.mean.into(),
            cos: h.cos.iter().map(|&c| c.into()).collect(),
            sin: h.sin.iter().map(|&s| s.into()).collect(),
        }
    }
}

/// The fitted harmonic, ready to paste as `trajectory.harmonic` of a cycle request.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = FitResponse)]
pub struct TrajectoryFitReport {
    pub harmonic: HarmonicCoefficients,
    /// True when ω was estimated from the samples (bounded periodogram search + golden-section refinement).
    pub omega_estimated: bool,
    /// Root-mean-square residual per coordinate [x, y, z, α, β, γ] (m, m, m, rad, rad, rad).
    pub residual_rms: [f64; 6],
    /// Largest absolute residual per coordinate (m, m, m, rad, rad, rad).
    pub residual_max_abs: [f64; 6],
    /// Coefficient of determination R² = 1 − RSS/TSS per coordinate (dimensionless); 1 for a constant coordinate the fit reproduces.
    pub r_squared: [f64; 6],
    /// Number of samples fitted (count).
    pub samples: usize,
    /// True when the positions are displacements about home (relative samples, no `home` given): add home to `mean` before use.
    pub relative_to_home: bool,
    /// Request warnings (unknown fields, relative positions).
    pub warnings: Vec<Warning>,
}

/// Fit an order-`order` harmonic to the poses `pose` at times `t` (validated samples). Field
/// paths of a failure: `order`, `omega`, `omega_range`, `t`, `residual_rms`, `r_squared`.
pub fn fit_trajectory(
    t: &[f64],
    pose: &[Vec6],
    order: usize,
    omega: OmegaChoice,
    relative_to_home: bool,
) -> Result<TrajectoryFitReport, EngineError> {
    let fit = fit_harmonic(t, pose, order, omega)?;
    check_finite("residual_rms", fit.residual_rms.as_slice(), &[])?;
    check_finite("r_squared", fit.r_squared.as_slice(), &[])?;
    let mut warnings = Vec::new();
    if relative_to_home {
        warnings.push(Warning::remark(
            WarningCode::RelativeToHome,
            "the samples are relative to home and no `home` was given: the mean positions are displacements; \
             add design.home to `mean[0..3]` before pasting into a cycle request"
                .to_string(),
        ));
    }
    Ok(TrajectoryFitReport {
        harmonic: HarmonicCoefficients::from(&fit.harmonic),
        omega_estimated: fit.omega_estimated,
        residual_rms: fit.residual_rms.into(),
        residual_max_abs: fit.residual_max_abs.into(),
        r_squared: fit.r_squared.into(),
        samples: t.len(),
        relative_to_home,
        warnings,
    })
}

/// Poses found from the leg lengths, columnar (one value per set of lengths): the answer of
/// `/v1/forward-kinematics`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = ForwardKinematicsResponse)]
pub struct ForwardKinematicsReport {
    /// Sample times (s), when the request gave them.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub t: Option<Vec<f64>>,
    pub pose: PoseSeries,
    /// Newton iterations used per sample (count).
    pub iterations: Vec<usize>,
    /// Largest |l_i(pose) − l_i| per sample at the solution (m).
    pub residual: Vec<f64>,
    /// cond(J_x) at each solution (dimensionless).
    pub jacobian_condition: Vec<f64>,
    /// Legs outside their stroke, and request warnings.
    pub warnings: Vec<Warning>,
}

/// Why the poses could not be solved.
#[derive(Debug, Clone, PartialEq)]
pub enum ForwardKinematicsError {
    /// The lengths of sample `index` (0-based) have no pose.
    Sample { index: usize, error: FkError },
    /// Cancelled, or a pose that is not finite.
    Engine(EngineError),
}

/// The poses of every row of `lengths` (m), each solve starting from the previous pose (the first
/// from `start`, or home); `t` are the sample times when given (for the warnings and errors).
pub fn forward_kinematics(
    design: &Design,
    lengths: &[[f64; LEG_COUNT]],
    start: Option<Vec6>,
    options: &FkOptions,
    t: Option<&[f64]>,
) -> Result<ForwardKinematicsReport, ForwardKinematicsError> {
    let solutions = forward_kinematics_series(design, lengths, start, options).map_err(|(index, error)| {
        if error == FkError::Cancelled {
            ForwardKinematicsError::Engine(EngineError::Cancelled { t: None })
        } else {
            ForwardKinematicsError::Sample { index, error }
        }
    })?;
    let times: Vec<f64> = match t {
        Some(t) => t.to_vec(),
        None => (0..lengths.len()).map(|k| k as f64).collect(),
    };
    let pose: [Vec<f64>; 6] = std::array::from_fn(|j| solutions.iter().map(|s| s.pose[j]).collect());
    for (name, column) in ["pose.x", "pose.y", "pose.z", "pose.alpha", "pose.beta", "pose.gamma"].iter().zip(&pose) {
        check_finite(name, column, &times).map_err(ForwardKinematicsError::Engine)?;
    }
    Ok(ForwardKinematicsReport {
        t: t.map(<[f64]>::to_vec),
        pose: PoseSeries::from_columns(pose),
        iterations: solutions.iter().map(|s| s.iterations).collect(),
        residual: solutions.iter().map(|s| s.residual).collect(),
        jacobian_condition: solutions.iter().map(|s| s.condition).collect(),
        warnings: stroke_warnings(lengths, design.actuator.stroke_min, design.actuator.stroke_max, t),
    })
}

/// Measured lengths outside the stroke: one warning per leg and side, with the sample count.
fn stroke_warnings(rows: &[[f64; LEG_COUNT]], min: f64, max: f64, t: Option<&[f64]>) -> Vec<Warning> {
    let mut out = Vec::new();
    let when = |k: usize| t.and_then(|t| t.get(k).copied());
    for leg in 0..LEG_COUNT {
        for (code, outside, bound) in
            [(WarningCode::StrokeBelowMin, true, min), (WarningCode::StrokeAboveMax, false, max)]
        {
            let hits: Vec<usize> = (0..rows.len())
                .filter(|&k| if outside { rows[k][leg] < bound } else { rows[k][leg] > bound })
                .collect();
            if let (Some(&first), Some(&last)) = (hits.first(), hits.last()) {
                out.push(Warning {
                    code,
                    message: format!(
                        "measured length of leg {} is outside the stroke [{min}, {max}] m at {} samples (first sample {first})",
                        leg + 1,
                        hits.len()
                    ),
                    leg: Some(leg + 1),
                    count: hits.len(),
                    first_time: when(first),
                    last_time: when(last),
                    items: Vec::new(),
                });
            }
        }
    }
    out
}
