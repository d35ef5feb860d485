//! `POST /v1/calibrate` (and `crusher-cycle calibrate`): plant surveys and the parameters to fit
//! (issue #15). The answer is the engine's `CalibrationReport`, serialised as it is.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::crushing::{ChamberDto, CrushingDto};
use super::size_reduction::{laws_to_model, zones_to_model};
use super::{
    clip, BreakageDto, CycleRequest, CycleRequestSchema, FeedDto, FractionUnitDto, PressureDto, SelectionDto, ZoneDto,
};
use crate::engine::calibration::{
    Calibration, Laws, MeasuredEnergy, Parameter, SieveModel, Survey, SurveyChamber, SurveyZones,
    DEFAULT_MAX_ITERATIONS, MAX_SURVEYS,
};
use crate::engine::{Warning, WarningCode};
use crate::model::chamber::pressure::PressureLaw;
use crate::model::comminution::{Breakage, Distribution, FractionUnit, SizeClasses};
use crate::model::validation::{positive, FieldPath, ValidationError};

/// A calibration: surveys to fit, optional surveys to validate, start values and the names of
/// the parameters to fit.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CalibrateRequest {
    /// Plant surveys to fit, 1 to 50 (counted while parsing: more is refused before it is built).
    #[serde(deserialize_with = "super::bounded::at_most::<_, _, MAX_SURVEYS>")]
    #[schema(min_items = 1, max_items = 50)]
    pub surveys: Vec<SurveyDto>,
    /// Start values of the fitted selection parameters and values of the others (defaults as in `/v1/size-reduction`).
    /// These top-level laws replace those inside a survey's `cycle.crushing`.
    #[serde(default)]
    pub selection: SelectionDto,
    /// Start values of the fitted breakage parameters and values of the others; they replace a survey's
    /// `cycle.crushing.breakage`.
    #[serde(default)]
    pub breakage: BreakageDto,
    /// Start values of the fitted pressure parameters and values of the others; they replace a survey's
    /// `cycle.crushing.pressure` (also in the derivation of its chamber's zones).
    #[serde(default)]
    pub pressure: PressureDto,
    /// Parameters to fit, by name: `selection.alpha1`, `selection.alpha2`, `selection.k3`, `selection.compression_scale`,
    /// `selection.compression_exponent`, `breakage.a1` … `breakage.a4` (seed law), `breakage.t10.a`, `breakage.t10.b` (t10 law),
    /// `pressure.k1`, `pressure.k2`, `pressure.k_sigma`. Default: the breakage law's (`breakage.a1`–`a4` or `breakage.t10.a`, `.b`), plus `pressure.k2` when a survey
    /// has a measured energy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<Vec<String>>,
    /// Bounds [low, high] per parameter name (unit of the parameter: Pa for k1, k2, else dimensionless), inside the
    /// law's validity (α1 ≥ 0, α2 > 0, K3 > 0, k1, k2, kσ ≥ 0). Defaults: α1 0.5–0.95, α2 1.7–3.5, K3 1–3 (King 2001),
    /// a1..a4 unbounded but kept where m > 0 and κ ∈ [0, 1] in every zone, k1, k2, kσ ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<BTreeMap<String, [f64; 2]>>,
    /// Surveys predicted with the fitted parameters but not fitted, at most 50.
    #[serde(
        default,
        skip_serializing_if = "Vec::is_empty",
        deserialize_with = "super::bounded::at_most::<_, _, MAX_SURVEYS>"
    )]
    #[schema(max_items = 50)]
    pub validate: Vec<SurveyDto>,
    /// Most Levenberg–Marquardt iterations, 1 to 1000, per reweighting round and per profile refit. Default 200.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_iterations: Option<usize>,
    /// How the sieve data enter the fit: `retained` (default; residuals on the retained fractions with independent
    /// noise on each class's weighed mass, renormalised to sum 1), `cumulative` (residuals on the cumulative passing of
    /// every sieve, independent) or `multinomial` (residuals on the retained fractions with the covariance of a
    /// multinomial sample of particles; for products split or counted from a sample of limited size).
    #[serde(default)]
    pub sieve_model: SieveModelDto,
}

