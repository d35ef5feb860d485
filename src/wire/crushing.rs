//! `POST /v1/cycle`: the optional `crushing` section of the cycle request (size reduction, and
//! the crushing chamber of MODEL.md §7). The answer is `engine::CycleReport`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::size_reduction::{laws_to_model, zones_to_model};
use super::size_reduction::{BreakageDto, FeedDto, PressureDto, SelectionDto, ZoneDto};
use crate::engine::{ChamberInput, CrushingInput, CrushingZones};
use crate::model::chamber::gap::{DEFAULT_BANDS_PER_ZONE, DEFAULT_SECTORS};
use crate::model::chamber::heights::DEFAULT_PROFILE_LEVELS;
use crate::model::chamber::{Chamber, LinerProfile, DEFAULT_BULK_DENSITY, STANDARD_GRAVITY};
use crate::model::validation::{positive, ValidationError};

/// Crushing in the cycle: the fields of a `SizeReductionRequest` (its cycle frequency is the
/// trajectory's ω/2π) with the zones given by hand (`zones`) or derived from the liner
/// geometry and the mantle motion (`chamber`) — exactly one of the two. The trajectory must be
/// periodic (harmonic with ω > 0, gyration, periodic table): E1 is per cycle.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Crushing)]
pub struct CrushingDto {
    pub feed: FeedDto,
    /// Crushing zones by hand, feed end first, 1 to 1000. Give `zones` or `chamber`, not both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zones: Option<Vec<ZoneDto>>,
    #[serde(default)]
    pub selection: SelectionDto,
    /// Breakage law: seed eq. 49 (`a1`…`a4`) or the JK `t10` law, exactly one; absent: seed eq. 49 with the defaults, fitted for ε in [0.1, 0.3] (warning `outside_calibrated_range` beyond).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakage: Option<BreakageDto>,
    #[serde(default)]
    pub pressure: PressureDto,
    /// Bulk density of the compressed beds (kg/m³), > 0: the mass a stroke compresses, which gives the t10 law its specific energy; default the chamber's `bulk_density`, else 1600.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_density: Option<f64>,
    /// Mass throughput (kg/s), > 0; gives the specific crushing energy (kWh/t).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throughput: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chamber: Option<ChamberDto>,
}

/// The crushing chamber (MODEL.md §7): two axisymmetric liners. The zones follow from the
/// mantle motion over one period (free-fall stacking from the feed level), the bed pressure
/// loads the mantle (the crushing wrench) and its work per cycle is E1.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Chamber)]
pub struct ChamberDto {
    /// Concave liner in the base frame: [z, r] points (m, m), z strictly increasing, r > 0, 2 to 1024 points.
    pub concave: Vec<[f64; 2]>,
    /// Mantle liner in the mantle frame (origin O1): [ζ, r] points (m, m), ζ strictly increasing, r > 0, 2 to 1024 points.
    pub mantle: Vec<[f64; 2]>,
    /// Height of the feed (top of the first zone) in the base frame (m); inside the liners.
    pub feed_level: f64,
    /// Equal azimuth sectors (1 to 720, default 36 = 10° each), each evaluated at its middle.
    #[serde(default = "default_sectors")]
    pub sectors: usize,
    /// Height bands per zone of the load quadrature (midpoint rule), 1 to 64, default 8.
    #[serde(default = "default_bands")]
    pub bands_per_zone: usize,
    /// Bulk density of the material in the chamber (kg/m³), > 0, default 1600; used by the capacity estimate.
    #[serde(default = "default_bulk_density")]
    pub bulk_density: f64,
    /// Fall acceleration of the free-fall zone stacking (m/s²), > 0, default 9.80665 (independent of the request's `gravity` vector).
    #[serde(default = "default_fall")]
    pub gravity: f64,
    /// Heights of the reported gap profile, from the discharge to the feed level (2 to 501, default 21).
    #[serde(default = "default_levels")]
    pub profile_levels: usize,
}

fn default_sectors() -> usize {
    DEFAULT_SECTORS
}
fn default_bands() -> usize {
    DEFAULT_BANDS_PER_ZONE
}
fn default_bulk_density() -> f64 {
    DEFAULT_BULK_DENSITY
}
fn default_fall() -> f64 {
    STANDARD_GRAVITY
}
fn default_levels() -> usize {
    DEFAULT_PROFILE_LEVELS
}

impl ChamberDto {
    /// Field paths relative to the chamber (`concave[1].z`, `feed_level`, `sectors`, …).
    pub fn to_model(&self) -> Result<Chamber, ValidationError> {
        let points = |p: &[[f64; 2]]| p.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>();
        let concave = LinerProfile::new(&points(&self.concave)).map_err(|e| e.at("concave"))?;
        let mantle = LinerProfile::new(&points(&self.mantle)).map_err(|e| e.at("mantle"))?;
        crate::model::validation::positive("bulk_density", self.bulk_density)?;
        Chamber {
            concave,
            mantle,
            feed_level: self.feed_level,
            sectors: self.sectors,
            bands_per_zone: self.bands_per_zone,
        }
        .validated()
    }

    /// The chamber with the settings of its zone stacking and capacity; field paths as [`Self::to_model`].
    pub fn to_input(&self) -> Result<ChamberInput, ValidationError> {
        Ok(ChamberInput {
            chamber: self.to_model()?,
            gravity: self.gravity,
            profile_levels: self.profile_levels,
            bulk_density: self.bulk_density,
        })
    }
}

impl CrushingDto {
    /// Validate and convert to the engine's crushing input; field paths relative to this
    /// section (the cycle prefixes them with `crushing`).
    pub fn to_model(&self) -> Result<CrushingInput, ValidationError> {
        let zones = match (&self.zones, &self.chamber) {
            (Some(_), Some(_)) => {
                return Err(ValidationError::new(
                    "",
                    "give the zones by hand (`zones`) or a crushing chamber (`chamber`), not both",
                ))
            }
            (None, None) => {
                return Err(ValidationError::new("zones", "give the zones (`zones`) or a crushing chamber (`chamber`)"))
            }
            (Some(zones), None) => CrushingZones::ByHand(zones_to_model(zones)?),
            (None, Some(chamber)) => CrushingZones::Chamber(chamber.to_input().map_err(|e| e.at("chamber"))?),
        };
        let (classes, feed) = self.feed.to_model().map_err(|e| e.at("feed"))?;
        let (selection, breakage, pressure) = laws_to_model(&self.selection, self.breakage.as_ref(), &self.pressure)?;
        if let Some(t) = self.throughput {
            positive("throughput", t)?;
        }
        let bulk_density = match (self.bulk_density, &self.chamber) {
            (Some(rho), _) => positive("bulk_density", rho)?,
            (None, Some(chamber)) => chamber.bulk_density,
            (None, None) => DEFAULT_BULK_DENSITY,
        };
        Ok(CrushingInput {
            classes,
            feed,
            zones,
            selection,
            breakage,
            default_breakage: self.breakage.is_none(),
            pressure,
            bulk_density,
            throughput: self.throughput,
        })
    }
}
