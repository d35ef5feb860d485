//! The fit's statistics: feasible-GLS reweighting rounds, leverages, the scaled covariance with
//! its null space, and the profile-likelihood intervals (MODEL.md §8).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use super::problem::{jacobian, layout, trial, Calibration, Kind, Row, Trial, Whitening};
use super::solver::{levenberg_marquardt, Outcome};
use super::surveys::SieveModel;
use crate::engine::EngineError;

/// Eigenvalue of the scaled JᵀJ (unit diagonal, trace p) below which it counts as rank
/// deficient: a scaled singular value of 1e-5, well above the ~1e-10 error of the central
/// differences and below any combination a survey resolves.
const RANK_TOLERANCE: f64 = 1e-10;
/// A parameter with a component above this in a null-space eigenvector of the scaled JᵀJ
/// takes part in the deficiency and is reported not identifiable.
const NULL_COMPONENT: f64 = 0.1;

/// Rounds of reweighting (variance components, multinomial weights) before the fit stops with
/// the latest weights (feasible GLS usually settles in a few).
const MAX_ROUNDS: usize = 30;
/// Relative change of every weight below which the reweighting has converged.
const ROUND_TOL: f64 = 1e-6;
/// Smallest variance component (a standard deviation of 1e-12 of a fraction, or relative):
/// noise-free data keep finite weights.
const VARIANCE_FLOOR: f64 = 1e-24;

/// Profile evaluations per interval end before the Wald end is kept for it.
const PROFILE_EVALUATIONS: usize = 12;
/// Relative tolerance on the profile's signed root τ at an interval end.
const PROFILE_TOL: f64 = 1e-4;

/// The fit at its final weights: the search's outcome, the whitening it used, the Jacobian at
/// the optimum and which residuals count.
pub(super) struct Fit {
    pub(super) outcome: Outcome,
    pub(super) white: Whitening,
    pub(super) jac: DMatrix<f64>,
    /// False for a residual that is zero (within [`ZERO_RESIDUAL`](super::problem::ZERO_RESIDUAL)) at the optimum and in every
    /// Jacobian trial (a sieve above the feed's top size: passing 1 whatever the parameters): it
    /// does not count in m.
    pub(super) informative: Vec<bool>,
    /// Residual count m: informative rows, less one per survey for the sum of its fractions
    /// (multinomial).
    pub(super) m: usize,
    /// Whether each kind's variance was estimated (some informative row states no sd).
    pub(super) estimated: [bool; 2],
    /// Leverage-corrected degrees of freedom of the estimated rows; `None` when ≤ 0.
    pub(super) dof_estimated: Option<f64>,
    pub(super) iterations: usize,
}

