//! Levenberg–Marquardt with box bounds and the laws' validity as an active set of linear edges
//! (MODEL.md §8), ending with a typed [`Termination`].

use nalgebra::{DMatrix, DVector};

use super::parameters::Parameter;
use super::problem::{jacobian, trial, Calibration, Prediction, Trial, Whitening};
use crate::engine::EngineError;
use crate::model::validation::ValidationError;

/// Trials per iteration with a growing damping before the search gives up (λ grows ×4 each).
const MAX_TRIALS: usize = 40;
/// Relative reduction of the objective below which the fit has converged (actual and
/// predicted both; MINPACK's ftol at ~70 ε, so rounding stops it rather than iterations).
const FTOL: f64 = 1e-14;
/// Relative scaled step below which the fit has converged (MINPACK's xtol).
const XTOL: f64 = 1e-12;
/// Cosine between the residual vector and any free Jacobian column below which the fit has
/// converged (MINPACK's gtol).
const GTOL: f64 = 1e-12;

/// Margin below which a point is on an edge of the laws' validity (the margins m, κ, 1 − κ and
/// α2 − α1 are dimensionless and of order one).
pub(super) const EDGE_TOL: f64 = 1e-7;
/// Fraction of the way to an edge a step stops short of it: a point on an edge keeps the strict
/// m > 0 and α1 < α2.
const EDGE_BACKOFF: f64 = 1e-9;

/// Initial damping λ relative to the scaled curvature (Marquardt's diag(JᵀJ) scaling).
const LAMBDA_START: f64 = 1e-3;

/// How the search ended.
#[derive(Debug, Clone)]
pub(super) struct Outcome {
    pub(super) theta: DVector<f64>,
    /// Whitened residuals at `theta`.
    pub(super) residuals: DVector<f64>,
    /// Σ r̃² at `theta`.
    pub(super) ssr: f64,
    pub(super) predictions: Vec<Prediction>,
    pub(super) iterations: usize,
    pub(super) termination: Termination,
}

/// Why the search stopped: a convergence test met, or not (the report's `termination` is its
/// text, and `converged` is [`Termination::converged`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Termination {
    ZeroResiduals,
    GradientVanishes,
    GradientVanishesOnEdge,
    StepBelowTolerance,
    NoDecrease,
    BlockedByEdge,
    DampingExhausted,
    MaxIterations(usize),
}

impl Termination {
    pub(super) fn converged(self) -> bool {
        !matches!(self, Termination::BlockedByEdge | Termination::DampingExhausted | Termination::MaxIterations(_))
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::ZeroResiduals => f.write_str("the residuals are zero"),
            Termination::GradientVanishes => f.write_str("the gradient vanishes on the free parameters"),
            Termination::GradientVanishesOnEdge => {
                f.write_str("the gradient vanishes along the edge of the laws' validity")
            }
            Termination::StepBelowTolerance => f.write_str("the step is below the relative tolerance"),
            Termination::NoDecrease => f.write_str("the objective no longer decreases"),
            Termination::BlockedByEdge => f.write_str(
                "the search is blocked by the edge of the laws' validity (m ≤ 0, κ ∉ [0, 1] or α1 ≥ α2 in some \
                 zone): the optimum may lie outside the valid region; bound or fix a parameter",
            ),
            Termination::DampingExhausted => f.write_str(
                "no valid step reduces the objective (damping exhausted): the surveys may not constrain the fitted \
                 parameters, or the optimum lies on the edge of the laws' validity",
            ),
            Termination::MaxIterations(n) => write!(f, "max_iterations ({n}) reached"),
        }
    }
}

/// The damped normal equations of one iteration on the free parameters, in the coordinates z of
/// the steps `N z` along the active edges (N = I without any): `(Jᵀ J + λ Nᵀ D² N) z = −Nᵀ g`.
/// Without edges (`basis: None`) it does the unconstrained arithmetic itself rather than multiply
/// by an identity, so fits that never reach an edge stay bit for bit what they were.
pub(super) struct DampedNormal {
    pub(super) basis: Option<DMatrix<f64>>,
    pub(super) jtj: DMatrix<f64>,
    pub(super) gradient: DVector<f64>,
    /// The column norms of J N (the gradient test's scale).
    pub(super) columns: Vec<f64>,
}