/// How the sieve data enter the fit (docs/MODEL.md §8).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = SieveModel)]
pub enum SieveModelDto {
    /// Cumulative passing residuals, independent with one variance.
    Cumulative,
    /// Retained-fraction residuals with the multinomial covariance σ²(diag π − ππᵀ) (Pearson whitening).
    Multinomial,
    /// Retained-fraction residuals with independent noise on each class's mass, renormalised (default).
    #[default]
    Retained,
}

/// One plant survey: feed, measured product on the same sieves, the crushing conditions (zones by
/// hand or a cycle whose chamber gives them) and optionally the measured crushing energy.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Survey)]
pub struct SurveyDto {
    /// Name shown in the answer (at most 100 characters are shown); default `survey i` (1-based; `validation i` for
    /// `validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Feed size distribution (any feed form of `/v1/size-reduction`); its sieves are the survey's. Required with
    /// `zones`; with `cycle` the default is the cycle's `crushing.feed`, and a feed given here wins over it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feed: Option<FeedDto>,
    pub product: MeasuredProductDto,
    /// Crushing zones from the feed end to the discharge (as in `/v1/size-reduction`), 1 to 1000, at least one with
    /// compression_ratio > 0. Give exactly one of `zones` and `cycle`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zones: Option<Vec<ZoneDto>>,
    /// The crushing conditions as a `/v1/cycle` request with a `crushing.chamber`: the zones come from the liner
    /// geometry and the mantle motion over one period, exactly as `/v1/cycle` derives them (and again for each new
    /// `pressure.k1`, `k2` a trial of the fit meets: the zones' ε depend on them). The period T gives the cycle frequency
    /// 1/T (Hz); `crushing.throughput` (kg/s) is the throughput when the survey gives none. The calibration's
    /// top-level `selection`, `breakage` and `pressure` replace those of `crushing` (warning
    /// `cycle_laws_overridden` when they differ); `crushing.zones` must be absent and `output` is not used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<CycleRequestSchema>)]
    pub cycle: Option<Box<CycleRequest>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy: Option<MeasuredEnergyDto>,
    /// Mass throughput (kg/s), > 0; needed with `energy.specific_energy` and for the work index. Default with a
    /// `cycle`: its `crushing.throughput`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throughput: Option<f64>,
    /// Cycle (gyration) frequency (Hz), > 0; needed with `energy.power` or `energy.specific_energy`. Or give `omega`.
    /// With a `cycle` its 1/T is used (warning `cycle_frequency_overridden` when this one differs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_frequency: Option<f64>,
    /// Cycle angular frequency ω (rad/s), > 0, instead of `cycle_frequency`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// Weight multiplying the survey's squared residuals (dimensionless), > 0. Default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
}

/// The measured product on the feed's sieves: exactly one of `retained`, `passing`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[schema(as = MeasuredProduct)]
pub struct MeasuredProductDto {
    /// Sieve apertures (m), optional; when given they must equal the feed's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sieves: Option<Vec<f64>>,
    /// Mass retained on each sieve, then the pan (N+1 values, in `unit`); must sum to 1 (or 100 %) within 0.1 %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retained: Option<Vec<f64>>,
    /// Cumulative mass passing each sieve (N values, in `unit`), non-increasing towards the finer sieves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passing: Option<Vec<f64>>,
    /// Unit of `retained`, `passing` and `sd`: `fraction` (default) or `percent`.
    #[serde(default)]
    pub unit: FractionUnitDto,
    /// Measurement uncertainty, > 0, in `unit`: the standard deviation of each retained value before renormalising
    /// (`sieve_model` `retained`), of each passing value (`cumulative`), or the multinomial scale 1/√N of a sample of N
    /// particles (`multinomial`: Var f_k = sd² π_k(1 − π_k)).
    /// Default: estimated from the surveys that give none (one variance for all their sieves).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd: Option<f64>,
}

