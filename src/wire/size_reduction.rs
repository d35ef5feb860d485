//! `POST /v1/size-reduction`: feed size distribution, crushing zones and the parameters of the
//! selection, breakage and pressure laws (MODEL.md §6–7). The request is reused as is as the
//! optional `crushing` section of the cycle request.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::chamber::pressure::PressureLaw;
use crate::model::chamber::DEFAULT_BULK_DENSITY;
use crate::model::comminution::selection::Compression;
use crate::model::comminution::{
    sqrt2_series, Breakage, Distribution, FractionUnit, SeedLaw, Selection, SizeClasses, SizeLaw, SizeReduction, Zone,
    MAX_ZONES,
};
use crate::model::validation::{positive, FieldPath, ValidationError};

/// A size-reduction analysis: the feed passes the zones in order (feed end first).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SizeReductionRequest {
    pub feed: FeedDto,
    /// Crushing zones from the feed end to the discharge, 1 to 1000.
    pub zones: Vec<ZoneDto>,
    #[serde(default)]
    pub selection: SelectionDto,
    /// Breakage law: seed eq. 49 (`a1`…`a4`) or the JK `t10` law, exactly one; absent: seed eq. 49 with the defaults, fitted for ε in [0.1, 0.3] (warning `outside_calibrated_range` beyond).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakage: Option<BreakageDto>,
    #[serde(default)]
    pub pressure: PressureDto,
    /// Bulk density of the compressed beds (kg/m³), > 0, default 1600: the mass a stroke compresses (area · bed_height · bulk_density), which gives the t10 law its specific energy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_density: Option<f64>,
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

/// Selection function `S = S_size(d; g_c) · φ(ε)` (MODEL.md §6, seed eq. 48): the King/Whiten
/// size ramp on the closed gap (defaults: King 2001) times the compression factor
/// `φ(ε) = 1 − exp(−(ε/ε_c)^n)` (a placeholder form and constants, MODEL.md §6).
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
    pub compression: CompressionDto,
    /// Compression scale ε_c of φ (dimensionless), in [1e-4, 1], default 0.1: φ(ε_c) = 1 − 1/e.
    pub compression_scale: f64,
    /// Compression exponent n of φ (dimensionless), in [0.5, 10], default 1.5.
    pub compression_exponent: f64,
}

/// How selection depends on the compression ratio ε: `exponential` (default) multiplies the size
/// ramp by φ(ε) = 1 − exp(−(ε/ε_c)^n); `none` is the seed's size-only selection (any ε > 0 breaks
/// fully; warning `selection_ignores_compression`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = SelectionCompression)]
pub enum CompressionDto {
    /// φ(ε) = 1 − exp(−(ε/ε_c)^n).
    #[default]
    Exponential,
    /// φ = 1 for ε > 0 (the seed's selection, eq. 48 without ε).
    None,
}

/// Breakage law, exactly one of: seed eq. 49 with `a1`…`a4` (m = a1 + a2 ε, κ = a3 + a4 ε; a
/// missing a_i takes its default) or the JK law `t10` (MODEL.md §6). The a_i defaults are a t10
/// fit valid for ε ≈ 0.1–0.3 (placeholders to calibrate); with them ε above ≈ 0.30 gives κ < 0.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = BreakageFunction)]
pub struct BreakageDto {
    /// a1 (dimensionless). Default 5.74.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a1: Option<f64>,
    /// a2 (dimensionless). Default −14.35.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a2: Option<f64>,
    /// a3 (dimensionless). Default 0.152.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a3: Option<f64>,
    /// a4 (dimensionless). Default −0.505.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a4: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t10: Option<T10Dto>,
}

/// JK breakage index law `t10 = A (1 − exp(−b Ecs))`, Ecs the specific compression energy of one
/// stroke (kWh/t); the fragments follow the t-family (MODEL.md §6). A and b are a drop-weight test's.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = T10Breakage)]
pub struct T10Dto {
    /// A as a fraction (dimensionless), 0 < A ≤ 1 (JK tables give it in %: divide by 100).
    pub a: f64,
    /// b (t/kWh), > 0.
    pub b: f64,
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
        let s = Selection::default();
        Self {
            alpha1: s.alpha1,
            alpha2: s.alpha2,
            k3: s.k3,
            compression: CompressionDto::default(),
            compression_scale: s.compression_scale,
            compression_exponent: s.compression_exponent,
        }
    }
}

impl SelectionDto {
    /// The validated selection function; field paths relative to this object.
    pub fn to_model(&self) -> Result<Selection, ValidationError> {
        let compression = match self.compression {
            CompressionDto::Exponential => Compression::Exponential,
            CompressionDto::None => Compression::None,
        };
        Selection::new(self.alpha1, self.alpha2, self.k3)?.with_compression(
            compression,
            self.compression_scale,
            self.compression_exponent,
        )
    }
}

impl Default for BreakageDto {
    /// Seed eq. 49 with the default a1..a4 (the calibration's start values when absent).
    fn default() -> Self {
        let b = SeedLaw::default();
        Self { a1: Some(b.a1), a2: Some(b.a2), a3: Some(b.a3), a4: Some(b.a4), t10: None }
    }
}

impl BreakageDto {
    /// The validated breakage law; field paths relative to this object (an empty object or one
    /// with both laws names the object itself, `""`).
    pub fn to_model(&self) -> Result<Breakage, ValidationError> {
        let seed = [self.a1, self.a2, self.a3, self.a4];
        let given = seed.iter().any(Option::is_some);
        match (&self.t10, given) {
            (Some(_), true) => {
                Err(ValidationError::new("", "give either the seed law's `a1`…`a4` or the `t10` law, not both"))
            }
            (None, false) => Err(ValidationError::new(
                "",
                "give the seed law's `a1`…`a4` or the `t10` law (`{\"t10\": {\"a\": …, \"b\": …}}`)",
            )),
            (Some(t), false) => Breakage::t10(t.a, t.b),
            (None, true) => {
                let d = SeedLaw::default();
                Breakage::new(
                    self.a1.unwrap_or(d.a1),
                    self.a2.unwrap_or(d.a2),
                    self.a3.unwrap_or(d.a3),
                    self.a4.unwrap_or(d.a4),
                )
            }
        }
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
        SizeReduction::new(classes, feed, zones, selection, breakage, pressure)?
            .with_bulk_density(self.bulk_density.unwrap_or(DEFAULT_BULK_DENSITY))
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
                .map_err(|e| e.at(FieldPath::name("zones").item(k)))
        })
        .collect()
}

/// The selection, breakage (the defaults when absent) and pressure laws.
pub(super) fn laws_to_model(
    s: &SelectionDto,
    breakage: Option<&BreakageDto>,
    pressure: &PressureDto,
) -> Result<(Selection, Breakage, PressureLaw), ValidationError> {
    let selection = s.to_model().map_err(|e| e.at("selection"))?;
    let breakage = breakage.cloned().unwrap_or_default().to_model().map_err(|e| e.at("breakage"))?;
    let pressure = pressure.to_model().map_err(|e| e.at("pressure"))?;
    Ok((selection, breakage, pressure))
}