impl DampedNormal {
    pub(super) fn new(jf: &DMatrix<f64>, gf: &DVector<f64>, basis: Option<DMatrix<f64>>) -> Self {
        let (jtj, gradient, columns) = match &basis {
            None => (jf.tr_mul(jf), gf.clone(), jf.column_iter().map(|c| c.norm()).collect()),
            Some(n) => {
                let jn = jf * n;
                (jn.tr_mul(&jn), n.tr_mul(gf), jn.column_iter().map(|c| c.norm()).collect())
            }
        };
        Self { basis, jtj, gradient, columns }
    }

    /// The step δ_F of the free parameters at damping λ with Marquardt's scale `D_F`; `None` when
    /// the damped matrix is not positive definite.
    pub(super) fn step(&self, lambda: f64, scale: &[f64]) -> Option<DVector<f64>> {
        match &self.basis {
            None => {
                let mut a = self.jtj.clone();
                for (k, d) in scale.iter().enumerate() {
                    a[(k, k)] += lambda * d * d;
                }
                Some(a.cholesky()?.solve(&(-&self.gradient)))
            }
            Some(n) => {
                let d2 = DMatrix::from_diagonal(&DVector::from_iterator(scale.len(), scale.iter().map(|d| d * d)));
                let a = &self.jtj + n.tr_mul(&(d2 * n)) * lambda;
                Some(n * a.cholesky()?.solve(&(-&self.gradient)))
            }
        }
    }
}

/// One condition of the laws' validity, `margin + normal · δ ≥ 0` for a step δ of the fitted
/// parameters (each condition is linear in them at fixed zones).
pub(super) struct Edge {
    pub(super) margin: f64,
    pub(super) normal: DVector<f64>,
    pub(super) condition: EdgeCondition,
}

/// Which condition an [`Edge`] is, at which compression ratio ε; spelled out only in the
/// `on_validity_edge` warning.
#[derive(Debug, Clone, Copy)]
pub(super) enum EdgeCondition {
    SelectionOrder,
    BreakageExponent(f64),
    BreakageWeightLow(f64),
    BreakageWeightHigh(f64),
}

impl std::fmt::Display for EdgeCondition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            EdgeCondition::SelectionOrder => write!(f, "selection: α1 < α2"),
            EdgeCondition::BreakageExponent(e) => write!(f, "breakage: m = a1 + a2 ε > 0 at ε = {e:.4}"),
            EdgeCondition::BreakageWeightLow(e) => write!(f, "breakage: κ = a3 + a4 ε ≥ 0 at ε = {e:.4}"),
            EdgeCondition::BreakageWeightHigh(e) => write!(f, "breakage: κ = a3 + a4 ε ≤ 1 at ε = {e:.4}"),
        }
    }
}

/// The conditions of the laws' validity at θ that a fitted parameter moves (MODEL.md §6):
/// m = a1 + a2 ε > 0 and 0 ≤ κ = a3 + a4 ε ≤ 1 at the smallest and the largest ε of the
/// compressing zones of every survey (both are linear in ε, so the extremes bound every zone),
/// and α1 < α2. The zones are those at θ: a chamber's move with the pressure law, and the trial of
/// a step then decides.
pub(super) fn validity_edges(problem: &Calibration, theta: &DVector<f64>) -> Vec<Edge> {
    let laws = problem.laws_at(theta);
    let p = problem.fit.len();
    let mut edges = Vec::new();
    let mut push = |margin: f64, terms: &[(Parameter, f64)], condition: EdgeCondition| {
        let mut normal = DVector::zeros(p);
        for &(q, c) in terms {
            if let Some(j) = problem.fit.iter().position(|&f| f == q) {
                normal[j] += c;
            }
        }
        if margin.is_finite() && normal.iter().any(|&c| c != 0.0) {
            edges.push(Edge { margin, normal, condition });
        }
    };
    let s = laws.selection;
    push(s.alpha2 - s.alpha1, &[(Parameter::Alpha2, 1.0), (Parameter::Alpha1, -1.0)], EdgeCondition::SelectionOrder);
    if let Some(b) = laws.breakage.seed() {
        let (least, most) = (problem.surveys.iter().chain(&problem.validate))
            .filter_map(|survey| survey.compression_ratios(&laws.pressure))
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), e| (l.min(e), h.max(e)));
        let extremes: &[f64] = if least < most {
            &[least, most]
        } else if least == most {
            &[least]
        } else {
            &[]
        };
        for &e in extremes {
            let (m, kappa) = (b.a1 + b.a2 * e, b.a3 + b.a4 * e);
            let (a1, a2) = ((Parameter::A1, 1.0), (Parameter::A2, e));
            push(m, &[a1, a2], EdgeCondition::BreakageExponent(e));
            push(kappa, &[(Parameter::A3, 1.0), (Parameter::A4, e)], EdgeCondition::BreakageWeightLow(e));
            push(1.0 - kappa, &[(Parameter::A3, -1.0), (Parameter::A4, -e)], EdgeCondition::BreakageWeightHigh(e));
        }
    }
    edges
}