/// The measured crushing energy: exactly one of the three forms.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[schema(as = MeasuredEnergy)]
pub struct MeasuredEnergyDto {
    /// Crushing energy per cycle E1 (J), > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crushing_per_cycle: Option<f64>,
    /// Crushing power (W), > 0; needs the survey's cycle frequency.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power: Option<f64>,
    /// Specific crushing energy (kWh/t), > 0; needs the survey's throughput and cycle frequency.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub specific_energy: Option<f64>,
    /// Standard deviation of the measured energy, > 0, in the unit of the form given (J, W or kWh/t). Default:
    /// estimated from the surveys that give none (one variance of the relative energy residuals).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd: Option<f64>,
}

impl MeasuredProductDto {
    fn to_model(&self, classes: &SizeClasses) -> Result<Distribution, ValidationError> {
        if let Some(sieves) = &self.sieves {
            if sieves.as_slice() != classes.sieves() {
                return Err(ValidationError::new(
                    "sieves",
                    "the product must be measured on the feed's sieves (same apertures, same order)",
                ));
            }
        }
        let unit = match self.unit {
            FractionUnitDto::Fraction => FractionUnit::Fraction,
            FractionUnitDto::Percent => FractionUnit::Percent,
        };
        match (&self.retained, &self.passing) {
            (Some(r), None) => Distribution::from_retained(classes, r, unit),
            (None, Some(p)) => Distribution::from_passing(classes, p, unit),
            _ => Err(ValidationError::new("", "give exactly one of `retained`, `passing`")),
        }
    }
}

impl MeasuredProductDto {
    /// `sd` as a fraction.
    fn sd_fraction(&self) -> Option<f64> {
        match self.unit {
            FractionUnitDto::Fraction => self.sd,
            FractionUnitDto::Percent => self.sd.map(|sd| sd / 100.0),
        }
    }
}

impl MeasuredEnergyDto {
    /// `sd` relative to the value given (the relative energy residual's sd); `sd` itself is
    /// checked by the survey (`energy.sd`).
    fn relative_sd(&self) -> Option<f64> {
        let value = self.crushing_per_cycle.or(self.power).or(self.specific_energy)?;
        self.sd.map(|sd| if sd > 0.0 && sd.is_finite() { sd / value } else { sd })
    }

    fn to_model(&self) -> Result<MeasuredEnergy, ValidationError> {
        match (self.crushing_per_cycle, self.power, self.specific_energy) {
            (Some(e), None, None) => Ok(MeasuredEnergy::PerCycle(e)),
            (None, Some(p), None) => Ok(MeasuredEnergy::Power(p)),
            (None, None, Some(s)) => Ok(MeasuredEnergy::SpecificEnergy(s)),
            _ => Err(ValidationError::new("", "give exactly one of `crushing_per_cycle`, `power`, `specific_energy`")),
        }
    }
}