/// Fit by feasible generalised least squares (MODEL.md §8): Levenberg–Marquardt at fixed
/// weights; then each kind's variance component `σ_g² = Σ_g r² / (m_g − Σ_g h_ii)` (its own
/// squared residuals over its count less its share of the leverages h_ii of the hat matrix,
/// Carroll & Ruppert 1988 §2.3) and, with the multinomial model, π at the new optimum; refit
/// from there until the weights stop changing. A kind whose own degrees of freedom are below 1
/// shares one pooled component with the other estimated kind.
pub(super) fn fit(problem: &Calibration) -> Result<Fit, EngineError> {
    let rows = layout(problem);
    let mut theta = DVector::from_iterator(problem.fit.len(), problem.fit.iter().map(|q| q.get(&problem.start)));
    let ones = vec![1.0; rows.len()];
    let mut white = Whitening::new(problem, &rows, [1.0, 1.0], ones.clone());
    if problem.sieve_model != SieveModel::Cumulative {
        if let Trial::Valid { predictions, .. } = trial(problem, &theta, &white, 0)? {
            white = Whitening::new(problem, &rows, [1.0, 1.0], Whitening::pearson(problem, &predictions))
                .projected(problem, &predictions);
        }
    }
    let mut iterations = 0;
    for round in 0..MAX_ROUNDS {
        let outcome = levenberg_marquardt(problem, &white, theta, None, iterations)?;
        iterations += outcome.iterations;
        let (jac, informative) = jacobian(problem, &outcome.theta, &outcome.residuals, &white, None, iterations)?;
        let leverage = leverages(&jac);
        let mut ssr = [0.0; 2];
        let mut count = [0.0; 2];
        let mut lev = [0.0; 2];
        let mut estimated = [false; 2];
        for (i, row) in rows.iter().enumerate().filter(|(i, r)| r.estimated && informative[*i]) {
            let g = row.kind.index();
            // (r̃ σ_g)² = w r² c²: the row's squared residual in units of its kind's variance.
            ssr[g] += (outcome.residuals[i] * white.variance[g].sqrt()).powi(2);
            count[g] += 1.0;
            lev[g] += leverage[i];
            estimated[g] = true;
        }
        let constraints = sum_constraints(problem, &rows, &informative);
        count[0] -= constraints.0;
        let m = informative.iter().filter(|&&b| b).count() - constraints.1;
        let dof = [count[0] - lev[0], count[1] - lev[1]];
        let total_dof: f64 = (0..2).filter(|&g| estimated[g]).map(|g| dof[g]).sum();
        let mut variance = white.variance;
        if estimated.iter().any(|&e| e) && total_dof > 0.0 {
            if estimated.iter().zip(&dof).all(|(&e, &d)| !e || d >= 1.0) {
                for g in 0..2 {
                    if estimated[g] {
                        variance[g] = (ssr[g] / dof[g]).max(VARIANCE_FLOOR);
                    }
                }
            } else {
                // Pooled: one component for both kinds, in the current ratio of the two.
                let factor = (ssr[0] / white.variance[0] + ssr[1] / white.variance[1]) / total_dof;
                for (v, w) in variance.iter_mut().zip(&white.variance) {
                    *v = (w * factor).max(VARIANCE_FLOOR);
                }
            }
        }
        let pearson = match problem.sieve_model {
            SieveModel::Multinomial => Whitening::pearson(problem, &outcome.predictions),
            SieveModel::Cumulative | SieveModel::Retained => ones.clone(),
        };
        let next = Whitening::new(problem, &rows, variance, pearson).projected(problem, &outcome.predictions);
        let close =
            |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(a, b)| (a - b).abs() <= ROUND_TOL * b.abs().max(ROUND_TOL));
        let settled = close(&next.scale, &white.scale)
            && next.projections.iter().zip(&white.projections).all(|(a, b)| close(&a.1, &b.1));
        if settled || !outcome.termination.converged() || round + 1 == MAX_ROUNDS {
            let dof_estimated = (total_dof > 0.0).then_some(total_dof);
            return Ok(Fit { outcome, white, jac, informative, m, estimated, dof_estimated, iterations });
        }
        theta = outcome.theta;
        white = next;
    }
    unreachable!("the last round returns")
}

/// The retained fractions of a survey sum to 1 (multinomial, retained), a constraint on its informative classes:
/// (the count among rows whose variance is estimated, the count among all rows).
pub(super) fn sum_constraints(problem: &Calibration, rows: &[Row], informative: &[bool]) -> (f64, usize) {
    if problem.sieve_model == SieveModel::Cumulative {
        return (0.0, 0);
    }
    let (mut estimated, mut all) = (0.0, 0);
    for s in 0..problem.surveys.len() {
        let any = rows.iter().zip(informative).any(|(r, &inf)| inf && r.survey == s && r.kind == Kind::Passing);
        if any {
            all += 1;
            if problem.surveys[s].product_sd.is_none() {
                estimated += 1.0;
            }
        }
    }
    (estimated, all)
}

/// Diagonal of the hat matrix `J (JᵀJ)⁺ Jᵀ` (its trace is the rank of J).
pub(super) fn leverages(jac: &DMatrix<f64>) -> Vec<f64> {
    let inverse = ScaledInverse::of(jac);
    jac.row_iter()
        .map(|row| {
            let x: Vec<f64> = (0..jac.ncols()).map(|a| row[a] / inverse.norms[a].max(f64::MIN_POSITIVE)).collect();
            let mut h = 0.0;
            for a in 0..x.len() {
                for b in 0..x.len() {
                    h += x[a] * inverse.inv[(a, b)] * x[b];
                }
            }
            h
        })
        .collect()
}

