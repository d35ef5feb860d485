//! Zone transfer over n crushing zones and their crushing energy (MODEL.md §6–7, seed eq. 47,
//! 53): `c_k = A_k c_{k−1}`, `A_k = B_k S_k + (I − S_k)`, product `P = A_n ⋯ A_1 F` (the seed's
//! eq. 47 writes a sum; the zones act in series, so it is a product), and
//! `E1_k = A_k b_k ∫_0^{ε_k} p(ε, σ_k) dε` with σ_k the spread of the zone's feed. The t10
//! breakage law takes the specific energy of one stroke, `Ecs = ∫_0^{ε_k} p dε / ρ_bulk` (the
//! stroke's E1_k over the mass `ρ_bulk A_k b_k` it compresses, MODEL.md §6).

use nalgebra::{DMatrix, DVector};

use super::breakage::{Breakage, BreakageShape};
use super::classes::{Distribution, SizeClasses};
use super::selection::Selection;
use crate::model::chamber::pressure::PressureLaw;
use crate::model::chamber::DEFAULT_BULK_DENSITY;
use crate::model::validation::{finite, positive, FieldPath, ValidationError};
/// J/kg per kWh/t: 1 kWh/t = 3.6e6 J / 1000 kg.
const J_PER_KG_PER_KWH_PER_T: f64 = 3600.0;

/// Most zones one analysis may chain. A real chamber has 5–20; 1000 bounds the work
/// (1000 × (N+1)² ≈ 4e7 multiply-adds at the sieve cap).
pub const MAX_ZONES: usize = 1000;

/// Most crushing events one pass applies over all zones: as the throw → 0⁺ the events grow like
/// 1/θ (MODEL.md §7); the engine scales them down to this with a warning (`events_capped`).
pub const MAX_EVENTS: f64 = 10_000.0;

/// The share of a zone's open bed the mantle presses when the zone is filled to `fill` (MODEL.md
/// §7 "Fill"): the share `fill` of the material there is held in a bed, and it fills `fill` of
/// the bed, so `fill²`. The zone's energy and the chamber's crushing load both scale by it.
pub fn pressed_bed_share(fill: f64) -> f64 {
    fill * fill
}

/// One crushing zone: a bed compressed `strokes` times per cycle, acting on the share `share` of
/// the stream, which meets it `events` times on its way through, the zone filled to `fill`
/// (1, 1, 1 and 1 by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zone {
    /// Compression ratio ε (dimensionless), `< 1`; ε ≤ 0 means not compressed.
    pub compression_ratio: f64,
    /// Closed gap g_c (m), the selection ramp's scale.
    pub closed_gap: f64,
    /// Bed height b_k = open gap (m).
    pub bed_height: f64,
    /// Liner area A_k of the zone (m²).
    pub area: f64,
    /// Compression strokes of the bed per cycle (dimensionless, > 0): E1_k counts each.
    pub strokes: f64,
    /// Share of the stream the zone compresses (dimensionless, 0..=1): its selection is scaled
    /// by it, `A_k = B_k (share S_k) + (I − share S_k)`.
    pub share: f64,
    /// Crushing events a particle meets in the zone per pass (dimensionless, ≥ 0): the transfer is
    /// applied `⌊events⌋` times and once more with its selection scaled by the fraction left
    /// (MODEL.md §7 "Flow, events and capacity"), so the product is continuous in it.
    pub events: f64,
    /// Share of the zone's open bed volume the material fills (dimensionless, 0..=1): each event
    /// breaks as a full bed the share `fill` of the material and the mantle presses `fill²` of the
    /// open bed (MODEL.md §7 "Fill").
    pub fill: f64,
}

impl Zone {
    /// `ε < 1`, `0 < g_c ≤ b`, `A > 0`. Field paths `compression_ratio`, `closed_gap`,
    /// `bed_height`, `area`.
    pub fn new(compression_ratio: f64, closed_gap: f64, bed_height: f64, area: f64) -> Result<Self, ValidationError> {
        finite("compression_ratio", compression_ratio)?;
        if compression_ratio >= 1.0 {
            return Err(ValidationError::new(
                "compression_ratio",
                format!(
                    "the compression ratio must be < 1 (1 squeezes the bed to zero height), got {compression_ratio}"
                ),
            ));
        }
        positive("closed_gap", closed_gap)?;
        positive("bed_height", bed_height)?;
        positive("area", area)?;
        if closed_gap > bed_height {
            return Err(ValidationError::new(
                "closed_gap",
                format!("the closed gap {closed_gap} m cannot exceed the open gap (bed_height) {bed_height} m"),
            ));
        }
        Ok(Self { compression_ratio, closed_gap, bed_height, area, strokes: 1.0, share: 1.0, events: 1.0, fill: 1.0 })
    }

    /// The zone compressed `strokes` times per cycle (> 0, field `strokes`) acting on the share
    /// `share` of the stream (0..=1, field `share`).
    pub fn with_strokes_and_share(mut self, strokes: f64, share: f64) -> Result<Self, ValidationError> {
        positive("strokes", strokes)?;
        finite("share", share)?;
        if !(0.0..=1.0).contains(&share) {
            return Err(ValidationError::new("share", format!("must be in [0, 1], got {share}")));
        }
        self.strokes = strokes;
        self.share = share;
        Ok(self)
    }

