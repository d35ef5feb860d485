//! The problem: validated surveys, parameters and bounds; the model run per survey, the
//! residual layout, the whitening and the finite-difference Jacobian.

use nalgebra::{DMatrix, DVector};

use super::parameters::{Laws, Parameter};
use super::surveys::{SieveModel, Survey};
use super::{MAX_ITERATIONS, MAX_SURVEYS};
use crate::engine::progress;
use crate::engine::EngineError;
use crate::model::comminution::Distribution;
use crate::model::validation::{FieldPath, ValidationError};

/// Relative finite-difference step `η^{1/3}` (η = f64 epsilon): the step that balances the
/// O(h²) truncation of a central difference against rounding O(η/h).
const FD_STEP: f64 = 6.055_454_452_393_343e-6;
/// Smallest predicted retained fraction π of a class in the multinomial weights 1/π: a class the
/// model empties but the sieve did not keeps a finite weight (expected counts below 1 in 10⁴).
const PI_FLOOR: f64 = 1e-4;
/// Largest residual (a fraction, or relative for an energy) that counts as zero when telling
/// residuals that carry no information: 1 − Σ f of a passing of 100 % rounds to ~1e-16.
pub(super) const ZERO_RESIDUAL: f64 = 1e-12;

/// A validated calibration problem.
#[derive(Debug, Clone)]
pub struct Calibration {
    pub surveys: Vec<Survey>,
    /// Surveys predicted with the fitted parameters, not fitted.
    pub validate: Vec<Survey>,
    /// Start values of the fitted parameters and values of the others.
    pub start: Laws,
    pub fit: Vec<Parameter>,
    /// Bounds `(low, high)` of each fitted parameter, in the order of `fit`.
    pub bounds: Vec<(f64, f64)>,
    pub max_iterations: usize,
    /// How the sieve data enter the fit (default [`SieveModel::Retained`]).
    pub sieve_model: SieveModel,
}

impl Calibration {
    /// Checks: 1–[`MAX_SURVEYS`] surveys (`surveys`), at most as many to validate (`validate`),
    /// each parameter fitted at most once (`fit[i]`), bounds ordered, finite where given and
    /// inside the law's validity (`bounds.<name>`), start values inside the bounds and the start
    /// laws valid in every zone of every survey (`<name>`, `surveys[i].zones[k]…`), iterations
    /// 1–[`MAX_ITERATIONS`] (`max_iterations`).
    pub fn new(
        surveys: Vec<Survey>,
        validate: Vec<Survey>,
        start: Laws,
        fit: Vec<Parameter>,
        bounds: &[(Parameter, f64, f64)],
        max_iterations: usize,
    ) -> Result<Self, ValidationError> {
        if surveys.is_empty() || surveys.len() > MAX_SURVEYS {
            return Err(ValidationError::new(
                "surveys",
                format!("give between 1 and {MAX_SURVEYS} surveys to fit, got {}", surveys.len()),
            ));
        }
        if validate.len() > MAX_SURVEYS {
            return Err(ValidationError::new(
                "validate",
                format!("give at most {MAX_SURVEYS} surveys to validate, got {}", validate.len()),
            ));
        }
        if fit.is_empty() {
            return Err(ValidationError::new("fit", "name at least one parameter to fit"));
        }
        for (i, p) in fit.iter().enumerate() {
            if fit[..i].contains(p) {
                return Err(ValidationError::new(format!("fit[{i}]"), format!("`{}` is listed twice", p.name())));
            }
        }
        if !(1..=MAX_ITERATIONS).contains(&max_iterations) {
            return Err(ValidationError::new(
                "max_iterations",
                format!("give between 1 and {MAX_ITERATIONS} iterations, got {max_iterations}"),
            ));
        }
        for &(p, low, high) in bounds {
            let field = format!("bounds.{}", p.name());
            if low.is_nan() || high.is_nan() || low == f64::INFINITY || high == f64::NEG_INFINITY {
                return Err(ValidationError::new(field, "bounds must be numbers"));
            }
            if low >= high {
                return Err(ValidationError::new(
                    field,
                    format!("the lower bound {low} must be below the upper bound {high} (to hold a parameter, do not fit it)"),
                ));
            }
            if let Some((min, inclusive)) = p.validity() {
                if low < min || (!inclusive && low <= min) {
                    let rel = if inclusive { "≥" } else { ">" };
                    return Err(ValidationError::new(
                        field,
                        format!(
                            "the law needs {} {rel} {min}: the lower bound {low} lies outside its validity",
                            p.name()
                        ),
                    ));
                }
            }
        }
        let start = start.validated()?;
        let bounds: Vec<(f64, f64)> = fit
            .iter()
            .map(|&p| bounds.iter().rev().find(|b| b.0 == p).map_or_else(|| p.default_bounds(), |b| (b.1, b.2)))
            .collect();
        for (&p, &(low, high)) in fit.iter().zip(&bounds) {
            let t10 = matches!(p, Parameter::T10A | Parameter::T10B);
            let seed = matches!(p, Parameter::A1 | Parameter::A2 | Parameter::A3 | Parameter::A4);
            if (t10 && start.breakage.seed().is_some()) || (seed && start.breakage.seed().is_none()) {
                return Err(ValidationError::new(
                    p.name(),
                    format!("`{}` is not a parameter of the breakage law given in `breakage`", p.name()),
                ));
            }
            let value = p.get(&start);
            if !(low..=high).contains(&value) {
                return Err(ValidationError::new(
                    p.name(),
                    format!("the start value {value} lies outside the bounds [{low}, {high}] of `{}`", p.name()),
                ));
            }
        }
        for (list, label) in [(&surveys, "surveys"), (&validate, "validate")] {
            for (i, s) in list.iter().enumerate() {
                s.problem(&start).map_err(|e| e.at(FieldPath::name(label).item(i)))?;
            }
        }
        Ok(Self { surveys, validate, start, fit, bounds, max_iterations, sieve_model: SieveModel::default() })
    }

