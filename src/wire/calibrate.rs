//! `POST /v1/calibrate` (and `crusher-cycle calibrate`): plant surveys and the parameters to fit
//! (issue #15). The answer is the engine's `CalibrationReport`, serialised as it is.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{BreakageDto, FeedDto, FractionUnitDto, PressureDto, SelectionDto, ZoneDto};
use crate::engine::calibration::{
    Calibration, Laws, MeasuredEnergy, Parameter, Survey, DEFAULT_MAX_ITERATIONS, MAX_SURVEYS,
};
use crate::model::chamber::pressure::PressureLaw;
use crate::model::comminution::{Breakage, Distribution, FractionUnit, Selection, SizeClasses, Zone};
use crate::model::validation::ValidationError;

/// A calibration: surveys to fit, optional surveys to validate, start values and the names of
/// the parameters to fit.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CalibrateRequest {
    /// Plant surveys to fit, 1 to 50.
    pub surveys: Vec<SurveyDto>,
    /// Start values of the fitted selection parameters and values of the others (defaults as in `/v1/size-reduction`).
    #[serde(default)]
    pub selection: SelectionDto,
    /// Start values of the fitted breakage parameters and values of the others.
    #[serde(default)]
    pub breakage: BreakageDto,
    /// Start values of the fitted pressure parameters and values of the others.
    #[serde(default)]
    pub pressure: PressureDto,
    /// Parameters to fit, by name: `selection.alpha1`, `selection.alpha2`, `selection.k3`, `breakage.a1` … `breakage.a4`,
    /// `pressure.k1`, `pressure.k2`, `pressure.k_sigma`. Default: `breakage.a1`–`a4`, plus `pressure.k2` when a survey
    /// has a measured energy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<Vec<String>>,
    /// Bounds [low, high] per parameter name (unit of the parameter: Pa for k1, k2, else dimensionless), inside the
    /// law's validity (α1 ≥ 0, α2 > 0, K3 > 0, k1, k2, kσ ≥ 0). Defaults: α1 0.5–0.95, α2 1.7–3.5, K3 1–3 (King 2001),
    /// a1..a4 unbounded but kept where m > 0 and κ ∈ [0, 1] in every zone, k1, k2, kσ ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<BTreeMap<String, [f64; 2]>>,
    /// Surveys predicted with the fitted parameters but not fitted, at most 50.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validate: Vec<SurveyDto>,
    /// Most Levenberg–Marquardt iterations, 1 to 1000. Default 200.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_iterations: Option<usize>,
}

/// One plant survey: feed, measured product on the same sieves, the crushing zones and
/// optionally the measured crushing energy.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Survey)]
pub struct SurveyDto {
    /// Name shown in the answer; default `survey i` (1-based; `validation i` for `validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Feed size distribution (any feed form of `/v1/size-reduction`); its sieves are the survey's.
    pub feed: FeedDto,
    pub product: MeasuredProductDto,
    /// Crushing zones from the feed end to the discharge (as in `/v1/size-reduction`), 1 to 1000, at least one with
    /// compression_ratio > 0. (Zones from a `cycle` chamber geometry are not supported yet.)
    pub zones: Vec<ZoneDto>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy: Option<MeasuredEnergyDto>,
    /// Mass throughput (kg/s), > 0; needed with `energy.specific_energy` and for the work index.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throughput: Option<f64>,
    /// Cycle (gyration) frequency (Hz), > 0; needed with `energy.power` or `energy.specific_energy`. Or give `omega`.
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
    /// Unit of `retained` and `passing`: `fraction` (default) or `percent`.
    #[serde(default)]
    pub unit: FractionUnitDto,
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

impl MeasuredEnergyDto {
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
    /// The engine's survey; field paths relative to the survey.
    fn to_model(&self, default_name: String) -> Result<Survey, ValidationError> {
        let (classes, feed) = self.feed.to_model().map_err(|e| e.at("feed"))?;
        let product = self.product.to_model(&classes).map_err(|e| e.at("product"))?;
        let zones = self
            .zones
            .iter()
            .enumerate()
            .map(|(k, z)| {
                Zone::new(z.compression_ratio, z.closed_gap, z.bed_height, z.area)
                    .map_err(|e| e.at(&format!("zones[{k}]")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let energy = self.energy.as_ref().map(|e| e.to_model().map_err(|e| e.at("energy"))).transpose()?;
        let frequency = match (self.cycle_frequency, self.omega) {
            (Some(_), Some(_)) => {
                return Err(ValidationError::new("omega", "give either `cycle_frequency` or `omega`, not both"))
            }
            (f, None) => f,
            (None, Some(w)) => Some(w / std::f64::consts::TAU),
        };
        let frequency_field = if self.omega.is_some() { "omega" } else { "cycle_frequency" };
        Survey::new(
            self.name.clone().unwrap_or(default_name),
            classes,
            feed,
            zones,
            product,
            energy,
            self.throughput,
            frequency,
            self.weight.unwrap_or(1.0),
        )
        .map_err(|mut e| {
            if e.field == "cycle_frequency" {
                e.field = frequency_field.into();
            }
            e
        })
    }
}

impl CalibrateRequest {
    /// Validate and convert to the engine's problem; field paths relative to the request.
    pub fn to_model(&self) -> Result<Calibration, ValidationError> {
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
        let convert = |list: &[SurveyDto], label: &str, name: &str| {
            list.iter()
                .enumerate()
                .map(|(i, s)| s.to_model(format!("{name} {}", i + 1)).map_err(|e| e.at(&format!("{label}[{i}]"))))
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
                let mut fit = vec![Parameter::A1, Parameter::A2, Parameter::A3, Parameter::A4];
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
        // Each law's own checks name its fields (`selection.alpha2`, …).
        let s = &self.selection;
        let b = &self.breakage;
        let p = &self.pressure;
        let start = Laws {
            selection: Selection::new(s.alpha1, s.alpha2, s.k3).map_err(|e| e.at("selection"))?,
            breakage: Breakage::new(b.a1, b.a2, b.a3, b.a4).map_err(|e| e.at("breakage"))?,
            pressure: PressureLaw::new(p.k1, p.k2, p.k_sigma).map_err(|e| e.at("pressure"))?,
        };
        let max_iterations = self.max_iterations.unwrap_or(DEFAULT_MAX_ITERATIONS);
        Calibration::new(surveys, validate, start, fit, &bounds, max_iterations)
    }
}

fn unknown_parameter(field: String, name: &str) -> ValidationError {
    let known: Vec<&str> = Parameter::ALL.iter().map(|p| p.name()).collect();
    ValidationError::new(field, format!("unknown parameter `{name}`; known: {}", known.join(", ")))
}