    /// The zone met `events` times per pass (≥ 0, field `events`), filled to `fill` (0..=1, field `fill`).
    pub fn with_events_and_fill(mut self, events: f64, fill: f64) -> Result<Self, ValidationError> {
        finite("events", events)?;
        if events < 0.0 {
            return Err(ValidationError::new("events", format!("must be ≥ 0, got {events}")));
        }
        finite("fill", fill)?;
        if !(0.0..=1.0).contains(&fill) {
            return Err(ValidationError::new("fill", format!("must be in [0, 1], got {fill}")));
        }
        self.events = events;
        self.fill = fill;
        Ok(self)
    }

    /// `E1_k = fill² · strokes · A_k b_k ∫_0^{ε_k} p dε` per cycle (J) at the feed spread `sigma`.
    pub fn energy(&self, law: &PressureLaw, sigma: f64) -> f64 {
        pressed_bed_share(self.fill)
            * self.strokes
            * law.zone_energy(self.area, self.bed_height, self.compression_ratio, sigma)
    }

    /// True when the zone compresses its bed (ε > 0).
    pub fn compresses(&self) -> bool {
        self.compression_ratio > 0.0
    }
}

/// The transfer of one zone: `S_k` (diagonal) and `B_k`, applied without forming `A_k`.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoneTransfer {
    /// Diagonal of S_k.
    pub selection: DVector<f64>,
    /// B_k; `None` for a zone that breaks nothing (ε ≤ 0 or no selection), where `A_k = I`.
    pub breakage: Option<DMatrix<f64>>,
}

impl ZoneTransfer {
    /// `c_out = B S c + (I − S) c` (MODEL.md §6).
    pub fn apply(&self, c: &DVector<f64>) -> DVector<f64> {
        self.apply_scaled(c, 1.0)
    }

    /// One event with the selection scaled by `scale` (0..=1): `B (xS) c + (I − xS) c`.
    fn apply_scaled(&self, c: &DVector<f64>, scale: f64) -> DVector<f64> {
        match &self.breakage {
            None => c.clone(),
            Some(b) => {
                let broken = self.selection.component_mul(c) * scale;
                b * &broken + (c - &broken)
            }
        }
    }

    /// `events` events (≥ 0): `⌊events⌋` whole ones, then one with the selection scaled by the
    /// fraction left, continuous in `events`; each checks cancellation (model/progress.rs).
    pub fn apply_events(&self, c: &DVector<f64>, events: f64) -> Result<DVector<f64>, ValidationError> {
        let whole = events.floor();
        let mut out = c.clone();
        if self.breakage.is_none() || events <= 0.0 {
            return Ok(out);
        }
        let work = 1 + (c.len() * c.len()) as u64 / 1024; // B c: n² flops (model/progress.rs)
        for _ in 0..whole as u64 {
            crate::model::progress::work(work)?;
            out = self.apply(&out);
        }
        let fraction = events - whole;
        if fraction > 0.0 {
            out = self.apply_scaled(&out, fraction);
        }
        Ok(out)
    }

    /// The matrix `A_k = B_k S_k + (I − S_k)` (for checks; [`ZoneTransfer::apply`] is cheaper).
    pub fn matrix(&self) -> DMatrix<f64> {
        let n = self.selection.len();
        match &self.breakage {
            None => DMatrix::identity(n, n),
            Some(b) => {
                let s = DMatrix::from_diagonal(&self.selection);
                b * &s + (DMatrix::identity(n, n) - s)
            }
        }
    }
}

/// A validated size-reduction problem.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeReduction {
    pub classes: SizeClasses,
    pub feed: Distribution,
    pub zones: Vec<Zone>,
    pub selection: Selection,
    pub breakage: Breakage,
    pub pressure: PressureLaw,
    /// Bulk density of the beds (kg/m³), > 0: the mass per stroke of the t10 law.
    pub bulk_density: f64,
    /// Seed breakage shape per zone (ε-only, checked up front), `None` where ε ≤ 0 or with the
    /// t10 law (whose shape depends on the feed spread, [`SizeReduction::transfer`]).
    shapes: Vec<Option<BreakageShape>>,
}

/// What one zone does.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoneOutcome {
    /// The zone's output distribution c_k.
    pub product: Distribution,
    /// Spread σ_k of the zone's feed c_{k−1} (seed eq. 50), used in its pressure.
    pub feed_spread: f64,
    /// Crushing energy per cycle E1_k (J).
    pub energy: f64,
}

/// The result of [`SizeReduction::run`].
#[derive(Debug, Clone, PartialEq)]
pub struct SizeReductionResult {
    pub zones: Vec<ZoneOutcome>,
    /// Output of the last zone (the feed when there are no zones).
    pub product: Distribution,
    /// Largest |Σ c_k − Σ F| over the zones (dimensionless): rounding only.
    pub mass_balance_error: f64,
    /// `E1 = Σ_k E1_k` (J per cycle).
    pub energy_per_cycle: f64,
}