    /// The problem with another sieve model.
    pub fn with_sieve_model(mut self, sieve_model: SieveModel) -> Self {
        self.sieve_model = sieve_model;
        self
    }

    pub(super) fn laws_at(&self, theta: &DVector<f64>) -> Laws {
        let mut laws = self.start;
        for (&p, &v) in self.fit.iter().zip(theta.iter()) {
            p.set(&mut laws, v);
        }
        laws
    }

    pub(super) fn inside(&self, j: usize, value: f64) -> bool {
        self.bounds.get(j).is_some_and(|&(low, high)| value >= low && value <= high)
    }
}

/// One survey run through the model.
#[derive(Debug, Clone)]
pub(super) struct Prediction {
    pub(super) product: Distribution,
    pub(super) energy: f64,
}

/// Residuals at θ, or why θ is not admissible.
pub(super) enum Trial {
    Valid { residuals: DVector<f64>, ssr: f64, predictions: Vec<Prediction> },
    Invalid,
}

/// Run every fitted survey under `laws`; `Ok(Err(_))` when the laws are invalid somewhere
/// (including in the zones of the surveys to validate, so the answer can always predict them).
pub(super) fn predict(
    problem: &Calibration,
    laws: &Laws,
    iteration: usize,
) -> Result<Result<Vec<Prediction>, ValidationError>, EngineError> {
    let laws = match laws.validated() {
        Ok(l) => l,
        Err(e) => return Ok(Err(e)),
    };
    for (i, s) in problem.validate.iter().enumerate() {
        if let Err(e) = s.problem(&laws) {
            return Ok(Err(e.at(FieldPath::name("validate").item(i))));
        }
    }
    let mut out = Vec::with_capacity(problem.surveys.len());
    for (i, s) in problem.surveys.iter().enumerate() {
        // One model run per zone counts as a sample; the cancellation check of the engine.
        progress::samples(s.zone_count() as u64, iteration as f64)?;
        match run_survey(s, &laws) {
            Ok(p) => out.push(p),
            Err(e) if e.is_cancelled() => return Err(e.into()),
            Err(e) => return Ok(Err(e.at(FieldPath::name("surveys").item(i)))),
        }
    }
    Ok(Ok(out))
}

pub(super) fn run_survey(survey: &Survey, laws: &Laws) -> Result<Prediction, ValidationError> {
    let result = survey.problem(laws)?.run()?;
    Ok(Prediction { product: result.product, energy: result.energy_per_cycle })
}

/// The two kinds of residual, each with its own variance (issue #31).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    Passing,
    Energy,
}

impl Kind {
    pub(super) fn index(self) -> usize {
        match self {
            Kind::Passing => 0,
            Kind::Energy => 1,
        }
    }
}

