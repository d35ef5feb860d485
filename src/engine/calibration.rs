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

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};
use utoipa::ToSchema;

use std::sync::Mutex;

use super::{crushing_period, geometry_zone_error, geometry_zones, progress, ChamberInput, CycleInput};
use super::{EngineError, SizeDistribution, Warning, WarningCode};
use crate::model::chamber::pressure::PressureLaw;
use crate::model::comminution::selection::{
    Compression, COMPRESSION_EXPONENT_RANGE, COMPRESSION_SCALE_RANGE, DEFAULT_COMPRESSION_EXPONENT,
    DEFAULT_COMPRESSION_SCALE,
};
use crate::model::comminution::{Breakage, Distribution, Selection, SizeClasses, SizeReduction, Zone, MAX_ZONES};
use crate::model::validation::{positive, ValidationError};

/// Most surveys one calibration may fit (and, separately, validate).
pub const MAX_SURVEYS: usize = 50;
/// Iterations (Jacobian evaluations) when the request gives none.
pub const DEFAULT_MAX_ITERATIONS: usize = 200;
/// Most iterations a request may ask for: each costs 2p + 1 model runs or more, so 1000 bounds
/// the work at about 25 000 runs of the surveys.
pub const MAX_ITERATIONS: usize = 1000;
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
const EDGE_TOL: f64 = 1e-7;
/// Fraction of the way to an edge a step stops short of it: a point on an edge keeps the strict
/// m > 0 and α1 < α2.
const EDGE_BACKOFF: f64 = 1e-9;
/// Initial damping λ relative to the scaled curvature (Marquardt's diag(JᵀJ) scaling).
const LAMBDA_START: f64 = 1e-3;
/// Relative finite-difference step `η^{1/3}` (η = f64 epsilon): the step that balances the
/// O(h²) truncation of a central difference against rounding O(η/h).
const FD_STEP: f64 = 6.055_454_452_393_343e-6;
/// Eigenvalue of the scaled JᵀJ (unit diagonal, trace p) below which it counts as rank
/// deficient: a scaled singular value of 1e-5, well above the ~1e-10 error of the central
/// differences and below any combination a survey resolves.
const RANK_TOLERANCE: f64 = 1e-10;
/// A parameter with a component above this in a null-space eigenvector of the scaled JᵀJ
/// takes part in the deficiency and is reported not identifiable.
const NULL_COMPONENT: f64 = 0.1;
/// Correlation beyond which a pair is named in the `correlated_parameters` warning (issue #31);
/// both keep their intervals.
pub const MAX_CORRELATION: f64 = 0.95;
/// Rounds of reweighting (variance components, multinomial weights) before the fit stops with
/// the latest weights (feasible GLS usually settles in a few).
const MAX_ROUNDS: usize = 30;
/// Relative change of every weight below which the reweighting has converged.
const ROUND_TOL: f64 = 1e-6;
/// Smallest variance component (a standard deviation of 1e-12 of a fraction, or relative):
/// noise-free data keep finite weights.
const VARIANCE_FLOOR: f64 = 1e-24;
/// Smallest predicted retained fraction π of a class in the multinomial weights 1/π: a class the
/// model empties but the sieve did not keeps a finite weight (expected counts below 1 in 10⁴).
const PI_FLOOR: f64 = 1e-4;
/// Largest residual (a fraction, or relative for an energy) that counts as zero when telling
/// residuals that carry no information: 1 − Σ f of a passing of 100 % rounds to ~1e-16.
const ZERO_RESIDUAL: f64 = 1e-12;
/// Profile evaluations per interval end before the Wald end is kept for it.
const PROFILE_EVALUATIONS: usize = 12;
/// Relative tolerance on the profile's signed root τ at an interval end.
const PROFILE_TOL: f64 = 1e-4;
/// Operating work indices outside this range (kWh/t) are remarked: real ores lie at about
/// 7–25 kWh/t (Bond 1961), so 3–40 leaves a wide margin.
pub const WORK_INDEX_RANGE: (f64, f64) = (3.0, 40.0);

/// A parameter that can be fitted, by its request name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Parameter {
    Alpha1,
    Alpha2,
    K3,
    A1,
    A2,
    A3,
    A4,
    K1,
    K2,
    KSigma,
    CompressionScale,
    CompressionExponent,
    T10A,
    T10B,
}

impl Parameter {
    /// Every parameter, in the order of the names.
    pub const ALL: [Parameter; 14] = [
        Parameter::Alpha1,
        Parameter::Alpha2,
        Parameter::K3,
        Parameter::A1,
        Parameter::A2,
        Parameter::A3,
        Parameter::A4,
        Parameter::K1,
        Parameter::K2,
        Parameter::KSigma,
        Parameter::CompressionScale,
        Parameter::CompressionExponent,
        Parameter::T10A,
        Parameter::T10B,
    ];

