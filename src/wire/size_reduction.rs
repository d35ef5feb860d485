//! `POST /v1/size-reduction`: feed size distribution, crushing zones and the parameters of the
//! selection, breakage and pressure laws (MODEL.md §6–7). The request is reused as is as the
//! optional `crushing` section of the cycle request.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::chamber::pressure::PressureLaw;
use crate::model::comminution::{
    sqrt2_series, Breakage, Distribution, FractionUnit, Selection, SizeClasses, SizeLaw, SizeReduction, Zone, MAX_ZONES,
};
use crate::model::validation::{positive, ValidationError};

/// A size-reduction analysis: the feed passes the zones in order (feed end first).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SizeReductionRequest {
    pub feed: FeedDto,
    /// Crushing zones from the feed end to the discharge, 1 to 1000.
    pub zones: Vec<ZoneDto>,
    #[serde(default)]
    pub selection: SelectionDto,
    /// Breakage law (seed eq. 49); absent: the defaults, fitted for ε in [0.1, 0.3] (warning `outside_calibrated_range` beyond).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakage: Option<BreakageDto>,
    #[serde(default)]
    pub pressure: PressureDto,
    /// Mass throughput (kg/s), > 0; with a cycle frequency gives the crushing power's specific energy (kWh/t).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throughput: Option<f64>,
    /// Cycle (gyration) frequency (Hz), > 0; gives the crushing power. Give this or `omega`, not both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_frequency: Option<f64>,
    /// Cycle angular frequency ω (rad/s), > 0; the cycle frequency is ω/2π. Give this or `cycle_frequency`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
}

/// Feed size distribution: a sieve series (`sieves` or `series`) and exactly one of
/// `retained`, `passing`, `rosin_rammler`, `gates_gaudin_schuhmann`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[schema(as = Feed)]
pub struct FeedDto {
    /// Sieve apertures x_1 > x_2 > … > x_N (m), strictly descending, 1 to 200 sieves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sieves: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series: Option<SieveSeriesDto>,
    /// Top size x_0 (m), the upper bound of the coarsest class; > x_1; default √2 x_1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top_size: Option<f64>,
    /// Mass retained on each sieve, then the pan (N+1 values, in `unit`); must sum to 1 (or 100 %) within 0.1 %, then renormalised.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retained: Option<Vec<f64>>,
    /// Cumulative mass passing each sieve (N values, in `unit`), non-increasing towards the finer sieves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passing: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rosin_rammler: Option<RosinRammlerDto>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gates_gaudin_schuhmann: Option<GatesGaudinSchuhmannDto>,
    /// Unit of `retained` and `passing`: `fraction` (mass fractions, sum 1; default) or `percent` (sum 100).
    #[serde(default)]
    pub unit: FractionUnitDto,
}

/// A √2 sieve series x_j = largest / √2^(j−1), down to no finer than `smallest`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = SieveSeries)]
pub struct SieveSeriesDto {
    /// Coarsest sieve x_1 (m), > 0.
    pub largest: f64,
    /// Finest admissible sieve (m), 0 < smallest ≤ largest; at most 200 sieves.
    pub smallest: f64,
}

/// Rosin–Rammler law: passing P(x) = 1 − exp(−(x/d63)^n).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = RosinRammler)]
pub struct RosinRammlerDto {
    /// Size through which 63.2 % passes (m), > 0.
    pub d63: f64,
    /// Uniformity exponent n (dimensionless), > 0.
    pub exponent: f64,
}

/// Gates–Gaudin–Schuhmann law: passing P(x) = (x/top_size)^m below the top size.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = GatesGaudinSchuhmann)]
pub struct GatesGaudinSchuhmannDto {
    /// Top size of the law, where 100 % passes (m), > 0.
    pub top_size: f64,
    /// Distribution modulus m (dimensionless), > 0.
    pub exponent: f64,
}

/// Unit of given mass fractions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = FractionUnit)]
pub enum FractionUnitDto {
    /// Mass fractions, summing to 1.
    #[default]
    Fraction,
    /// Mass percent, summing to 100.
    Percent,
}

