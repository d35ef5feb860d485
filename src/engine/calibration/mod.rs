//! Calibration of the crushing parameters to plant surveys (issue #15; MODEL.md §6–7).
//!
//! A survey's zones are given by hand or come from a cycle's crushing chamber ([`SurveyChamber`],
//! derived by [`super::geometry_zones`] exactly as `/v1/cycle` derives them).
//!
//! Weighted least squares over the surveys: per survey, the residuals are the differences of
//! cumulative passing (fractions) between the size-reduction model and the measured product on
//! every sieve and, where an energy was measured, the relative energy difference
//! `(E1_pred − E1_meas)/E1_meas`; a survey's weight multiplies its squared residuals. The
//! objective `Σ w r²` is minimised by Levenberg–Marquardt with box bounds (a projected step),
//! and no step is accepted that makes a law invalid in some zone of any survey (m ≤ 0 or
//! κ ∉ [0, 1] for the breakage law, α1 ≥ α2 for the selection ramp, a negative pressure
//! coefficient): such a trial is rejected like one that does not reduce the objective. The
//! Jacobian is by central finite differences (one-sided at a bound or at the edge of the valid
//! region), so the same problem always gives the same answer.
//!
//! Statistics (MODEL.md §8): the residuals are whitened, each by its
//! own standard deviation (the survey's `product_sd`/`energy_sd`, or one variance component per
//! residual kind, passing or energy, estimated by feasible generalised least squares with the
//! leverage correction of each kind); with the [`SieveModel::Multinomial`] sieve model the
//! retained fractions carry the multinomial covariance (Pearson whitening). Residuals that
//! cannot carry information (zero at the optimum and in every Jacobian trial: a sieve above the
//! feed's top size) do not count. `Cov = (J̃ᵀJ̃)⁻¹` is the full (marginal) covariance; only a
//! true rank deficiency withholds an interval. `ci95` is the profile-likelihood interval, the
//! Wald interval is `wald95`.
//!
//! Own LM rather than the `levenberg-marquardt` crate: that crate has no box bounds and ends
//! the run when a trial point cannot be evaluated (residuals `None` → `TerminationReason::User`),
//! whereas here such trials must be rejected and the search continued.

mod parameters;
mod problem;
mod report;
mod solver;
mod statistics;
mod surveys;

pub use parameters::{Laws, Parameter};
pub use problem::Calibration;
pub use report::{
    CalibratedBreakage, CalibratedParameters, CalibratedPressure, CalibratedSelection, CalibratedT10,
    CalibrationReport, FittedParameter, ParameterCorrelation, SurveyFit, VarianceComponents,
};
pub use surveys::{MeasuredEnergy, SieveModel, Survey, SurveyChamber, SurveyZones};

use report::{check_report_finite, survey_fits};
use solver::{validity_edges, EDGE_TOL};
use statistics::{fit, profile_interval, r_squared, statistics, NORMAL_975};

use statrs::distribution::{ContinuousCDF, StudentsT};

use super::{EngineError, Warning, WarningCode};

/// Most surveys one calibration may fit (and, separately, validate).
pub const MAX_SURVEYS: usize = 50;
/// Iterations (Jacobian evaluations) when the request gives none.
pub const DEFAULT_MAX_ITERATIONS: usize = 200;
/// Most iterations a request may ask for: each costs 2p + 1 model runs or more, so 1000 bounds
/// the work at about 25 000 runs of the surveys.
pub const MAX_ITERATIONS: usize = 1000;
/// Correlation beyond which a pair is named in the `correlated_parameters` warning (issue #31);
/// both keep their intervals.
pub const MAX_CORRELATION: f64 = 0.95;
/// Operating work indices outside this range (kWh/t) are remarked: real ores lie at about
/// 7–25 kWh/t (Bond 1961), so 3–40 leaves a wide margin.
pub const WORK_INDEX_RANGE: (f64, f64) = (3.0, 40.0);