/// What one residual row is: its survey, its kind, and whether its variance is estimated (the
/// survey states no uncertainty for it).
#[derive(Debug, Clone, Copy)]
pub(super) struct Row {
    pub(super) survey: usize,
    pub(super) kind: Kind,
    pub(super) estimated: bool,
}

/// The residual rows of the fitted surveys, in the order of [`raw_residuals`].
pub(super) fn layout(problem: &Calibration) -> Vec<Row> {
    let mut rows = Vec::new();
    for (i, s) in problem.surveys.iter().enumerate() {
        let passing = Row { survey: i, kind: Kind::Passing, estimated: s.product_sd.is_none() };
        rows.extend(std::iter::repeat_n(passing, s.sieve_rows(problem.sieve_model)));
        if s.energy.is_some() {
            rows.push(Row { survey: i, kind: Kind::Energy, estimated: s.energy_sd.is_none() });
        }
    }
    rows
}

/// The weighted residuals before whitening: `√w (P_pred − P_meas)` on every sieve (cumulative)
/// or `√w (f_pred − f_meas)` on every class (multinomial), and `√w (E_pred − E_meas)/E_meas`.
pub(super) fn raw_residuals(problem: &Calibration, predictions: &[Prediction]) -> Vec<f64> {
    let mut r = Vec::new();
    for (s, p) in problem.surveys.iter().zip(predictions) {
        let w = s.weight.sqrt();
        match problem.sieve_model {
            SieveModel::Cumulative => {
                r.extend(p.product.passing().iter().zip(s.product.passing()).map(|(pred, meas)| w * (pred - meas)))
            }
            SieveModel::Multinomial | SieveModel::Retained => r.extend(
                p.product.retained().iter().zip(s.product.retained().iter()).map(|(pred, meas)| w * (pred - meas)),
            ),
        }
        if let Some(e) = s.energy {
            r.push(w * (p.energy - e) / e);
        }
    }
    r
}

/// The fixed whitening of one fit: `r̃_i = scale_i · r_i`, `scale_i = c_i / σ_i` with σ_i the
/// survey's stated sd or its kind's variance component, and c_i the multinomial factor 1/√π_k
/// (1 for cumulative passings and energies).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Whitening {
    /// Variance of each kind for the rows whose variance is estimated (raw units).
    pub(super) variance: [f64; 2],
    /// c_i of every row.
    pub(super) pearson: Vec<f64>,
    /// scale_i of every row.
    pub(super) scale: Vec<f64>,
    /// Retained model: per survey, the first row of its classes and the unit vector u = f/|f| of
    /// its predicted fractions; the whitened residuals of the block are projected off u.
    pub(super) projections: Vec<(usize, Vec<f64>)>,
}

impl Whitening {
    pub(super) fn new(problem: &Calibration, rows: &[Row], variance: [f64; 2], pearson: Vec<f64>) -> Self {
        let scale = rows
            .iter()
            .zip(&pearson)
            .map(|(row, c)| {
                let s = &problem.surveys[row.survey];
                let stated = match row.kind {
                    Kind::Passing => s.product_sd,
                    Kind::Energy => s.energy_sd,
                };
                c / stated.unwrap_or_else(|| variance[row.kind.index()].sqrt())
            })
            .collect();
        Self { variance, pearson, scale, projections: Vec::new() }
    }

    /// The whitening with the retained model's projections at `predictions` (MODEL.md §8: noise e
    /// on each class's mass renormalised to sum 1 gives r = (I − f1ᵀ) e, whose minimum-norm
    /// whitening is the projection I − u uᵀ, u = f/|f|); no change for the other sieve models.
    pub(super) fn projected(mut self, problem: &Calibration, predictions: &[Prediction]) -> Self {
        if problem.sieve_model != SieveModel::Retained {
            return self;
        }
        let mut offset = 0;
        self.projections.clear();
        for (s, p) in problem.surveys.iter().zip(predictions) {
            let f = p.product.retained();
            let norm = f.norm();
            if norm > 0.0 {
                self.projections.push((offset, f.iter().map(|v| v / norm).collect()));
            }
            offset += f.len() + usize::from(s.energy.is_some());
        }
        self
    }

