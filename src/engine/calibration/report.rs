//! What calibration answers: the fitted laws ready to paste, each parameter with its intervals,
//! the correlations, the surveys measured against predicted.

use serde::Serialize;
use utoipa::ToSchema;

use super::parameters::Laws;
use super::problem::run_survey;
use super::surveys::Survey;
use super::WORK_INDEX_RANGE;
use crate::engine::progress;
use crate::engine::{EngineError, SizeDistribution, Warning, WarningCode};
use crate::model::comminution::selection::Compression;
use crate::model::comminution::Breakage;

/// The fitted laws, ready to paste as `selection`, `breakage`, `pressure` of a size-reduction
/// or cycle request.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibratedParameters {
    pub selection: CalibratedSelection,
    pub breakage: CalibratedBreakage,
    pub pressure: CalibratedPressure,
}

/// Selection: King/Whiten size ramp times the compression factor φ(ε) (MODEL.md §6).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibratedSelection {
    /// α1 (dimensionless).
    pub alpha1: f64,
    /// α2 (dimensionless).
    pub alpha2: f64,
    /// Ramp exponent K3 (dimensionless).
    pub k3: f64,
    /// Compression law of φ (dimensionless name): `exponential` or `none`.
    pub compression: String,
    /// Compression scale ε_c (dimensionless).
    pub compression_scale: f64,
    /// Compression exponent n (dimensionless).
    pub compression_exponent: f64,
}

/// Breakage law: seed eq. 49 (m = a1 + a2 ε, κ = a3 + a4 ε; a1..a4 present) or the JK t10 law
/// (`t10` present), MODEL.md §6.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibratedBreakage {
    /// a1 (dimensionless); with the seed law.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub a1: Option<f64>,
    /// a2 (dimensionless); with the seed law.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub a2: Option<f64>,
    /// a3 (dimensionless); with the seed law.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub a3: Option<f64>,
    /// a4 (dimensionless); with the seed law.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub a4: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub t10: Option<CalibratedT10>,
}

/// JK t10 law t10 = A (1 − exp(−b Ecs)) (MODEL.md §6).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibratedT10 {
    /// A as a fraction (dimensionless).
    pub a: f64,
    /// b (t/kWh).
    pub b: f64,
}

/// Bed pressure p(ε, σ) = (k1 ε + k2 ε²)(1 + kσ σ) (MODEL.md §7).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibratedPressure {
    /// k1 (Pa).
    pub k1: f64,
    /// k2 (Pa).
    pub k2: f64,
    /// kσ (dimensionless).
    pub k_sigma: f64,
}

impl From<&Laws> for CalibratedParameters {
    fn from(l: &Laws) -> Self {
        let (s, b, p) = (l.selection, l.breakage, l.pressure);
        Self {
            selection: CalibratedSelection {
                alpha1: s.alpha1,
                alpha2: s.alpha2,
                k3: s.k3,
                compression: match s.compression {
                    Compression::Exponential => "exponential",
                    Compression::None => "none",
                }
                .to_string(),
                compression_scale: s.compression_scale,
                compression_exponent: s.compression_exponent,
            },
            breakage: match b {
                Breakage::Seed(s) => {
                    CalibratedBreakage { a1: Some(s.a1), a2: Some(s.a2), a3: Some(s.a3), a4: Some(s.a4), t10: None }
                }
                Breakage::T10(t) => CalibratedBreakage {
                    a1: None,
                    a2: None,
                    a3: None,
                    a4: None,
                    t10: Some(CalibratedT10 { a: t.a, b: t.b }),
                },
            },
            pressure: CalibratedPressure { k1: p.k1, k2: p.k2, k_sigma: p.k_sigma },
        }
    }
}

/// One fitted parameter with its statistics.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FittedParameter {
    /// Parameter name (`breakage.a1`, …), as in `fit`.
    pub name: String,
    /// Fitted value (unit of the parameter: Pa for k1, k2, else dimensionless).
    pub value: f64,
    /// Start value (same unit).
    pub start: f64,
    /// Standard error √Cov_jj of the full covariance Cov = (J̃ᵀJ̃)⁻¹ of the whitened residuals
    /// (marginal: no parameter held; unit of the parameter). Omitted when the parameter is not
    /// identifiable or no variance can be estimated (m ≤ p).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub std_error: Option<f64>,
    /// 95 % profile-likelihood interval [low, high] (unit of the parameter): the values whose best
    /// refit of the other parameters keeps the objective within t(0.975, m − p)² of its minimum
    /// (z(0.975)² when every survey states its uncertainties), clipped at the bounds. Omitted
    /// with `std_error`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ci95: Option<[f64; 2]>,
    /// Whether each end of `ci95` [low, high] stops at a bound or at the edge of the laws'
    /// validity rather than at the profile's level. Omitted with `ci95`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ci95_clipped: Option<[bool; 2]>,
    /// 95 % Wald interval [low, high], value ± t · std_error (unit of the parameter), not
    /// clipped. Omitted with `std_error`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wald95: Option<[f64; 2]>,
    /// True when the value sits on a bound.
    pub at_bound: bool,
    /// False when the surveys cannot determine the parameter (J̃ᵀJ̃ rank deficient: a relative
    /// singular value below 1e-5); then no std_error and no intervals.
    pub identifiable: bool,
    /// Lower bound of the fit (unit of the parameter); omitted when unbounded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    /// Upper bound of the fit (unit of the parameter); omitted when unbounded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
}

