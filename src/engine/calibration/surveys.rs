//! Surveys: a plant's measured feed, product and energy with its zones (by hand or from the
//! crushing chamber, cached per frequency), validated where they are built; the sieve models.

use std::sync::Mutex;

use super::parameters::Laws;
use crate::engine::{crushing_period, geometry_zone_error, geometry_zones, ChamberInput, CycleInput};
use crate::engine::{Warning, WarningCode};
use crate::model::chamber::pressure::PressureLaw;
use crate::model::comminution::{Distribution, SizeClasses, SizeReduction, Zone, MAX_ZONES};
use crate::model::validation::{positive, FieldPath, ValidationError};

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
pub(super) const CACHED_ZONE_SETS: usize = 4;

/// The zones of the latest (k1, k2), most recent first. The zones are a function of (k1, k2),
/// so a hit gives the same numbers as a new derivation (the fit stays deterministic).
#[derive(Debug, Default)]
pub(super) struct ZoneCache(Mutex<Vec<ZoneSet>>);

/// The zones derived under one (k1, k2) (Pa, Pa).
pub(super) type ZoneSet = ((f64, f64), Vec<Zone>);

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
    pub(super) fn zones(&self, law: &PressureLaw) -> Result<Vec<Zone>, ValidationError> {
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
pub(super) const SAME_FREQUENCY: f64 = 8.0 * f64::EPSILON;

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
    pub(super) fn zone_count(&self) -> usize {
        match &self.zones {
            SurveyZones::ByHand(z) => z.len(),
            SurveyZones::Chamber(c) => c.zones.len(),
        }
    }

    /// The compression ratios of the zones that compress (where the breakage law applies) under
    /// `law`; `None` when the chamber's zones cannot be derived (a trial then says why).
    pub(super) fn compression_ratios(&self, law: &PressureLaw) -> Option<Vec<f64>> {
        let ratios = |zones: &[Zone]| zones.iter().filter(|z| z.compresses()).map(|z| z.compression_ratio).collect();
        match &self.zones {
            SurveyZones::ByHand(z) => Some(ratios(z)),
            SurveyZones::Chamber(c) => c.zones(law).ok().map(|z| ratios(&z)),
        }
    }

    /// The size-reduction problem of this survey under `laws` (validity of the laws in its zones;
    /// a chamber's zones under `laws.pressure`, their errors naming `cycle.crushing.chamber`).
    pub(super) fn problem(&self, laws: &Laws) -> Result<SizeReduction, ValidationError> {
        let zones = match &self.zones {
            SurveyZones::ByHand(z) => z.clone(),
            SurveyZones::Chamber(c) => c.zones(&laws.pressure).map_err(|e| e.at("cycle"))?,
        };
        SizeReduction::new(self.classes.clone(), self.feed.clone(), zones, laws.selection, laws.breakage, laws.pressure)
            .map_err(|e| match &self.zones {
                SurveyZones::Chamber(_) if e.field.is_under(&FieldPath::name("zones")) => {
                    geometry_zone_error(e).at("cycle")
                }
                _ => e,
            })
    }

    /// Sieve residual rows under `model`: one per sieve (cumulative), one per class (multinomial).
    pub(super) fn sieve_rows(&self, model: SieveModel) -> usize {
        match model {
            SieveModel::Cumulative => self.classes.sieve_count(),
            SieveModel::Multinomial | SieveModel::Retained => self.classes.len(),
        }
    }
}

/// The remarks of a survey's chamber, one per code (the first one's message, the survey named,
/// every item kept): bounded by the codes, not by the zones.
pub(super) fn merged_remarks(name: &str, remarks: &[Warning]) -> Vec<Warning> {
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