    /// The multinomial factors 1/√max(π_k, [`PI_FLOOR`]) of the predicted fractions π
    /// (MODEL.md §8: Var f_k = σ² π_k (1 − π_k)); 1 for every other row.
    pub(super) fn pearson(problem: &Calibration, predictions: &[Prediction]) -> Vec<f64> {
        let mut c = Vec::new();
        for (s, p) in problem.surveys.iter().zip(predictions) {
            match problem.sieve_model {
                SieveModel::Cumulative => c.extend(std::iter::repeat_n(1.0, s.classes.sieve_count())),
                SieveModel::Retained => c.extend(std::iter::repeat_n(1.0, s.classes.len())),
                SieveModel::Multinomial => {
                    c.extend(p.product.retained().iter().map(|pi| 1.0 / pi.max(PI_FLOOR).sqrt()))
                }
            }
            if s.energy.is_some() {
                c.push(1.0);
            }
        }
        c
    }
}

pub(super) fn trial(
    problem: &Calibration,
    theta: &DVector<f64>,
    white: &Whitening,
    iteration: usize,
) -> Result<Trial, EngineError> {
    Ok(match predict(problem, &problem.laws_at(theta), iteration)? {
        Ok(predictions) => {
            let raw = raw_residuals(problem, &predictions);
            let mut residuals = DVector::from_iterator(raw.len(), raw.iter().zip(&white.scale).map(|(r, s)| r * s));
            for (offset, u) in &white.projections {
                let mut block = residuals.rows_mut(*offset, u.len());
                let along: f64 = block.iter().zip(u).map(|(r, u)| r * u).sum();
                for (r, u) in block.iter_mut().zip(u) {
                    *r -= along * u;
                }
            }
            let ssr = residuals.norm_squared();
            if ssr.is_finite() {
                Trial::Valid { residuals, ssr, predictions }
            } else {
                Trial::Invalid
            }
        }
        Err(_) => Trial::Invalid,
    })
}

/// Jacobian of the whitened residuals by central differences, step
/// `h_j = FD_STEP · max(|θ_j|, typical_j)`; one-sided where one side leaves the bounds or the
/// valid region, the step halved (up to 8 times) where both do; a column that cannot be formed
/// is zero (the parameter then shows as not identifiable), and so is the column of `held`.
/// Also tells, per row, whether it or any trial is off zero by more than [`ZERO_RESIDUAL`] (see
/// [`Fit::informative`]).
pub(super) fn jacobian(
    problem: &Calibration,
    theta: &DVector<f64>,
    r0: &DVector<f64>,
    white: &Whitening,
    held: Option<usize>,
    iteration: usize,
) -> Result<(DMatrix<f64>, Vec<bool>), EngineError> {
    let (m, p) = (r0.len(), theta.len());
    let mut jac = DMatrix::zeros(m, p);
    let off_zero = |r: &DVector<f64>, flags: &mut [bool]| {
        for ((flag, &r), &s) in flags.iter_mut().zip(r.iter()).zip(&white.scale) {
            *flag |= r.abs() > ZERO_RESIDUAL * s;
        }
    };
    let mut moved = vec![false; m];
    off_zero(r0, &mut moved);
    for j in (0..p).filter(|&j| Some(j) != held) {
        let base = theta[j];
        let mut h = FD_STEP * base.abs().max(problem.fit[j].typical());
        for _ in 0..8 {
            let mut side = |sign: f64| -> Result<Option<(f64, DVector<f64>)>, EngineError> {
                let x = base + sign * h;
                if !problem.inside(j, x) {
                    return Ok(None);
                }
                let mut t = theta.clone();
                t[j] = x;
                Ok(match trial(problem, &t, white, iteration)? {
                    Trial::Valid { residuals, .. } => {
                        off_zero(&residuals, &mut moved);
                        Some((x - base, residuals))
                    }
                    Trial::Invalid => None,
                })
            };
            let plus = side(1.0)?;
            let minus = side(-1.0)?;
            let column = match (plus, minus) {
                (Some((hp, rp)), Some((hm, rm))) => Some((rp - rm) / (hp - hm)),
                (Some((hp, rp)), None) => Some((rp - r0) / hp),
                (None, Some((hm, rm))) => Some((rm - r0) / hm),
                (None, None) => None,
            };
            if let Some(c) = column {
                jac.set_column(j, &c);
                break;
            }
            h /= 2.0;
        }
    }
    Ok((jac, moved))
}