    /// The request name, also the field path of the start value (`selection.alpha1`, …).
    pub fn name(self) -> &'static str {
        match self {
            Parameter::Alpha1 => "selection.alpha1",
            Parameter::Alpha2 => "selection.alpha2",
            Parameter::K3 => "selection.k3",
            Parameter::A1 => "breakage.a1",
            Parameter::A2 => "breakage.a2",
            Parameter::A3 => "breakage.a3",
            Parameter::A4 => "breakage.a4",
            Parameter::K1 => "pressure.k1",
            Parameter::K2 => "pressure.k2",
            Parameter::KSigma => "pressure.k_sigma",
            Parameter::CompressionScale => "selection.compression_scale",
            Parameter::CompressionExponent => "selection.compression_exponent",
            Parameter::T10A => "breakage.t10.a",
            Parameter::T10B => "breakage.t10.b",
        }
    }

    /// The parameter of a request name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Default bounds: the literature ranges of the King/Whiten ramp (α1 0.5–0.95, α2 1.7–3.5,
    /// K3 1–3; King 2001), none for a1..a4 (their admissible region is m > 0 and κ ∈ [0, 1] at
    /// every zone of the surveys, enforced on every step), and ≥ 0 for the pressure law.
    pub fn default_bounds(self) -> (f64, f64) {
        match self {
            Parameter::Alpha1 => (0.5, 0.95),
            Parameter::Alpha2 => (1.7, 3.5),
            Parameter::K3 => (1.0, 3.0),
            Parameter::A1 | Parameter::A2 | Parameter::A3 | Parameter::A4 => (f64::NEG_INFINITY, f64::INFINITY),
            Parameter::K1 | Parameter::K2 | Parameter::KSigma => (0.0, f64::INFINITY),
            // MODEL.md §6: the admissible ranges of φ's constants and of A (a fraction).
            Parameter::CompressionScale => COMPRESSION_SCALE_RANGE,
            Parameter::CompressionExponent => COMPRESSION_EXPONENT_RANGE,
            Parameter::T10A => (0.0, 1.0),
            Parameter::T10B => (0.0, f64::INFINITY),
        }
    }

    /// The smallest value the law admits and whether it is itself admissible (MODEL.md §6–7:
    /// α1 ≥ 0, α2 > 0, K3 > 0, k1, k2, kσ ≥ 0; a1..a4 free).
    fn validity(self) -> Option<(f64, bool)> {
        match self {
            Parameter::Alpha1 | Parameter::K1 | Parameter::K2 | Parameter::KSigma => Some((0.0, true)),
            Parameter::Alpha2 | Parameter::K3 | Parameter::T10A | Parameter::T10B => Some((0.0, false)),
            Parameter::CompressionScale => Some((COMPRESSION_SCALE_RANGE.0, true)),
            Parameter::CompressionExponent => Some((COMPRESSION_EXPONENT_RANGE.0, true)),
            _ => None,
        }
    }

    /// Typical magnitude, the floor of the finite-difference step scale (a parameter at 0 still
    /// gets a step of its own size): the defaults, and for k1 (default 0) the linear
    /// coefficient that matches the default k2 ε² at ε = 0.2.
    fn typical(self) -> f64 {
        match self {
            Parameter::Alpha1 => 0.6,
            Parameter::Alpha2 => 2.0,
            Parameter::K3 => 2.3,
            Parameter::A1 => 5.74,
            Parameter::A2 => 14.35,
            Parameter::A3 => 0.152,
            Parameter::A4 => 0.505,
            Parameter::K1 => 5e7,
            Parameter::K2 => 2.5e8,
            Parameter::KSigma => 1.0,
            Parameter::CompressionScale => DEFAULT_COMPRESSION_SCALE,
            Parameter::CompressionExponent => DEFAULT_COMPRESSION_EXPONENT,
            Parameter::T10A => 0.5,
            Parameter::T10B => 1.0,
        }
    }

    /// The parameter's value in `laws`.
    pub fn get(self, laws: &Laws) -> f64 {
        match self {
            Parameter::Alpha1 => laws.selection.alpha1,
            Parameter::Alpha2 => laws.selection.alpha2,
            Parameter::K3 => laws.selection.k3,
            Parameter::A1 => laws.breakage.a1,
            Parameter::A2 => laws.breakage.a2,
            Parameter::A3 => laws.breakage.a3,
            Parameter::A4 => laws.breakage.a4,
            Parameter::K1 => laws.pressure.k1,
            Parameter::K2 => laws.pressure.k2,
            Parameter::KSigma => laws.pressure.k_sigma,
            Parameter::CompressionScale => laws.selection.compression_scale,
            Parameter::CompressionExponent => laws.selection.compression_exponent,
            // NaN without the t10 law: `Calibration::new` rejects fitting it then.
            Parameter::T10A => laws.breakage.t10.map_or(f64::NAN, |t| t.a),
            Parameter::T10B => laws.breakage.t10.map_or(f64::NAN, |t| t.b),
        }
    }

    fn set(self, laws: &mut Laws, value: f64) {
        let mut unused = 0.0;
        let slot = match self {
            Parameter::Alpha1 => &mut laws.selection.alpha1,
            Parameter::Alpha2 => &mut laws.selection.alpha2,
            Parameter::K3 => &mut laws.selection.k3,
            Parameter::A1 => &mut laws.breakage.a1,
            Parameter::A2 => &mut laws.breakage.a2,
            Parameter::A3 => &mut laws.breakage.a3,
            Parameter::A4 => &mut laws.breakage.a4,
            Parameter::K1 => &mut laws.pressure.k1,
            Parameter::K2 => &mut laws.pressure.k2,
            Parameter::KSigma => &mut laws.pressure.k_sigma,
            Parameter::CompressionScale => &mut laws.selection.compression_scale,
            Parameter::CompressionExponent => &mut laws.selection.compression_exponent,
            Parameter::T10A => laws.breakage.t10.as_mut().map_or(&mut unused, |t| &mut t.a),
            Parameter::T10B => laws.breakage.t10.as_mut().map_or(&mut unused, |t| &mut t.b),
        };
        *slot = value;
    }
}