/// `(JᵀJ)⁺` in the unit-diagonal scaling (so the units of k2 and α1 do not matter): eigenvalues
/// below [`RANK_TOLERANCE`] dropped (a true rank deficiency); `null` marks every parameter with a
/// component above [`NULL_COMPONENT`] in a dropped eigenvector, or a zero column.
pub(super) struct ScaledInverse {
    pub(super) norms: Vec<f64>,
    pub(super) inv: DMatrix<f64>,
    pub(super) null: Vec<bool>,
}

impl ScaledInverse {
    pub(super) fn of(jac: &DMatrix<f64>) -> Self {
        let p = jac.ncols();
        let jtj = jac.tr_mul(jac);
        let norms: Vec<f64> = (0..p).map(|j| jtj[(j, j)].max(0.0).sqrt()).collect();
        let largest = norms.iter().copied().fold(0.0, f64::max);
        let mut null: Vec<bool> = norms.iter().map(|&n| !(n > 0.0 && n > 1e-12 * largest)).collect();
        let scaled =
            DMatrix::from_fn(p, p, |a, b| if null[a] || null[b] { 0.0 } else { jtj[(a, b)] / (norms[a] * norms[b]) });
        let eigen = SymmetricEigen::new(scaled);
        let mut inv = DMatrix::zeros(p, p);
        for (k, &value) in eigen.eigenvalues.iter().enumerate() {
            let v = eigen.eigenvectors.column(k);
            if value < RANK_TOLERANCE {
                for a in 0..p {
                    if v[a].abs() > NULL_COMPONENT {
                        null[a] = true;
                    }
                }
            } else {
                inv += v * v.transpose() / value;
            }
        }
        Self { norms, inv, null }
    }
}

/// z(0.975) of the standard normal.
pub(super) const NORMAL_975: f64 = 1.959_963_984_540_054;

/// What the linearisation at the optimum tells.
pub(super) struct Statistics {
    pub(super) identifiable: Vec<bool>,
    /// Cov_jj of the identifiable j: the full (marginal) covariance, no parameter held.
    pub(super) variance: Vec<Option<f64>>,
    /// Indices (into `fit`) of the rows/columns of `correlation`.
    pub(super) correlated: Vec<usize>,
    pub(super) correlation: Vec<Vec<f64>>,
}

/// Identifiability, covariance and correlation from the whitened Jacobian at the optimum:
/// `Cov = (J̃ᵀJ̃)⁺` (the variances are in the whitening), see [`ScaledInverse`].
pub(super) fn statistics(jac: &DMatrix<f64>) -> Statistics {
    let si = ScaledInverse::of(jac);
    let p = jac.ncols();
    let identifiable: Vec<bool> = si.null.iter().map(|&n| !n).collect();
    let kept: Vec<usize> = (0..p).filter(|&j| identifiable[j] && si.inv[(j, j)] > 0.0).collect();
    let mut variance = vec![None; p];
    for &j in &kept {
        variance[j] = Some(si.inv[(j, j)] / (si.norms[j] * si.norms[j]));
    }
    let correlation = kept
        .iter()
        .map(|&a| kept.iter().map(|&b| si.inv[(a, b)] / (si.inv[(a, a)] * si.inv[(b, b)]).sqrt()).collect())
        .collect();
    Statistics { identifiable, variance, correlated: kept, correlation }
}