/// One crushing zone: by default one compression of the bed per cycle, acting on the whole stream.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = CrushingZone)]
pub struct ZoneDto {
    /// Compression ratio ε (dimensionless), < 1; ε ≤ 0: not compressed (no breakage, no energy).
    pub compression_ratio: f64,
    /// Closed gap g_c (m), > 0, ≤ bed_height; scales the selection ramp.
    pub closed_gap: f64,
    /// Bed height b_k, the open gap (m), > 0.
    pub bed_height: f64,
    /// Liner area A_k of the zone (m²), > 0.
    pub area: f64,
    /// Compression strokes of the bed per cycle (dimensionless), > 0, default 1; E1_k = strokes · A_k b_k ∫p dε.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strokes: Option<f64>,
    /// Share of the stream the zone compresses (dimensionless), 0..=1, default 1; the selection is scaled by it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub share: Option<f64>,
}

/// King/Whiten selection ramp on the closed gap (MODEL.md §6). Defaults: King (2001).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = SelectionFunction)]
#[serde(default)]
pub struct SelectionDto {
    /// α1 (dimensionless), ≥ 0: particles below α1·g_c do not break. Default 0.6.
    pub alpha1: f64,
    /// α2 (dimensionless), > α1: particles above α2·g_c always break. Default 2.0.
    pub alpha2: f64,
    /// Ramp exponent K3 (dimensionless), > 0. Default 2.3.
    pub k3: f64,
}

/// Breakage law of seed eq. 49: m = a1 + a2 ε, κ = a3 + a4 ε (MODEL.md §6). Defaults are a
/// t10 fit valid for ε ≈ 0.1–0.3 (placeholders to calibrate); with them ε above ≈ 0.30 gives κ < 0.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = BreakageFunction)]
#[serde(default)]
pub struct BreakageDto {
    /// a1 (dimensionless). Default 5.74.
    pub a1: f64,
    /// a2 (dimensionless). Default −14.35.
    pub a2: f64,
    /// a3 (dimensionless). Default 0.152.
    pub a3: f64,
    /// a4 (dimensionless). Default −0.505.
    pub a4: f64,
}

/// Bed pressure p(ε, σ) = (k1 ε + k2 ε²)(1 + kσ σ) (MODEL.md §7). Defaults are placeholders sized to a Bond-law energy.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = BedPressure)]
#[serde(default)]
pub struct PressureDto {
    /// k1 (Pa), ≥ 0. Default 0.
    pub k1: f64,
    /// k2 (Pa), ≥ 0. Default 2.5e8.
    pub k2: f64,
    /// kσ (dimensionless), ≥ 0. Default 0.
    pub k_sigma: f64,
}

impl PressureDto {
    /// The validated bed pressure law; field paths relative to this object.
    pub fn to_model(&self) -> Result<PressureLaw, ValidationError> {
        PressureLaw::new(self.k1, self.k2, self.k_sigma)
    }
}

impl Default for SelectionDto {
    fn default() -> Self {
        let Selection { alpha1, alpha2, k3 } = Selection::default();
        Self { alpha1, alpha2, k3 }
    }
}

impl Default for BreakageDto {
    fn default() -> Self {
        let Breakage { a1, a2, a3, a4 } = Breakage::default();
        Self { a1, a2, a3, a4 }
    }
}

impl Default for PressureDto {
    fn default() -> Self {
        let PressureLaw { k1, k2, k_sigma } = PressureLaw::default();
        Self { k1, k2, k_sigma }
    }
}