/// The three laws of the size-reduction model: what calibration fits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Laws {
    pub selection: Selection,
    pub breakage: Breakage,
    pub pressure: PressureLaw,
}

impl Laws {
    /// The laws' own invariants (α1 < α2, K3 > 0, finite a's, non-negative pressure law).
    fn validated(self) -> Result<Self, ValidationError> {
        self.selection.validated().map_err(|e| e.at("selection"))?;
        self.breakage.validated().map_err(|e| e.at("breakage"))?;
        let p = self.pressure;
        PressureLaw::new(p.k1, p.k2, p.k_sigma).map_err(|e| e.at("pressure"))?;
        Ok(self)
    }
}

/// A measured crushing energy, in the form the plant has it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeasuredEnergy {
    /// E1 per cycle (J).
    PerCycle(f64),
    /// Crushing power (W); needs the cycle frequency.
    Power(f64),
    /// Specific crushing energy (kWh/t); needs the throughput and the cycle frequency.
    SpecificEnergy(f64),
}

/// Where a survey's zones come from.
#[derive(Debug, Clone)]
pub enum SurveyZones {
    /// Given by hand (as in `/v1/size-reduction`).
    ByHand(Vec<Zone>),
    /// From the chamber geometry over one period of a cycle (as in `/v1/cycle`, MODEL.md §7).
    Chamber(Box<SurveyChamber>),
}

impl From<Vec<Zone>> for SurveyZones {
    fn from(zones: Vec<Zone>) -> Self {
        SurveyZones::ByHand(zones)
    }
}

/// A survey's cycle with its crushing chamber, and the zones it gives under the start pressure law.
#[derive(Debug, Clone)]
pub struct SurveyChamber {
    pub input: CycleInput,
    pub chamber: ChamberInput,
    /// Period T of the trajectory (s); the survey's cycle frequency is 1/T.
    pub period: f64,
    /// The pressure law `zones` were derived under (the calibration's start values).
    pub law: PressureLaw,
    /// The size-reduction zones under `law`, exactly those `/v1/cycle` runs.
    pub zones: Vec<Zone>,
    /// Remarks of the derivation (`closed_gap_limited`, one per zone concerned).
    pub remarks: Vec<Warning>,
    /// Zones derived under other (k1, k2) during the fit.
    derived: ZoneCache,
}

/// Most (k1, k2) whose zones a cycle survey keeps: the current point's, reused by the Jacobian
/// columns of the other parameters, and the latest trials'.
const CACHED_ZONE_SETS: usize = 4;

/// The zones of the latest (k1, k2), most recent first. The zones are a function of (k1, k2),
/// so a hit gives the same numbers as a new derivation (the fit stays deterministic).
#[derive(Debug, Default)]
struct ZoneCache(Mutex<Vec<ZoneSet>>);

/// The zones derived under one (k1, k2) (Pa, Pa).
type ZoneSet = ((f64, f64), Vec<Zone>);