/// The edges among `candidates` (those the point is on) that block the descent of the free
/// parameters: released one at a time, the most negative first, until every KKT multiplier μ of
/// `g_F = Σ μ_i a_i,F` (least squares) is positive (an active-set step: Nocedal & Wright 2006
/// §16.5). At a single edge this is the rule of a bound: held when −g points out.
pub(super) fn binding_edges(
    edges: &[Edge],
    mut candidates: Vec<usize>,
    free: &[usize],
    gf: &DVector<f64>,
) -> Vec<usize> {
    candidates.retain(|&i| free.iter().any(|&j| edges[i].normal[j] != 0.0));
    while !candidates.is_empty() {
        let normals = DMatrix::from_fn(free.len(), candidates.len(), |k, c| edges[candidates[c]].normal[free[k]]);
        let Ok(mu) = normals.svd(true, true).solve(gf, 1e-12) else {
            candidates.clear();
            break;
        };
        let (worst, &least) = mu.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).expect("not empty");
        if least > 0.0 {
            break;
        }
        candidates.remove(worst);
    }
    candidates
}

/// An orthonormal basis (columns) of the free steps that keep the margin of every `active`
/// edge: the null space of their normals on the free parameters.
pub(super) fn edge_basis(edges: &[Edge], active: &[usize], free: &[usize]) -> DMatrix<f64> {
    let normals = DMatrix::from_fn(active.len(), free.len(), |c, k| edges[active[c]].normal[free[k]]);
    let eigen = normals.tr_mul(&normals).symmetric_eigen();
    let largest = eigen.eigenvalues.amax();
    let null: Vec<usize> = (0..free.len()).filter(|&k| eigen.eigenvalues[k] <= 1e-12 * largest).collect();
    eigen.eigenvectors.select_columns(&null)
}

