//! The quadrature cells every layer above shares (MODEL.md §7): a zone's bands, one cell's
//! per-unit-pressure state, its closing strokes, and the unit wrench of a zone.

use crate::model::math::Vec3;

use super::gap::Chamber;
use super::pressure::PressureLaw;

/// A cell whose bed volume changes by less than this fraction over the cycle is not compressed
/// (round-off of a gap that does not move).
const MIN_COMPRESSION: f64 = 1e-12;

/// One closing stroke of a zone-sector bed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellStroke {
    /// Open bed volume the stroke presses against, the cell's largest volume over the period
    /// (m³): the pressure is `p(1 − V/open_volume)` (MODEL.md §7 "Strokes").
    pub open_volume: f64,
    /// Bed volume where the stroke starts, its local maximum (m³), ≤ `open_volume`.
    pub start_volume: f64,
    /// Bed volume at its closed position (m³).
    pub closed_volume: f64,
    /// What the stroke counts for (dimensionless, 0..=1): its amplitude over the range of V.
    pub weight: f64,
    /// Period-grid sample of the open position.
    pub open_index: usize,
    /// Period-grid sample of the closed position.
    pub closed_index: usize,
}

impl CellStroke {
    /// Volumetric compression at the end of the stroke, `1 − V_c/V_o` (dimensionless).
    pub fn epsilon(&self) -> f64 {
        Self::compression(self.closed_volume, self.open_volume)
    }

    /// Volumetric compression where the stroke starts, `1 − V_start/V_o` (dimensionless).
    pub fn start_epsilon(&self) -> f64 {
        Self::compression(self.start_volume, self.open_volume)
    }

    fn compression(volume: f64, open: f64) -> f64 {
        let e = 1.0 - volume / open;
        if e > MIN_COMPRESSION {
            e
        } else {
            0.0
        }
    }

    /// Work of the stroke on the bed, `V_o (w(ε) − w(ε_start))` at the spread `sigma` (J).
    pub fn energy(&self, law: &PressureLaw, sigma: f64) -> f64 {
        self.open_volume * (law.energy_density(self.epsilon(), sigma) - law.energy_density(self.start_epsilon(), sigma))
    }
}

/// The crushing wrench of one zone at one period-grid sample, at σ = 0 (N, N·m, base frame).
pub(crate) type UnitWrench = (Vec3, Vec3);

/// Per-unit-pressure load and bed-volume state of one cell at one sample (quadrature of §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CellState {
    /// Bed volume V (m³).
    pub volume: f64,
    /// dV/dt from the mantle surface velocity (m³/s); negative while the bed is compressed.
    pub volume_rate: f64,
    /// Force of a unit pressure on the mantle, `−∫ n̂ dA` (m², i.e. N/Pa).
    pub force: Vec3,
    /// Its moment about O1, `−∫ (x − p) × n̂ dA` (m³, N·m/Pa).
    pub moment: Vec3,
    /// Mantle liner area in the cell (m²).
    pub area: f64,
}

/// The heights (m) and concave radii (m) of a zone's quadrature bands (midpoint rule in z).
pub(crate) struct Bands {
    pub(crate) nodes: Vec<(f64, f64)>,
    /// Sector width × band height (rad·m).
    pub(crate) weight: f64,
}

impl Bands {
    pub(crate) fn new(chamber: &Chamber, bottom: f64, top: f64) -> Self {
        let dz = (top - bottom) / chamber.bands_per_zone as f64;
        let nodes = (0..chamber.bands_per_zone)
            .map(|j| {
                let z = bottom + (j as f64 + 0.5) * dz;
                (z, chamber.concave.radius_clamped(z).0)
            })
            .collect();
        Self { nodes, weight: chamber.sector_width() * dz }
    }
}