impl Clone for ZoneCache {
    /// A copy starts empty (the cache holds no meaning).
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl SurveyChamber {
    /// The chamber's zones under `law` (field paths from the cycle's root: `crushing`,
    /// `crushing.chamber…`); runs under the request's cancellation like every chamber.
    pub fn new(input: CycleInput, chamber: ChamberInput, law: &PressureLaw) -> Result<Self, ValidationError> {
        let period = crushing_period(&input)?;
        let derived = geometry_zones(&input, &chamber, period, law)?;
        Ok(Self {
            input,
            chamber,
            period,
            law: *law,
            zones: derived.zones,
            remarks: derived.remarks,
            derived: ZoneCache::default(),
        })
    }

    /// The zones under `law`.
    fn zones(&self, law: &PressureLaw) -> Result<Vec<Zone>, ValidationError> {
        // ε_k is energy-equivalent under k1, k2 at σ = 0 (model/chamber/zones.rs) and nothing else
        // depends on a law: the zones are derived again only for a (k1, k2) not met before.
        let key = (law.k1, law.k2);
        if key == (self.law.k1, self.law.k2) {
            return Ok(self.zones.clone());
        }
        // A poisoned lock (a panic elsewhere) only loses the cache.
        if let Some(hit) = self.derived.0.lock().ok().and_then(|c| c.iter().find(|e| e.0 == key).map(|e| e.1.clone())) {
            return Ok(hit);
        }
        let zones = geometry_zones(&self.input, &self.chamber, self.period, law)?.zones;
        if let Ok(mut cache) = self.derived.0.lock() {
            cache.insert(0, (key, zones.clone()));
            cache.truncate(CACHED_ZONE_SETS);
        }
        Ok(zones)
    }
}

/// Relative difference of two cycle frequencies below which they count as the same (ω/2π and
/// 1/(2π/ω) differ by rounding).
const SAME_FREQUENCY: f64 = 8.0 * f64::EPSILON;

/// One plant survey: the crushing conditions (size classes, feed, zones), the measured product
/// on the same sieves and optionally the measured energy.
#[derive(Debug, Clone)]
pub struct Survey {
    pub name: String,
    pub classes: SizeClasses,
    pub feed: Distribution,
    pub zones: SurveyZones,
    pub product: Distribution,
    /// Measured E1 per cycle (J), converted from the given form.
    pub energy: Option<f64>,
    /// Mass throughput (kg/s).
    pub throughput: Option<f64>,
    /// Cycle frequency (Hz): the cycle's 1/T with a chamber, else the one given.
    pub frequency: Option<f64>,
    /// Weight of the survey's squared residuals (> 0).
    pub weight: f64,
    /// Standard deviation of each measured passing fraction (cumulative sieve model) or the
    /// multinomial scale 1/√N (multinomial), a fraction; `None`: estimated with the other surveys'.
    pub product_sd: Option<f64>,
    /// Relative standard deviation of the measured energy (dimensionless); `None`: estimated.
    pub energy_sd: Option<f64>,
    /// Request-level remarks about the survey, reported with the fit.
    pub remarks: Vec<Warning>,
}

impl Survey {
    /// Field paths relative to the survey: `product` (other classes than the feed), `zones`
    /// (none, too many, none compressing; `cycle.crushing.chamber` for zones from a chamber),
    /// `weight`, `energy.*`, `throughput`, `cycle_frequency`. With a chamber the cycle's
    /// frequency 1/T replaces `frequency`, with a `cycle_frequency_overridden` remark when they differ.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: String,
        classes: SizeClasses,
        feed: Distribution,
        zones: impl Into<SurveyZones>,
        product: Distribution,
        energy: Option<MeasuredEnergy>,
        throughput: Option<f64>,
        frequency: Option<f64>,
        weight: f64,
    ) -> Result<Self, ValidationError> {
        let zones = zones.into();
        if feed.retained().len() != classes.len() {
            return Err(ValidationError::new("feed", "the feed distribution does not match the size classes"));
        }
        if product.retained().len() != classes.len() {
            return Err(ValidationError::new(
                "product",
                format!(
                    "the measured product must be on the feed's {} sieves (N+1 = {} classes), it has {} classes",
                    classes.sieve_count(),
                    classes.len(),
                    product.retained().len()
                ),
            ));
        }
        let (list, zones_field) = match &zones {
            SurveyZones::ByHand(z) => (z.as_slice(), "zones"),
            SurveyZones::Chamber(c) => (c.zones.as_slice(), "cycle.crushing.chamber"),
        };
        if list.is_empty() || list.len() > MAX_ZONES {
            return Err(ValidationError::new(
                zones_field,
                format!("give between 1 and {MAX_ZONES} zones, got {}", list.len()),
            ));
        }
        if !list.iter().any(Zone::compresses) {
            return Err(ValidationError::new(
                zones_field,
                "no zone compresses its bed (every compression_ratio ≤ 0): the survey says nothing about breakage",
            ));
        }
        positive("weight", weight)?;
        if let Some(t) = throughput {
            positive("throughput", t)?;
        }
        if let Some(f) = frequency {
            positive("cycle_frequency", f)?;
        }
        let mut remarks = Vec::new();
        let frequency = match &zones {
            SurveyZones::ByHand(_) => frequency,
            SurveyZones::Chamber(c) => {
                remarks.extend(merged_remarks(&name, &c.remarks));
                // The strokes per cycle are counted over T: the cycle's frequency is the survey's.
                let f = 1.0 / c.period;
                if frequency.is_some_and(|r| (r - f).abs() > SAME_FREQUENCY * f) {
                    remarks.push(
                        Warning::remark(
                            WarningCode::CycleFrequencyOverridden,
                            format!(
                                "survey `{name}`: the cycle frequency {f} Hz of its cycle replaces the survey's \
                                 `cycle_frequency`/`omega`"
                            ),
                        )
                        .about([name.clone()]),
                    );
                }
                Some(f)
            }
        };
        let energy = match energy {
            None => None,
            Some(MeasuredEnergy::PerCycle(e)) => Some(positive("energy.crushing_per_cycle", e)?),
            Some(MeasuredEnergy::Power(p)) => {
                positive("energy.power", p)?;
                let f = frequency.ok_or_else(|| {
                    ValidationError::new("cycle_frequency", "a measured power needs the cycle frequency (or omega)")
                })?;
                // MODEL.md §7: power = E1 · f.
                Some(p / f)
            }
            Some(MeasuredEnergy::SpecificEnergy(se)) => {
                positive("energy.specific_energy", se)?;
                let t = throughput.ok_or_else(|| {
                    ValidationError::new("throughput", "a measured specific energy needs the throughput")
                })?;
                let f = frequency.ok_or_else(|| {
                    ValidationError::new(
                        "cycle_frequency",
                        "a measured specific energy needs the cycle frequency (or omega) to compare with E1 per cycle",
                    )
                })?;
                // kWh/t · 3600 = J/kg; · throughput = W; / f = J per cycle (MODEL.md §7).
                Some(se * 3600.0 * t / f)
            }
        };
        if energy.is_some_and(|e| !e.is_finite()) {
            return Err(ValidationError::new("energy", "the measured energy per cycle is not a finite number"));
        }
        Ok(Self {
            name,
            classes,
            feed,
            zones,
            product,
            energy,
            throughput,
            frequency,
            weight,
            product_sd: None,
            energy_sd: None,
            remarks,
        })
    }