/// Projected Levenberg–Marquardt on the whitened residuals from `theta`, `held` (if any) kept at
/// its value, with Marquardt's scaling `D = diag(max column norms of J)`: parameters at a bound
/// whose gradient points outwards are held, the damped step `(J_Fᵀ J_F + λ D_F²) δ = −J_Fᵀ r` of
/// the free ones is clamped to the box, and a trial is accepted only when valid and reducing the
/// objective; λ follows Nielsen's gain-ratio rule.
pub(super) fn levenberg_marquardt(
    problem: &Calibration,
    white: &Whitening,
    theta: DVector<f64>,
    held: Option<usize>,
    first_iteration: usize,
) -> Result<Outcome, EngineError> {
    let p = problem.fit.len();
    let mut theta = theta;
    let (mut r, mut ssr, mut predictions) = match trial(problem, &theta, white, first_iteration)? {
        Trial::Valid { residuals, ssr, predictions } => (residuals, ssr, predictions),
        Trial::Invalid => {
            return Err(EngineError::Invalid(ValidationError::new("fit", "the start values cannot be evaluated")))
        }
    };
    let mut diag = DVector::<f64>::zeros(p);
    let mut lambda = LAMBDA_START;
    let mut nu = 2.0;
    let last = first_iteration + problem.max_iterations;
    macro_rules! finish {
        ($iterations:expr, $termination:expr) => {
            return Ok(Outcome {
                theta,
                residuals: r,
                ssr,
                predictions,
                iterations: $iterations - first_iteration,
                termination: $termination,
            })
        };
    }
    for iteration in first_iteration..last {
        if ssr == 0.0 {
            finish!(iteration, Termination::ZeroResiduals);
        }
        let (jac, _) = jacobian(problem, &theta, &r, white, held, iteration)?;
        let gradient = jac.tr_mul(&r);
        for j in 0..p {
            let norm = jac.column(j).norm();
            diag[j] = diag[j].max(if norm > 0.0 { norm } else { 1.0 });
        }
        // Held: at a bound with the descent direction −g pointing out of the box.
        let free: Vec<usize> = (0..p)
            .filter(|&j| {
                let (low, high) = problem.bounds[j];
                Some(j) != held && !((theta[j] <= low && gradient[j] > 0.0) || (theta[j] >= high && gradient[j] < 0.0))
            })
            .collect();
        // The edges of the laws' validity the point is on and that block the descent: steps keep
        // their margins (an active set, like the held bounds); any other edge stops a step short.
        let edges = validity_edges(problem, &theta);
        let on_edge: Vec<usize> = (0..edges.len()).filter(|&i| edges[i].margin <= EDGE_TOL).collect();
        let jf = jac.select_columns(&free);
        let gf = DVector::from_iterator(free.len(), free.iter().map(|&j| gradient[j]));
        let mut active = binding_edges(&edges, on_edge, &free, &gf);
        let scale: Vec<f64> = free.iter().map(|&j| diag[j]).collect();
        let mut normal = DampedNormal::new(&jf, &gf, (!active.is_empty()).then(|| edge_basis(&edges, &active, &free)));
        let r_norm = ssr.sqrt();
        let cosine = (0..normal.gradient.len())
            .map(|k| {
                let c = normal.columns[k];
                if c > 0.0 {
                    (normal.gradient[k] / (c * r_norm)).abs()
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        if free.is_empty() || cosine <= GTOL {
            let termination =
                if active.is_empty() { Termination::GradientVanishes } else { Termination::GradientVanishesOnEdge };
            finish!(iteration, termination);
        }
        let theta_scale = theta.component_mul(&diag).norm();
        let mut accepted = false;
        let mut hit_invalid = false;
        for _ in 0..MAX_TRIALS {
            let Some(delta) = normal.step(lambda, &scale) else {
                lambda *= nu;
                nu *= 2.0;
                continue;
            };
            let mut candidate = theta.clone();
            for (k, &j) in free.iter().enumerate() {
                let (low, high) = problem.bounds[j];
                candidate[j] = (theta[j] + delta[k]).clamp(low, high);
            }
            let mut step = &candidate - &theta;
            // The first other edge the step would cross, and how far along the step it lies.
            let crossing = (edges.iter().enumerate())
                .filter(|(i, e)| !active.contains(i) && e.margin >= 0.0)
                .filter_map(|(i, e)| {
                    let slope = e.normal.dot(&step);
                    (slope < 0.0).then(|| (i, e.margin / -slope))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, reach)) = crossing.filter(|c| c.1 < 1.0) {
                if edges[i].margin <= EDGE_TOL {
                    // A released edge that this damped step would cross at once: keep it too.
                    active.push(i);
                    normal = DampedNormal::new(&jf, &gf, Some(edge_basis(&edges, &active, &free)));
                    continue;
                }
                step *= reach * (1.0 - EDGE_BACKOFF);
                candidate = &theta + &step;
            }
            let step_scaled = step.component_mul(&diag).norm();
            if step_scaled <= XTOL * theta_scale.max(f64::MIN_POSITIVE) {
                if hit_invalid {
                    finish!(iteration + 1, Termination::BlockedByEdge);
                }
                finish!(iteration + 1, Termination::StepBelowTolerance);
            }
            // Predicted SSR of the linear model, ‖r + J s‖².
            let predicted = ssr - (&r + &jac * &step).norm_squared();
            match trial(problem, &candidate, white, iteration)? {
                Trial::Valid { residuals, ssr: new_ssr, predictions: new_predictions }
                    if new_ssr < ssr && predicted > 0.0 =>
                {
                    let rho = (ssr - new_ssr) / predicted;
                    let actual_rel = (ssr - new_ssr) / ssr;
                    let predicted_rel = predicted / ssr;
                    theta = candidate;
                    r = residuals;
                    ssr = new_ssr;
                    predictions = new_predictions;
                    lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                    nu = 2.0;
                    accepted = true;
                    if actual_rel <= FTOL && predicted_rel <= FTOL {
                        finish!(iteration + 1, Termination::NoDecrease);
                    }
                    break;
                }
                rejected => {
                    hit_invalid |= matches!(rejected, Trial::Invalid);
                    lambda *= nu;
                    nu *= 2.0;
                }
            }
        }
        if !accepted {
            finish!(iteration + 1, Termination::DampingExhausted);
        }
    }
    finish!(last, Termination::MaxIterations(problem.max_iterations))
}