impl SizeReduction {
    /// Validate the zones against the classes and the breakage law: at most [`MAX_ZONES`]
    /// zones, and in every compressing zone m > 0 and κ ∈ [0, 1] (field `zones[k].compression_ratio`).
    pub fn new(
        classes: SizeClasses,
        feed: Distribution,
        zones: Vec<Zone>,
        selection: Selection,
        breakage: Breakage,
        pressure: PressureLaw,
    ) -> Result<Self, ValidationError> {
        if zones.len() > MAX_ZONES {
            return Err(ValidationError::new("zones", format!("at most {MAX_ZONES} zones, got {}", zones.len())));
        }
        if feed.retained().len() != classes.len() {
            return Err(ValidationError::new("feed", "the feed distribution does not match the size classes"));
        }
        let shapes = zones
            .iter()
            .enumerate()
            .map(|(k, z)| match breakage.seed().filter(|_| z.compresses()) {
                Some(seed) => {
                    seed.shape(z.compression_ratio).map(Some).map_err(|e| e.at(FieldPath::name("zones").item(k)))
                }
                None => Ok(None),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { classes, feed, zones, selection, breakage, pressure, bulk_density: DEFAULT_BULK_DENSITY, shapes })
    }

    /// The problem with the beds' bulk density `rho` (kg/m³, > 0, field `bulk_density`).
    pub fn with_bulk_density(mut self, rho: f64) -> Result<Self, ValidationError> {
        self.bulk_density = positive("bulk_density", rho)?;
        Ok(self)
    }

    /// Specific compression energy of one stroke of zone k at feed spread `sigma` (kWh/t):
    /// `∫_0^{ε_k} p dε / ρ_bulk` (MODEL.md §6), the t10 law's Ecs.
    pub fn stroke_specific_energy(&self, k: usize, sigma: f64) -> Option<f64> {
        let zone = self.zones.get(k)?;
        Some(self.pressure.energy_density(zone.compression_ratio, sigma) / self.bulk_density / J_PER_KG_PER_KWH_PER_T)
    }

    /// The transfer of zone k (0-based) on a feed of spread `sigma` (seed eq. 50; the t10 law's
    /// energy depends on it); `None` when k is out of range.
    pub fn transfer(&self, k: usize, sigma: f64) -> Option<ZoneTransfer> {
        let zone = self.zones.get(k)?;
        let selection =
            self.selection.diagonal(&self.classes, zone.closed_gap, zone.compression_ratio) * (zone.share * zone.fill);
        let shape = match (self.breakage, self.shapes.get(k)?) {
            (Breakage::T10(_), _) if zone.compresses() => {
                let ecs = self.stroke_specific_energy(k, sigma)?;
                self.breakage.shape_at(zone.compression_ratio, ecs).ok()
            }
            (_, shape) => *shape,
        };
        // A zone that selects nothing is the identity (skip forming B_k).
        let breakage = shape.filter(|_| selection.iter().any(|&s| s > 0.0)).map(|s| s.matrix(&self.classes));
        Some(ZoneTransfer { selection, breakage })
    }

    /// Chain the zones: `c_k = A_k^{events_k} c_{k−1}` from `c_0 = F`, with each zone's energy
    /// `E1_k = A_k b_k ∫ p dε` at the spread of its feed (MODEL.md §7). An energy that is not
    /// a finite number (absurd areas or pressure coefficients) is an error naming the zone.
    pub fn run(&self) -> Result<SizeReductionResult, ValidationError> {
        let feed_total = self.feed.total();
        let mut current = self.feed.retained().clone();
        let mut outcomes = Vec::with_capacity(self.zones.len());
        let mut mass_balance_error: f64 = 0.0;
        let mut energy_per_cycle: f64 = 0.0;
        for (k, zone) in self.zones.iter().enumerate() {
            crate::model::progress::work(1 + (current.len() * current.len()) as u64 / 1024)?; // A_k c: n² flops (model/progress.rs)
            let feed_spread = Distribution::from_vector(current.clone()).spread(&self.classes);
            let energy = zone.energy(&self.pressure, feed_spread);
            if !energy.is_finite() {
                return Err(ValidationError::new(
                    format!("zones[{k}]"),
                    "the zone's crushing energy is not a finite number: area, bed_height or the pressure coefficients are out of range",
                ));
            }
            let next = match self.transfer(k, feed_spread) {
                Some(t) => t.apply_events(&current, zone.events)?,
                None => current.clone(),
            };
            mass_balance_error = mass_balance_error.max((next.sum() - feed_total).abs());
            energy_per_cycle += energy;
            current = next;
            outcomes.push(ZoneOutcome { product: Distribution::from_vector(current.clone()), feed_spread, energy });
        }
        if !energy_per_cycle.is_finite() {
            return Err(ValidationError::new("zones", "the total crushing energy is not a finite number"));
        }
        Ok(SizeReductionResult {
            zones: outcomes,
            product: Distribution::from_vector(current),
            mass_balance_error,
            energy_per_cycle,
        })
    }
}