    /// The survey's stated measurement uncertainty: `product_sd` a fraction (see the field),
    /// `energy_sd` relative to the measured energy (the request's `energy.sd` over its value).
    /// Field paths `product.sd`, `energy.sd` (> 0 and finite; an energy sd needs an energy).
    pub fn with_uncertainty(
        mut self,
        product_sd: Option<f64>,
        energy_sd: Option<f64>,
    ) -> Result<Self, ValidationError> {
        if let Some(sd) = product_sd {
            positive("product.sd", sd)?;
        }
        if let Some(sd) = energy_sd {
            positive("energy.sd", sd)?;
            if self.energy.is_none() {
                return Err(ValidationError::new("energy.sd", "an energy uncertainty needs a measured energy"));
            }
        }
        self.product_sd = product_sd;
        self.energy_sd = energy_sd;
        Ok(self)
    }

    /// Zones of the survey (the start ones for a chamber): the size of one model run.
    fn zone_count(&self) -> usize {
        match &self.zones {
            SurveyZones::ByHand(z) => z.len(),
            SurveyZones::Chamber(c) => c.zones.len(),
        }
    }

    /// The compression ratios of the zones that compress (where the breakage law applies) under
    /// `law`; `None` when the chamber's zones cannot be derived (a trial then says why).
    fn compression_ratios(&self, law: &PressureLaw) -> Option<Vec<f64>> {
        let ratios = |zones: &[Zone]| zones.iter().filter(|z| z.compresses()).map(|z| z.compression_ratio).collect();
        match &self.zones {
            SurveyZones::ByHand(z) => Some(ratios(z)),
            SurveyZones::Chamber(c) => c.zones(law).ok().map(|z| ratios(&z)),
        }
    }

    /// The size-reduction problem of this survey under `laws` (validity of the laws in its zones;
    /// a chamber's zones under `laws.pressure`, their errors naming `cycle.crushing.chamber`).
    fn problem(&self, laws: &Laws) -> Result<SizeReduction, ValidationError> {
        let zones = match &self.zones {
            SurveyZones::ByHand(z) => z.clone(),
            SurveyZones::Chamber(c) => c.zones(&laws.pressure).map_err(|e| e.at("cycle"))?,
        };
        SizeReduction::new(self.classes.clone(), self.feed.clone(), zones, laws.selection, laws.breakage, laws.pressure)
            .map_err(|e| match &self.zones {
                SurveyZones::Chamber(_) if e.field.starts_with("zones") => geometry_zone_error(e).at("cycle"),
                _ => e,
            })
    }