impl SurveyDto {
    /// The engine's survey, a chamber's zones derived under `start.pressure`; field paths
    /// relative to the survey.
    fn to_model(&self, default_name: String, start: &Laws, max_samples: usize) -> Result<Survey, ValidationError> {
        let cycle = match (&self.zones, &self.cycle) {
            (Some(_), Some(_)) => {
                return Err(ValidationError::new(
                    "cycle",
                    "give the zones by hand (`zones`) or a cycle whose chamber gives them (`cycle`), not both",
                ))
            }
            (None, None) => {
                return Err(ValidationError::new(
                    "zones",
                    "give the crushing zones (`zones`) or a cycle with a crushing chamber (`cycle`)",
                ))
            }
            (_, Some(cycle)) => Some(SurveyCycle::of(cycle)?),
            (Some(_), None) => None,
        };
        // The survey's own feed wins over its cycle's.
        let (feed, feed_field) = match (&self.feed, &cycle) {
            (Some(feed), _) => (feed, "feed"),
            (None, Some(c)) => (&c.crushing.feed, "cycle.crushing.feed"),
            (None, None) => return Err(ValidationError::new("feed", "give the feed of the survey")),
        };
        let (classes, feed) = feed.to_model().map_err(|e| e.at(feed_field))?;
        let product = self.product.to_model(&classes).map_err(|e| e.at("product"))?;
        let energy = self.energy.as_ref().map(|e| e.to_model().map_err(|e| e.at("energy"))).transpose()?;
        let frequency = match (self.cycle_frequency, self.omega) {
            (Some(_), Some(_)) => {
                return Err(ValidationError::new("omega", "give either `cycle_frequency` or `omega`, not both"))
            }
            (f, None) => f,
            (None, Some(w)) => Some(w / std::f64::consts::TAU),
        };
        let frequency_field = if self.omega.is_some() { "omega" } else { "cycle_frequency" };
        // Echoed in the answer and its warnings: clipped to the quoting length (docs/API.md).
        let name = self.name.as_deref().map_or(default_name, clip);
        let mut throughput = self.throughput;
        let mut remarks = Vec::new();
        let zones = match cycle {
            None => SurveyZones::ByHand(zones_to_model(self.zones.as_deref().unwrap_or(&[]))?),
            Some(c) => {
                if throughput.is_none() {
                    throughput = c.crushing.throughput.map(|t| positive("cycle.crushing.throughput", t)).transpose()?;
                }
                remarks.extend(overridden_laws(&name, c.crushing, start));
                let input = c.request.to_model(max_samples).map_err(|e| e.at("cycle"))?;
                let chamber = c.chamber.to_input().map_err(|e| e.at("cycle.crushing.chamber"))?;
                let chamber = SurveyChamber::new(input, chamber, &start.pressure).map_err(|e| e.at("cycle"))?;
                SurveyZones::Chamber(Box::new(chamber))
            }
        };
        let weight = self.weight.unwrap_or(1.0);
        let energy_sd = match &self.energy {
            Some(e) => e.relative_sd(),
            None => None,
        };
        let mut survey = Survey::new(name, classes, feed, zones, product, energy, throughput, frequency, weight)
            .map_err(|mut e| {
                if e.field == FieldPath::name("cycle_frequency") {
                    e.field = frequency_field.into();
                }
                e
            })?
            .with_uncertainty(self.product.sd_fraction(), energy_sd)?;
        survey.remarks.extend(remarks);
        Ok(survey)
    }
}

/// A survey's cycle with its crushing section and chamber.
struct SurveyCycle<'a> {
    request: &'a CycleRequest,
    crushing: &'a CrushingDto,
    chamber: &'a ChamberDto,
}

impl<'a> SurveyCycle<'a> {
    /// Field paths relative to the survey: `cycle.crushing.chamber` (none), `cycle.crushing.zones` (given).
    fn of(request: &'a CycleRequest) -> Result<Self, ValidationError> {
        let Some((crushing, chamber)) = request.crushing.as_ref().and_then(|c| c.chamber.as_ref().map(|ch| (c, ch)))
        else {
            return Err(ValidationError::new(
                "cycle.crushing.chamber",
                "a survey's cycle needs a crushing chamber: its zones come from the liner geometry (zones by hand go \
                 in the survey's `zones`, without a cycle)",
            ));
        };
        if crushing.zones.is_some() {
            return Err(ValidationError::new(
                "cycle.crushing.zones",
                "the zones of a survey's cycle come from `crushing.chamber`: leave out `crushing.zones`",
            ));
        }
        Ok(Self { request, crushing, chamber })
    }
}

/// The `cycle_laws_overridden` remark when the cycle's `crushing` laws differ from the
/// calibration's `start` (an invalid law differs too: it is not used); `items` names the laws.
fn overridden_laws(name: &str, crushing: &CrushingDto, start: &Laws) -> Option<Warning> {
    let laws = laws_to_model(&crushing.selection, crushing.breakage.as_ref(), &crushing.pressure).ok();
    let differ = [
        ("selection", laws.is_none_or(|l| l.0 != start.selection)),
        ("breakage", laws.is_none_or(|l| l.1 != start.breakage)),
        ("pressure", laws.is_none_or(|l| l.2 != start.pressure)),
    ];
    let items: Vec<String> = differ.iter().filter(|d| d.1).map(|d| d.0.to_string()).collect();
    (!items.is_empty()).then(|| {
        Warning::remark(
            WarningCode::CycleLawsOverridden,
            format!(
                "survey `{name}`: the laws of its cycle's `crushing` ({}) differ from the calibration's top-level ones, \
                 which replace them",
                items.join(", ")
            ),
        )
        .about(items.iter().map(|i| format!("cycle.crushing.{i}")))
    })
}