impl FeedDto {
    /// The size classes and the feed distribution; field paths relative to the feed.
    pub fn to_model(&self) -> Result<(SizeClasses, Distribution), ValidationError> {
        let sieves = match (&self.sieves, &self.series) {
            (Some(s), None) => s.clone(),
            (None, Some(series)) => sqrt2_series(series.largest, series.smallest).map_err(|e| e.at("series"))?,
            (Some(_), Some(_)) => {
                return Err(ValidationError::new("series", "give either `sieves` or `series`, not both"))
            }
            (None, None) => {
                return Err(ValidationError::new("", "give the sieve apertures: `sieves` or a √2 `series`"))
            }
        };
        // A generated series is valid by construction, so errors name `sieves` or `top_size`.
        let classes = SizeClasses::new(&sieves, self.top_size)?;
        let unit = match self.unit {
            FractionUnitDto::Fraction => FractionUnit::Fraction,
            FractionUnitDto::Percent => FractionUnit::Percent,
        };
        let given = [
            self.retained.is_some(),
            self.passing.is_some(),
            self.rosin_rammler.is_some(),
            self.gates_gaudin_schuhmann.is_some(),
        ];
        if given.iter().filter(|&&g| g).count() != 1 {
            return Err(ValidationError::new(
                "",
                "give exactly one of `retained`, `passing`, `rosin_rammler`, `gates_gaudin_schuhmann`",
            ));
        }
        let distribution = if let Some(r) = &self.retained {
            Distribution::from_retained(&classes, r, unit)?
        } else if let Some(p) = &self.passing {
            Distribution::from_passing(&classes, p, unit)?
        } else if let Some(rr) = &self.rosin_rammler {
            SizeLaw::rosin_rammler(rr.d63, rr.exponent).map_err(|e| e.at("rosin_rammler"))?.sample(&classes)?
        } else if let Some(g) = &self.gates_gaudin_schuhmann {
            SizeLaw::gates_gaudin_schuhmann(g.top_size, g.exponent)
                .map_err(|e| e.at("gates_gaudin_schuhmann"))?
                .sample(&classes)?
        } else {
            return Err(ValidationError::new("", "no feed distribution given"));
        };
        Ok((classes, distribution))
    }
}

impl SizeReductionRequest {
    /// Validate and convert to the model; field paths relative to this request.
    pub fn to_model(&self) -> Result<SizeReduction, ValidationError> {
        let (classes, feed) = self.feed.to_model().map_err(|e| e.at("feed"))?;
        let zones = zones_to_model(&self.zones)?;
        let (selection, breakage, pressure) = laws_to_model(&self.selection, self.breakage.as_ref(), &self.pressure)?;
        if let Some(t) = self.throughput {
            positive("throughput", t)?;
        }
        self.request_frequency()?;
        SizeReduction::new(classes, feed, zones, selection, breakage, pressure)
    }

    /// The cycle frequency the request gives (Hz), from `cycle_frequency` or `omega`.
    pub fn request_frequency(&self) -> Result<Option<f64>, ValidationError> {
        match (self.cycle_frequency, self.omega) {
            (Some(_), Some(_)) => {
                Err(ValidationError::new("omega", "give either `cycle_frequency` or `omega`, not both"))
            }
            (Some(f), None) => positive("cycle_frequency", f).map(Some),
            (None, Some(w)) => positive("omega", w).map(|w| Some(w / std::f64::consts::TAU)),
            (None, None) => Ok(None),
        }
    }
}

/// Zones by hand (1 to [`MAX_ZONES`]), field paths `zones[k].…`.
pub(super) fn zones_to_model(zones: &[ZoneDto]) -> Result<Vec<Zone>, ValidationError> {
    if zones.is_empty() || zones.len() > MAX_ZONES {
        return Err(ValidationError::new(
            "zones",
            format!("give between 1 and {MAX_ZONES} zones, got {}", zones.len()),
        ));
    }
    (zones.iter().enumerate())
        .map(|(k, z)| {
            Zone::new(z.compression_ratio, z.closed_gap, z.bed_height, z.area)
                .and_then(|zone| zone.with_strokes_and_share(z.strokes.unwrap_or(1.0), z.share.unwrap_or(1.0)))
                .map_err(|e| e.at(&format!("zones[{k}]")))
        })
        .collect()
}

/// The selection, breakage (the defaults when absent) and pressure laws.
pub(super) fn laws_to_model(
    s: &SelectionDto,
    breakage: Option<&BreakageDto>,
    pressure: &PressureDto,
) -> Result<(Selection, Breakage, PressureLaw), ValidationError> {
    let selection = Selection::new(s.alpha1, s.alpha2, s.k3).map_err(|e| e.at("selection"))?;
    let b = breakage.cloned().unwrap_or_default();
    let breakage = Breakage::new(b.a1, b.a2, b.a3, b.a4).map_err(|e| e.at("breakage"))?;
    let pressure = pressure.to_model().map_err(|e| e.at("pressure"))?;
    Ok((selection, breakage, pressure))
}