    /// Sieve residual rows under `model`: one per sieve (cumulative), one per class (multinomial).
    fn sieve_rows(&self, model: SieveModel) -> usize {
        match model {
            SieveModel::Cumulative => self.classes.sieve_count(),
            SieveModel::Multinomial | SieveModel::Retained => self.classes.len(),
        }
    }
}

/// The remarks of a survey's chamber, one per code (the first one's message, the survey named,
/// every item kept): bounded by the codes, not by the zones.
fn merged_remarks(name: &str, remarks: &[Warning]) -> Vec<Warning> {
    let mut merged: Vec<(Warning, usize)> = Vec::new();
    for w in remarks {
        match merged.iter_mut().find(|(m, _)| m.code == w.code) {
            Some((m, n)) => {
                m.items.extend(w.items.iter().cloned());
                *n += 1;
            }
            None => merged.push((w.clone(), 1)),
        }
    }
    (merged.into_iter())
        .map(|(w, n)| {
            let more = if n > 1 { format!(" (and {} more zones, all in `items`)", n - 1) } else { String::new() };
            Warning { message: format!("survey `{name}`: {}{more}", w.message), ..w }
        })
        .collect()
}

/// How the sieve data enter the fit (MODEL.md §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SieveModel {
    /// Residuals on the cumulative passing of every sieve, independent with one variance.
    Cumulative,
    /// Residuals on the retained fraction of every class (pan included) with the covariance of a
    /// multinomial sample, σ²(diag π − ππᵀ), π the predicted fractions: whitened by 1/√π (the
    /// Pearson χ², a generalised inverse; Cramér 1946 §30.1), one degree of freedom less per
    /// survey for the sum of the fractions.
    Multinomial,
    /// Residuals on the retained fraction of every class with independent noise of one variance
    /// on each class's mass, renormalised to sum 1 (as when every fraction is weighed and the
    /// analysis normalised): whitened by the projection off the predicted fractions (MODEL.md
    /// §8), one degree of freedom less per survey for their sum. The default: the best coverage
    /// of the three under noise on the fractions (docs/VALIDATION.md).
    #[default]
    Retained,
}

impl SieveModel {
    /// Every sieve model, by its request name.
    pub const ALL: [SieveModel; 3] = [SieveModel::Cumulative, SieveModel::Multinomial, SieveModel::Retained];

    /// The request name.
    pub fn name(self) -> &'static str {
        match self {
            SieveModel::Cumulative => "cumulative",
            SieveModel::Multinomial => "multinomial",
            SieveModel::Retained => "retained",
        }
    }
}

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
            if (t10 && start.breakage.t10.is_none()) || (seed && start.breakage.t10.is_some()) {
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
                s.problem(&start).map_err(|e| e.at(&format!("{label}[{i}]")))?;
            }
        }
        Ok(Self { surveys, validate, start, fit, bounds, max_iterations, sieve_model: SieveModel::default() })
    }

    /// The problem with another sieve model.
    pub fn with_sieve_model(mut self, sieve_model: SieveModel) -> Self {
        self.sieve_model = sieve_model;
        self
    }

    fn laws_at(&self, theta: &DVector<f64>) -> Laws {
        let mut laws = self.start;
        for (&p, &v) in self.fit.iter().zip(theta.iter()) {
            p.set(&mut laws, v);
        }
        laws
    }

    fn inside(&self, j: usize, value: f64) -> bool {
        self.bounds.get(j).is_some_and(|&(low, high)| value >= low && value <= high)
    }
}

/// One survey run through the model.
#[derive(Debug, Clone)]
struct Prediction {
    product: Distribution,
    energy: f64,
}

/// Residuals at θ, or why θ is not admissible.
enum Trial {
    Valid { residuals: DVector<f64>, ssr: f64, predictions: Vec<Prediction> },
    Invalid,
}

/// Run every fitted survey under `laws`; `Ok(Err(_))` when the laws are invalid somewhere
/// (including in the zones of the surveys to validate, so the answer can always predict them).
fn predict(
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
            return Ok(Err(e.at(&format!("validate[{i}]"))));
        }
    }
    let mut out = Vec::with_capacity(problem.surveys.len());
    for (i, s) in problem.surveys.iter().enumerate() {
        // One model run per zone counts as a sample; the cancellation check of the engine.
        progress::samples(s.zone_count() as u64, iteration as f64)?;
        match run_survey(s, &laws) {
            Ok(p) => out.push(p),
            Err(e) if e.is_cancelled() => return Err(e.into()),
            Err(e) => return Ok(Err(e.at(&format!("surveys[{i}]")))),
        }
    }
    Ok(Ok(out))
}

fn run_survey(survey: &Survey, laws: &Laws) -> Result<Prediction, ValidationError> {
    let result = survey.problem(laws)?.run()?;
    Ok(Prediction { product: result.product, energy: result.energy_per_cycle })
}

