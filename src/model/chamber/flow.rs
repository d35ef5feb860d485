//! Capacity from a flow model over the zones, with a choke (MODEL.md §7 "Flow and capacity";
//! after Evertsson 2000, *Cone crusher performance*, PhD thesis, Chalmers: its flow model).
//!
//! Per stroke, every zone k passes the material that advances through its compression level
//! while the gap opens: its open cross-section times the advance,
//! `V_k = A_k · s_k`, `A_k = V_o,k / (top_k − bottom_k)` (the zone's mean open cross-section
//! between the liners, all sectors), and
//! `s_k = min(½ g t_open,k², Δn_k / sin α_k)`: the free fall while the gap opens, or, when the
//! mantle withdraws more slowly than the bed falls, as far as the withdrawing mantle lets the
//! bed resting on it descend: a surface moved back by `Δn` along its normal (the zone's normal
//! stroke `open_gap − closed_gap`) lets a point on it drop `Δn / sin α`, α the mantle's angle
//! from the vertical at the compression height (Evertsson's free-fall and mantle-restricted
//! states). Its capacity is `Q_k = ρ_k V_k strokes_k / T` (kg/s).
//!
//! **Bulk density along the chamber.** The feed enters zone 1 at the request's `bulk_density`
//! ρ_0 (loose). A zone's stroke compresses its bed by `V_c/V_o` and the crushed bed does not
//! spring back (the load of load.rs makes the same assumption), so the bed entering zone k ≥ 2
//! is the one zone k − 1 compressed: `ρ_k = ρ_0 · V_o,k−1 / V_c,k−1`. The fall between strokes and
//! the breakage re-loosen it, so compressions do not compound (a product over the zones would
//! pass the rock's solid density within a few zones). This is the flow model's assumption,
//! stated in docs/MODEL.md §7; the absolute level ρ_0 is a calibration constant
//! (docs/VALIDATION.md fits it).
//!
//! **Choke.** A choke-fed chamber passes what its narrowest zone passes: `Q = min_k Q_k` at the
//! choke zone. Above it the zones are full; at and below it each zone k carries the same mass
//! flow, filled to `Q / Q_k ≤ 1` (mass conservation from zone to zone).
//!
//! **Trends** (tests/physics/chamber.rs): in the mantle-restricted state `Q ∝ Δn · strokes/T`, so
//! proportional to the throw and rising with the speed; in the free-fall state `s ∝ 1/ω²` and
//! `Q ∝ 1/ω`, falling with speed: a maximum between the two (Evertsson's), and a larger CSS
//! widens every cross-section.

use crate::model::validation::{positive, ValidationError};

use super::gap::{Chamber, CycleMotion};
use super::zones::ChamberCycle;

/// One zone's flow (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneFlow {
    /// Bulk density of the bed the zone passes, ρ_k (kg/m³).
    pub bulk_density: f64,
    /// Mean open cross-section between the liners, all sectors, `A_k` (m²).
    pub cross_section: f64,
    /// Free fall while the gap opens, `½ g t_open²` (m).
    pub free_fall: f64,
    /// Descent the withdrawing mantle allows, `Δn / sin α` (m); infinite for a vertical or still mantle.
    pub mantle_limit: f64,
    /// Advance per stroke, the smaller of the two (m).
    pub advance: f64,
    /// Mass the zone can pass (kg/s).
    pub capacity: f64,
    /// Share of that capacity used at the chamber's flow, `Q / Q_k` (dimensionless, 0..=1).
    pub fill: f64,
}

/// The chamber's capacity: the flow of its choke zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Flow {
    /// Per zone, feed end first.
    pub zones: Vec<ZoneFlow>,
    /// Index of the choke zone (0-based), the first with the smallest capacity.
    pub choke: usize,
    /// Mass throughput `min_k Q_k` (kg/s).
    pub mass_flow: f64,
    /// Feed bulk volume passed per declared period at ρ_0, `Q T / ρ_0` (m³).
    pub volume_per_cycle: f64,
    /// Crushing energy per kilogram passed, `E1 / (Q T)` (J/kg).
    pub specific_energy: f64,
}

impl Flow {
    /// Field path: `bulk_density` (kg/m³, > 0), the feed's loose bulk density ρ_0. `motion` is the
    /// period `cycle` was built on, `period` its length (s); the specific energy follows from
    /// [`Self::with_energy`].
    pub fn new(
        chamber: &Chamber,
        motion: &CycleMotion,
        cycle: &ChamberCycle,
        period: f64,
        bulk_density: f64,
    ) -> Result<Self, ValidationError> {
        positive("bulk_density", bulk_density)?;
        positive("period", period)?;
        // The mantle frame's origin height, period mean: ζ = z − z_O1 on the mantle profile.
        let samples = &motion.samples()[..motion.period_len()];
        let origin = samples.iter().map(|m| m.position.z).sum::<f64>() / samples.len().max(1) as f64;
        let mut zones = Vec::with_capacity(cycle.zones.len());
        let mut density = bulk_density;
        for zone in &cycle.zones {
            let height = zone.top - zone.bottom;
            let cross_section = if height > 0.0 { zone.open_volume / height } else { 0.0 };
            let moves = zone.strokes > 0.0;
            // A still zone lets the bed fall for the whole period, once.
            let (strokes, fall_time) = if moves { (zone.strokes, zone.fall_time) } else { (1.0, period) };
            let free_fall = 0.5 * cycle.gravity * fall_time * fall_time;
            let (_, slope) = chamber.mantle.radius_clamped(zone.bottom - origin);
            let sin_alpha = slope.abs() / (1.0 + slope * slope).sqrt();
            let stroke = (zone.open_gap - zone.closed_gap).max(0.0);
            let mantle_limit = if moves && sin_alpha > 0.0 { stroke / sin_alpha } else { f64::INFINITY };
            let advance = free_fall.min(mantle_limit);
            let capacity = density * cross_section * advance * strokes / period;
            zones.push(ZoneFlow {
                bulk_density: density,
                cross_section,
                free_fall,
                mantle_limit,
                advance,
                capacity,
                fill: 1.0,
            });
            // The next zone receives this zone's compressed bed (module docs).
            density = if zone.closed_volume > 0.0 && zone.open_volume > zone.closed_volume {
                bulk_density * zone.open_volume / zone.closed_volume
            } else {
                bulk_density
            };
        }
        let choke = (0..zones.len()).fold(0, |best, k| if zones[k].capacity < zones[best].capacity { k } else { best });
        let mass_flow = zones.get(choke).map_or(0.0, |z| z.capacity);
        for z in &mut zones {
            z.fill = if z.capacity > 0.0 { mass_flow / z.capacity } else { 1.0 };
        }
        Ok(Self { zones, choke, mass_flow, volume_per_cycle: mass_flow * period / bulk_density, specific_energy: 0.0 })
    }

    /// The same flow with the crushing energy E1 (J) per period `period` (s) known.
    pub fn with_energy(mut self, energy: f64, period: f64) -> Self {
        let mass = self.mass_flow * period;
        self.specific_energy = if mass > 0.0 { energy / mass } else { 0.0 };
        self
    }

    /// Specific energy in kWh/t (1 kWh/t = 3600 J/kg).
    pub fn specific_energy_kwh_per_t(&self) -> f64 {
        self.specific_energy / 3600.0
    }
}