/// The profile-likelihood 95 % interval of parameter j (Bates & Watts 1988 §6.1): the θ_j whose
/// best refit of the others keeps `S(θ_j) − S_min ≤ t²` (t the quantile of the Wald interval:
/// the F(1, m − p) criterion, or χ²(1) with known variances), each end clipped at the bound or at
/// the edge of the laws' validity (`true` in the second array). The signed root
/// `τ = √(S − S_min)` is nearly linear in θ_j, so each end is found by regula falsi on τ = t
/// from the Wald end; an end not found in [`PROFILE_EVALUATIONS`] refits stays the Wald end.
pub(super) fn profile_interval(
    problem: &Calibration,
    fit: &Fit,
    j: usize,
    t: f64,
    se: f64,
) -> Result<([f64; 2], [bool; 2]), EngineError> {
    let (low, high) = problem.bounds[j];
    let (lo, lo_clipped) = profile_end(problem, fit, j, -1.0, low, t, se)?;
    let (hi, hi_clipped) = profile_end(problem, fit, j, 1.0, high, t, se)?;
    Ok(([lo, hi], [lo_clipped, hi_clipped]))
}

pub(super) fn profile_end(
    problem: &Calibration,
    fit: &Fit,
    j: usize,
    sign: f64,
    limit: f64,
    t: f64,
    se: f64,
) -> Result<(f64, bool), EngineError> {
    let centre = fit.outcome.theta[j];
    let s_min = fit.outcome.ssr;
    let reach = (limit - centre).abs();
    let wald = (centre + sign * (t * se).min(reach), false);
    if reach == 0.0 {
        return Ok((centre, true));
    }
    let tau = |x: f64| -> Result<Option<f64>, EngineError> {
        let mut theta = fit.outcome.theta.clone();
        theta[j] = centre + sign * x;
        match levenberg_marquardt(problem, &fit.white, theta, Some(j), fit.iterations) {
            Ok(o) => Ok(Some((o.ssr - s_min).max(0.0).sqrt())),
            Err(EngineError::Invalid(_)) => Ok(None),
            Err(e) => Err(e),
        }
    };
    // Bracket: τ(below) < t ≤ τ(above) (or `above` invalid); x the distance from the optimum.
    let mut below = (0.0, 0.0);
    let mut above: Option<(f64, Option<f64>)> = None;
    let mut x = (t * se).min(reach);
    for _ in 0..PROFILE_EVALUATIONS {
        match tau(x)? {
            Some(v) if (v - t).abs() <= PROFILE_TOL * t => return Ok((centre + sign * x, false)),
            Some(v) if v < t => {
                if x >= reach {
                    return Ok((limit, true));
                }
                below = (x, v);
            }
            v => above = Some((x, v)),
        }
        x = match above {
            // Regula falsi between the two sides.
            Some((xa, Some(va))) => below.0 + (xa - below.0) * (t - below.1) / (va - below.1),
            // The valid edge lies between: bisect; close enough, the interval stops there.
            Some((xa, None)) => {
                if xa - below.0 <= PROFILE_TOL * xa {
                    return Ok((centre + sign * below.0, true));
                }
                0.5 * (below.0 + xa)
            }
            // Not reached yet: extrapolate the straight τ through the origin (at most ×4).
            None => (below.0 * (t / below.1.max(f64::MIN_POSITIVE)).min(4.0)).min(reach),
        };
    }
    Ok(wald)
}

/// `1 − SSR/SST` over the counted residuals, SST the weighted scatter of their observations
/// about the weighted mean.
pub(super) fn r_squared(problem: &Calibration, fit: &Fit, ssr: f64) -> Option<f64> {
    let mut observations = Vec::new();
    for s in &problem.surveys {
        match problem.sieve_model {
            SieveModel::Cumulative => observations.extend(s.product.passing().into_iter().map(|y| (y, s.weight))),
            SieveModel::Multinomial | SieveModel::Retained => {
                observations.extend(s.product.retained().iter().map(|&y| (y, s.weight)))
            }
        }
        if s.energy.is_some() {
            observations.push((1.0, s.weight));
        }
    }
    let observations: Vec<(f64, f64)> =
        observations.into_iter().zip(&fit.informative).filter(|(_, inf)| **inf).map(|(o, _)| o).collect();
    let total_weight: f64 = observations.iter().map(|o| o.1).sum();
    let mean = observations.iter().map(|(y, w)| y * w).sum::<f64>() / total_weight;
    let sst: f64 = observations.iter().map(|(y, w)| w * (y - mean).powi(2)).sum();
    (sst > 0.0 && sst.is_finite()).then(|| 1.0 - ssr / sst)
}