/// Correlation matrix of the identifiable fitted parameters (dimensionless, symmetric, unit
/// diagonal), row and column order as `parameters`.
#[derive(Debug, Clone, Default, Serialize, ToSchema)]
pub struct ParameterCorrelation {
    /// Names of the rows and columns.
    pub parameters: Vec<String>,
    /// Row-major matrix, `matrix[i][j]` = Cov_ij / √(Cov_ii Cov_jj).
    pub matrix: Vec<Vec<f64>>,
}

/// Measured against predicted for one survey, plot-ready.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SurveyFit {
    /// The survey's name (default `survey i`, 1-based).
    pub name: String,
    /// Sieve apertures x_1 … x_N (m), coarsest first.
    pub sieves: Vec<f64>,
    pub product_measured: SizeDistribution,
    pub product_predicted: SizeDistribution,
    /// Size through which 80 % of the feed passes (m).
    pub f80: f64,
    /// Size through which 80 % of the measured product passes (m).
    pub p80_measured: f64,
    /// Size through which 80 % of the predicted product passes (m).
    pub p80_predicted: f64,
    /// Measured crushing energy per cycle E1 (J), converted from the form given; omitted when none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy_measured: Option<f64>,
    /// Predicted crushing energy per cycle E1 (J).
    pub energy_predicted: f64,
    /// √(mean of the squared unweighted residuals) of this survey: passing differences
    /// (fractions) and the relative energy difference (dimensionless).
    pub residual_rms: f64,
    /// Operating Bond work index W / (10/√P80 − 10/√F80) (kWh/t, sizes in µm), from the feed F80,
    /// the measured P80 and the measured specific energy (the predicted one when no energy was
    /// measured); omitted without throughput and cycle frequency, or when P80 ≥ F80.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub work_index: Option<f64>,
}

/// The variance components of the fit (issue #31), each omitted when every survey states its
/// own uncertainty for that kind (or none has residuals of it).
#[derive(Debug, Clone, Default, Serialize, ToSchema)]
pub struct VarianceComponents {
    /// Variance of a passing residual per unit weight (fraction²; cumulative sieve model), or the
    /// multinomial scale σ² of Var f_k = σ² π_k(1 − π_k) (fraction²; about 1/N for a sample of N
    /// particles), estimated from the surveys without `product.sd`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub passing: Option<f64>,
    /// Variance of a relative energy residual per unit weight (dimensionless), estimated from the
    /// surveys without `energy.sd`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy: Option<f64>,
}

/// The result of [`calibrate`].
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibrationReport {
    pub parameters: CalibratedParameters,
    /// The fitted parameters in the order of `fit`.
    pub fitted: Vec<FittedParameter>,
    pub correlation: ParameterCorrelation,
    /// The fitted surveys, in request order.
    pub surveys: Vec<SurveyFit>,
    /// Weighted sum of squared residuals Σ w r² at the fitted values, before whitening
    /// (dimensionless: fractions and relative energies).
    pub objective: f64,
    /// Σ (r/σ)² of the whitened residuals at the fitted values (dimensionless): the minimised
    /// objective; about `dof` when the variances are estimated.
    pub chi_square: f64,
    /// How the sieve data entered the fit: `cumulative` or `multinomial`.
    pub sieve_model: String,
    pub variance: VarianceComponents,
    /// Levenberg–Marquardt iterations (Jacobian evaluations), over every reweighting round.
    pub iterations: usize,
    /// True when a convergence test was met (see `termination`).
    pub converged: bool,
    /// Why the search stopped.
    pub termination: String,
    /// 1 − SSR/SST over every counted residual's observation (passing or retained fractions;
    /// energies as E_meas/E_meas = 1), weighted, before whitening (dimensionless); omitted when SST = 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_squared: Option<f64>,
    /// Degrees of freedom m − p (0 when m ≤ p).
    pub dof: usize,
    /// Number of residuals m that count: one per sieve and survey (cumulative) or one per class
    /// less one per survey (multinomial), without the residuals that carry no information (zero
    /// at the optimum and in every Jacobian trial, e.g. sieves above the feed's top size), plus
    /// one per measured energy.
    pub residual_count: usize,
    /// The `validate` surveys predicted with the fitted parameters, in request order.
    pub validation: Vec<SurveyFit>,
    pub warnings: Vec<Warning>,
}