impl CalibrateRequest {
    /// Validate and convert to the engine's problem (the zones of the surveys' chambers derived,
    /// under the request's cancellation); field paths relative to the request. `max_samples`
    /// bounds the time grid and sample tables of a survey's cycle, as in `/v1/cycle`.
    pub fn to_model(&self, max_samples: usize) -> Result<Calibration, ValidationError> {
        if self.surveys.is_empty() || self.surveys.len() > MAX_SURVEYS {
            return Err(ValidationError::new(
                "surveys",
                format!("give between 1 and {MAX_SURVEYS} surveys to fit, got {}", self.surveys.len()),
            ));
        }
        if self.validate.len() > MAX_SURVEYS {
            return Err(ValidationError::new(
                "validate",
                format!("give at most {MAX_SURVEYS} surveys to validate, got {}", self.validate.len()),
            ));
        }
        // Each law's own checks name its fields (`selection.alpha2`, …).
        let s = &self.selection;
        let b = &self.breakage;
        let p = &self.pressure;
        let start = Laws {
            selection: s.to_model().map_err(|e| e.at("selection"))?,
            breakage: b.to_model().map_err(|e| e.at("breakage"))?,
            pressure: PressureLaw::new(p.k1, p.k2, p.k_sigma).map_err(|e| e.at("pressure"))?,
        };
        let convert = |list: &[SurveyDto], label: &'static str, name: &str| {
            list.iter()
                .enumerate()
                .map(|(i, s)| {
                    s.to_model(format!("{name} {}", i + 1), &start, max_samples)
                        .map_err(|e| e.at(FieldPath::name(label).item(i)))
                })
                .collect::<Result<Vec<_>, _>>()
        };
        let surveys = convert(&self.surveys, "surveys", "survey")?;
        let validate = convert(&self.validate, "validate", "validation")?;
        let fit = match &self.fit {
            Some(names) => names
                .iter()
                .enumerate()
                .map(|(i, n)| Parameter::from_name(n).ok_or_else(|| unknown_parameter(format!("fit[{i}]"), n)))
                .collect::<Result<Vec<_>, _>>()?,
            None => {
                let mut fit = match start.breakage {
                    Breakage::Seed(_) => vec![Parameter::A1, Parameter::A2, Parameter::A3, Parameter::A4],
                    Breakage::T10(_) => vec![Parameter::T10A, Parameter::T10B],
                };
                if surveys.iter().any(|s| s.energy.is_some()) {
                    fit.push(Parameter::K2);
                }
                fit
            }
        };
        let bounds = self
            .bounds
            .iter()
            .flatten()
            .map(|(name, [low, high])| {
                Parameter::from_name(name)
                    .map(|p| (p, *low, *high))
                    .ok_or_else(|| unknown_parameter(format!("bounds.{name}"), name))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let max_iterations = self.max_iterations.unwrap_or(DEFAULT_MAX_ITERATIONS);
        let sieve_model = match self.sieve_model {
            SieveModelDto::Cumulative => SieveModel::Cumulative,
            SieveModelDto::Multinomial => SieveModel::Multinomial,
            SieveModelDto::Retained => SieveModel::Retained,
        };
        Ok(Calibration::new(surveys, validate, start, fit, &bounds, max_iterations)?.with_sieve_model(sieve_model))
    }
}

fn unknown_parameter(field: String, name: &str) -> ValidationError {
    let known: Vec<&str> = Parameter::ALL.iter().map(|p| p.name()).collect();
    ValidationError::new(field, format!("unknown parameter `{name}`; known: {}", known.join(", ")))
}