/// Fit the problem's parameters to its surveys and report the fit, its statistics and the
/// surveys measured against predicted. Cancellable through [`progress`].
pub fn calibrate(problem: &Calibration) -> Result<CalibrationReport, EngineError> {
    let fit = fit(problem)?;
    let outcome = &fit.outcome;
    let laws = problem.laws_at(&outcome.theta);
    let mut warnings: Vec<Warning> =
        problem.surveys.iter().chain(&problem.validate).flat_map(|s| s.remarks.iter().cloned()).collect();
    if !outcome.termination.converged() {
        warnings.push(Warning::remark(
            WarningCode::NotConverged,
            format!("the fit did not converge: {}", outcome.termination),
        ));
    }
    let p = problem.fit.len();
    let m = fit.m;
    let stats = statistics(&fit.jac);
    let names: Vec<String> = problem.fit.iter().map(|q| q.name().to_string()).collect();
    let not_identifiable: Vec<String> = (0..p).filter(|&j| !stats.identifiable[j]).map(|j| names[j].clone()).collect();
    if !not_identifiable.is_empty() {
        warnings.push(
            Warning::remark(
                WarningCode::NotIdentifiable,
                "the surveys cannot determine these parameters (JᵀJ rank deficient: a relative singular value below \
                 1e-5): they have no interval; fix them or add surveys that vary what they act on"
                    .into(),
            )
            .about(not_identifiable),
        );
    }
    let mut pairs = Vec::new();
    for (a, row) in stats.correlation.iter().enumerate() {
        for (b, &c) in row.iter().enumerate().skip(a + 1) {
            if c.abs() > MAX_CORRELATION {
                pairs.push(format!("{}~{}", names[stats.correlated[a]], names[stats.correlated[b]]));
            }
        }
    }
    if !pairs.is_empty() {
        warnings.push(
            Warning::remark(
                WarningCode::CorrelatedParameters,
                format!(
                    "these pairs of parameters correlate beyond {MAX_CORRELATION}: their intervals are marginal and \
                     wide together, the surveys determine a combination better than either"
                ),
            )
            .about(pairs),
        );
    }
    let estimated = fit.estimated.iter().any(|&e| e);
    // Known variances: the normal quantile; estimated ones: Student t with m − p degrees of freedom.
    let quantile = if !estimated {
        Some(NORMAL_975)
    } else if m > p && fit.dof_estimated.is_some() {
        StudentsT::new(0.0, 1.0, (m - p) as f64).ok().map(|d| d.inverse_cdf(0.975)).filter(|t| t.is_finite())
    } else {
        None
    };
    if quantile.is_none() {
        warnings.push(Warning::remark(
            WarningCode::NoIntervals,
            format!(
                "{m} residuals for {p} fitted parameters: no degrees of freedom to estimate the residual variance, so \
                 no standard errors or intervals"
            ),
        ));
    }
    let mut fitted = Vec::with_capacity(p);
    let mut at_bound = Vec::new();
    for (j, &q) in problem.fit.iter().enumerate() {
        let value = outcome.theta[j];
        let (low, high) = problem.bounds[j];
        let on_bound = value <= low || value >= high;
        if on_bound {
            at_bound.push(names[j].clone());
        }
        let std_error = stats.variance[j].zip(quantile).map(|(v, _)| v.sqrt());
        let wald95 = std_error.zip(quantile).map(|(se, t)| [value - t * se, value + t * se]);
        let profile = match std_error.zip(quantile) {
            Some((se, t)) => Some(profile_interval(problem, &fit, j, t, se)?),
            None => None,
        };
        fitted.push(FittedParameter {
            name: names[j].clone(),
            value,
            start: q.get(&problem.start),
            std_error,
            ci95: profile.map(|p| p.0),
            ci95_clipped: profile.map(|p| p.1),
            wald95,
            at_bound: on_bound,
            identifiable: stats.identifiable[j],
            lower: Some(low).filter(|v| v.is_finite()),
            upper: Some(high).filter(|v| v.is_finite()),
        });
    }
    if !at_bound.is_empty() {
        warnings.push(
            Warning::remark(
                WarningCode::AtBound,
                "these parameters ended on a bound: the optimum may lie beyond it; their profile intervals stop \
                 at it (`ci95_clipped`)"
                    .into(),
            )
            .about(at_bound),
        );
    }
    let on_edge: Vec<String> = (validity_edges(problem, &outcome.theta).into_iter())
        .filter(|e| e.margin <= EDGE_TOL)
        .map(|e| e.condition.to_string())
        .collect();
    if !on_edge.is_empty() {
        warnings.push(
            Warning::remark(
                WarningCode::OnValidityEdge,
                "the optimum lies on the edge of the laws' validity: the fit is constrained there, and the optimum \
                 of the unconstrained model may lie beyond it; profile intervals stop at it (`ci95_clipped`)"
                    .into(),
            )
            .about(on_edge),
        );
    }
    let correlation = ParameterCorrelation {
        parameters: stats.correlated.iter().map(|&j| names[j].clone()).collect(),
        matrix: stats.correlation,
    };
    let surveys = survey_fits(&problem.surveys, &laws, fit.iterations, &mut warnings)?;
    let validation = survey_fits(&problem.validate, &laws, fit.iterations, &mut warnings)?;
    let raw: Vec<f64> = outcome.residuals.iter().zip(&fit.white.scale).map(|(r, s)| r / s).collect();
    let objective = raw.iter().zip(&fit.informative).filter(|(_, inf)| **inf).map(|(r, _)| r * r).sum();
    let variance = VarianceComponents {
        passing: fit.estimated[0].then_some(fit.white.variance[0]),
        energy: fit.estimated[1].then_some(fit.white.variance[1]),
    };
    let report = CalibrationReport {
        parameters: CalibratedParameters::from(&laws),
        fitted,
        correlation,
        surveys,
        objective,
        chi_square: outcome.ssr,
        sieve_model: problem.sieve_model.name().to_string(),
        variance,
        iterations: fit.iterations,
        converged: outcome.termination.converged(),
        termination: outcome.termination.to_string(),
        r_squared: r_squared(problem, &fit, objective),
        dof: m.saturating_sub(p),
        residual_count: m,
        validation,
        warnings,
    };
    check_report_finite(&report)?;
    Ok(report)
}