pub(super) fn survey_fits(
    surveys: &[Survey],
    laws: &Laws,
    iteration: usize,
    warnings: &mut Vec<Warning>,
) -> Result<Vec<SurveyFit>, EngineError> {
    let mut out = Vec::with_capacity(surveys.len());
    let mut undefined = Vec::new();
    let mut unusual: Vec<(String, f64)> = Vec::new();
    for s in surveys {
        progress::samples(s.zone_count() as u64, iteration as f64)?;
        let prediction = run_survey(s, laws)?;
        let classes = &s.classes;
        let measured = s.product.passing();
        let predicted = prediction.product.passing();
        let mut squares: Vec<f64> = measured.iter().zip(&predicted).map(|(a, b)| (b - a).powi(2)).collect();
        if let Some(e) = s.energy {
            squares.push(((prediction.energy - e) / e).powi(2));
        }
        let residual_rms = (squares.iter().sum::<f64>() / squares.len() as f64).sqrt();
        let f80 = s.feed.quantile(classes, 0.8).size;
        let p80_measured = s.product.quantile(classes, 0.8).size;
        let p80_predicted = prediction.product.quantile(classes, 0.8).size;
        // MODEL.md §7: specific energy (kWh/t) = E1 · f / throughput / 3600.
        let specific =
            s.frequency.zip(s.throughput).map(|(f, q)| s.energy.unwrap_or(prediction.energy) * f / q / 3600.0);
        // Bond: W = 10 Wi (1/√P80 − 1/√F80), sizes in µm.
        let bond = 10.0 / (p80_measured * 1e6).sqrt() - 10.0 / (f80 * 1e6).sqrt();
        let work_index = match specific {
            Some(w) if bond > 0.0 => {
                let wi = w / bond;
                if !(WORK_INDEX_RANGE.0..=WORK_INDEX_RANGE.1).contains(&wi) {
                    unusual.push((s.name.clone(), wi));
                }
                Some(wi)
            }
            Some(_) => {
                undefined.push(s.name.clone());
                None
            }
            None => None,
        };
        out.push(SurveyFit {
            name: s.name.clone(),
            sieves: classes.sieves().to_vec(),
            product_measured: SizeDistribution::from(&s.product),
            product_predicted: SizeDistribution::from(&prediction.product),
            f80,
            p80_measured,
            p80_predicted,
            energy_measured: s.energy,
            energy_predicted: prediction.energy,
            residual_rms,
            work_index,
        });
    }
    if !undefined.is_empty() {
        warnings.push(
            Warning::remark(
                WarningCode::WorkIndexUndefined,
                "the measured P80 is not below the feed F80: no operating work index".into(),
            )
            .about(undefined),
        );
    }
    if !unusual.is_empty() {
        let values: Vec<String> = unusual.iter().map(|(n, wi)| format!("`{n}` {wi:.1} kWh/t")).collect();
        let (low, high) = WORK_INDEX_RANGE;
        warnings.push(
            Warning::remark(
                WarningCode::WorkIndexUnusual,
                format!(
                    "operating work index outside {low}–{high} kWh/t (real ores: about 7–25): {}; check the measured \
                     energy, throughput and cycle frequency",
                    values.join(", ")
                ),
            )
            .about(unusual.into_iter().map(|u| u.0)),
        );
    }
    Ok(out)
}

/// Every number of the report finite (the JSON never carries null for a number).
pub(super) fn check_report_finite(r: &CalibrationReport) -> Result<(), EngineError> {
    let mut scalars = vec![r.objective, r.chi_square];
    scalars.extend(r.variance.passing);
    scalars.extend(r.variance.energy);
    scalars.extend(r.r_squared);
    for f in &r.fitted {
        scalars.push(f.value);
        scalars.extend(f.std_error);
        scalars.extend(f.ci95.iter().flatten());
        scalars.extend(f.wald95.iter().flatten());
    }
    for row in &r.correlation.matrix {
        scalars.extend(row);
    }
    for s in r.surveys.iter().chain(&r.validation) {
        scalars.extend([s.f80, s.p80_measured, s.p80_predicted, s.energy_predicted, s.residual_rms]);
        scalars.extend(s.work_index);
        scalars.extend(&s.product_predicted.retained);
    }
    crate::engine::check_finite("calibration results", &scalars, &[])
}