/// The two kinds of residual, each with its own variance (issue #31).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Passing,
    Energy,
}

impl Kind {
    fn index(self) -> usize {
        match self {
            Kind::Passing => 0,
            Kind::Energy => 1,
        }
    }
}

/// What one residual row is: its survey, its kind, and whether its variance is estimated (the
/// survey states no uncertainty for it).
#[derive(Debug, Clone, Copy)]
struct Row {
    survey: usize,
    kind: Kind,
    estimated: bool,
}

/// The residual rows of the fitted surveys, in the order of [`raw_residuals`].
fn layout(problem: &Calibration) -> Vec<Row> {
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
fn raw_residuals(problem: &Calibration, predictions: &[Prediction]) -> Vec<f64> {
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
struct Whitening {
    /// Variance of each kind for the rows whose variance is estimated (raw units).
    variance: [f64; 2],
    /// c_i of every row.
    pearson: Vec<f64>,
    /// scale_i of every row.
    scale: Vec<f64>,
    /// Retained model: per survey, the first row of its classes and the unit vector u = f/|f| of
    /// its predicted fractions; the whitened residuals of the block are projected off u.
    projections: Vec<(usize, Vec<f64>)>,
}

impl Whitening {
    fn new(problem: &Calibration, rows: &[Row], variance: [f64; 2], pearson: Vec<f64>) -> Self {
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
    fn projected(mut self, problem: &Calibration, predictions: &[Prediction]) -> Self {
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
    fn pearson(problem: &Calibration, predictions: &[Prediction]) -> Vec<f64> {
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

fn trial(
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
fn jacobian(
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

/// How the search ended.
#[derive(Debug, Clone)]
struct Outcome {
    theta: DVector<f64>,
    /// Whitened residuals at `theta`.
    residuals: DVector<f64>,
    /// Σ r̃² at `theta`.
    ssr: f64,
    predictions: Vec<Prediction>,
    iterations: usize,
    converged: bool,
    reason: String,
}

/// The damped normal equations of one iteration on the free parameters, in the coordinates z of
/// the steps `N z` along the active edges (N = I without any): `(Jᵀ J + λ Nᵀ D² N) z = −Nᵀ g`.
/// Without edges (`basis: None`) it does the unconstrained arithmetic itself rather than multiply
/// by an identity, so fits that never reach an edge stay bit for bit what they were.
struct DampedNormal {
    basis: Option<DMatrix<f64>>,
    jtj: DMatrix<f64>,
    gradient: DVector<f64>,
    /// The column norms of J N (the gradient test's scale).
    columns: Vec<f64>,
}

impl DampedNormal {
    fn new(jf: &DMatrix<f64>, gf: &DVector<f64>, basis: Option<DMatrix<f64>>) -> Self {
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
    fn step(&self, lambda: f64, scale: &[f64]) -> Option<DVector<f64>> {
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
struct Edge {
    margin: f64,
    normal: DVector<f64>,
    condition: EdgeCondition,
}

/// Which condition an [`Edge`] is, at which compression ratio ε; spelled out only in the
/// `on_validity_edge` warning.
#[derive(Debug, Clone, Copy)]
enum EdgeCondition {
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
fn validity_edges(problem: &Calibration, theta: &DVector<f64>) -> Vec<Edge> {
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
    let b = laws.breakage;
    if b.t10.is_none() {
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
fn binding_edges(edges: &[Edge], mut candidates: Vec<usize>, free: &[usize], gf: &DVector<f64>) -> Vec<usize> {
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
fn edge_basis(edges: &[Edge], active: &[usize], free: &[usize]) -> DMatrix<f64> {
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
fn levenberg_marquardt(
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
        ($iterations:expr, $converged:expr, $reason:expr) => {
            return Ok(Outcome {
                theta,
                residuals: r,
                ssr,
                predictions,
                iterations: $iterations - first_iteration,
                converged: $converged,
                reason: $reason.to_string(),
            })
        };
    }
    for iteration in first_iteration..last {
        if ssr == 0.0 {
            finish!(iteration, true, "the residuals are zero");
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
            let reason = if active.is_empty() {
                "the gradient vanishes on the free parameters"
            } else {
                "the gradient vanishes along the edge of the laws' validity"
            };
            finish!(iteration, true, reason);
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
                    finish!(
                        iteration + 1,
                        false,
                        "the search is blocked by the edge of the laws' validity (m ≤ 0, κ ∉ [0, 1] or α1 ≥ α2 in some \
                         zone): the optimum may lie outside the valid region; bound or fix a parameter"
                    );
                }
                finish!(iteration + 1, true, "the step is below the relative tolerance");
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
                        finish!(iteration + 1, true, "the objective no longer decreases");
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
            finish!(
                iteration + 1,
                false,
                "no valid step reduces the objective (damping exhausted): the surveys may not constrain the fitted \
                 parameters, or the optimum lies on the edge of the laws' validity"
            );
        }
    }
    let n = problem.max_iterations;
    finish!(last, false, format!("max_iterations ({n}) reached"))
}

/// The fit at its final weights: the search's outcome, the whitening it used, the Jacobian at
/// the optimum and which residuals count.
struct Fit {
    outcome: Outcome,
    white: Whitening,
    jac: DMatrix<f64>,
    /// False for a residual that is zero (within [`ZERO_RESIDUAL`]) at the optimum and in every
    /// Jacobian trial (a sieve above the feed's top size: passing 1 whatever the parameters): it
    /// does not count in m.
    informative: Vec<bool>,
    /// Residual count m: informative rows, less one per survey for the sum of its fractions
    /// (multinomial).
    m: usize,
    /// Whether each kind's variance was estimated (some informative row states no sd).
    estimated: [bool; 2],
    /// Leverage-corrected degrees of freedom of the estimated rows; `None` when ≤ 0.
    dof_estimated: Option<f64>,
    iterations: usize,
}

/// Fit by feasible generalised least squares (MODEL.md §8): Levenberg–Marquardt at fixed
/// weights; then each kind's variance component `σ_g² = Σ_g r² / (m_g − Σ_g h_ii)` (its own
/// squared residuals over its count less its share of the leverages h_ii of the hat matrix,
/// Carroll & Ruppert 1988 §2.3) and, with the multinomial model, π at the new optimum; refit
/// from there until the weights stop changing. A kind whose own degrees of freedom are below 1
/// shares one pooled component with the other estimated kind.
fn fit(problem: &Calibration) -> Result<Fit, EngineError> {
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
        if settled || !outcome.converged || round + 1 == MAX_ROUNDS {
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
fn sum_constraints(problem: &Calibration, rows: &[Row], informative: &[bool]) -> (f64, usize) {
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
fn leverages(jac: &DMatrix<f64>) -> Vec<f64> {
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
struct ScaledInverse {
    norms: Vec<f64>,
    inv: DMatrix<f64>,
    null: Vec<bool>,
}

impl ScaledInverse {
    fn of(jac: &DMatrix<f64>) -> Self {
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
            breakage: match b.t10 {
                Some(t) => CalibratedBreakage {
                    a1: None,
                    a2: None,
                    a3: None,
                    a4: None,
                    t10: Some(CalibratedT10 { a: t.a, b: t.b }),
                },
                None => {
                    CalibratedBreakage { a1: Some(b.a1), a2: Some(b.a2), a3: Some(b.a3), a4: Some(b.a4), t10: None }
                }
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

/// Fit the problem's parameters to its surveys and report the fit, its statistics and the
/// surveys measured against predicted. Cancellable through [`progress`].
pub fn calibrate(problem: &Calibration) -> Result<CalibrationReport, EngineError> {
    let fit = fit(problem)?;
    let outcome = &fit.outcome;
    let laws = problem.laws_at(&outcome.theta);
    let mut warnings: Vec<Warning> =
        problem.surveys.iter().chain(&problem.validate).flat_map(|s| s.remarks.iter().cloned()).collect();
    if !outcome.converged {
        warnings
            .push(Warning::remark(WarningCode::NotConverged, format!("the fit did not converge: {}", outcome.reason)));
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
        converged: outcome.converged,
        termination: outcome.reason.clone(),
        r_squared: r_squared(problem, &fit, objective),
        dof: m.saturating_sub(p),
        residual_count: m,
        validation,
        warnings,
    };
    check_report_finite(&report)?;
    Ok(report)
}

/// z(0.975) of the standard normal.
const NORMAL_975: f64 = 1.959_963_984_540_054;

/// What the linearisation at the optimum tells.
struct Statistics {
    identifiable: Vec<bool>,
    /// Cov_jj of the identifiable j: the full (marginal) covariance, no parameter held.
    variance: Vec<Option<f64>>,
    /// Indices (into `fit`) of the rows/columns of `correlation`.
    correlated: Vec<usize>,
    correlation: Vec<Vec<f64>>,
}

/// Identifiability, covariance and correlation from the whitened Jacobian at the optimum:
/// `Cov = (J̃ᵀJ̃)⁺` (the variances are in the whitening), see [`ScaledInverse`].
fn statistics(jac: &DMatrix<f64>) -> Statistics {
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
fn profile_interval(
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

fn profile_end(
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
fn r_squared(problem: &Calibration, fit: &Fit, ssr: f64) -> Option<f64> {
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

fn survey_fits(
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
fn check_report_finite(r: &CalibrationReport) -> Result<(), EngineError> {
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
    super::check_finite("calibration results", &scalars, &[])
}
