//! Crushing zones from the chamber geometry and the mantle motion (MODEL.md §7 "zones from
//! geometry", feeding §6).
//!
//! **Stacking (free-fall rule).** Zone 1 starts at the feed level `h_0`. Material at `h_{k−1}`
//! falls freely while the gap there opens, for the opening time `t_open` (closed → open
//! position, the sector mean, resolved to one sample step), and is caught by the next closing stroke `½ g t_open²` lower:
//! `h_k = h_{k−1} − ½ g t_open(h_{k−1})²`. Zone k spans `[h_k, h_{k−1}]` and is compressed at
//! its lower edge `h_k`; the last zone is cut at the discharge level. So the number of zones
//! follows from ω and the chamber: slower gyration, longer falls, fewer zones. When the first
//! fall already passes the discharge the whole chamber is one zone and a warning says so (the
//! seed's ω = 1.483 rad/s falls ≈ 22 m per opening).
//!
//! **Cells.** Each zone is split into the chamber's azimuth sectors; a zone-sector *cell* holds a
//! bed whose volume `V(t)` is the volume between the liners inside the cell (vertical sector
//! walls, the zone's horizontal planes), by the midpoint rule over `bands_per_zone` heights and
//! the sector's mid-azimuth: `V = Σ_nodes ½ (r_c² − ρ_m²) Δθ Δz`. The cell's bed is compressed by
//! `ε(t) = 1 − V(t)/V_o`, `V_o = max_t V` (the open bed), up to `ε_cell = 1 − V_c/V_o`: the
//! volumetric compression, which equals `(g_o − g_c)/g_o` for a gap uniform over the cell.
//!
//! **Zone quantities for §6.** `epsilon` = `1 − ΣV_c/ΣV_o` over the zone's cells; `closed_gap`
//! and `open_gap` = sector means of the horizontal gaps at the compression height; `area` = the
//! mantle liner area inside the zone (cycle mean); `bed_height` = `V_o/area`, the mean bed
//! thickness at the open position (normal to the liner), so that `A_k b_k` is the open bed volume
//! and `E1_k = A_k b_k ∫p dε` (seed eq. 53) is exactly the work the mantle does on it.

use crate::model::math::Vec3;
use crate::model::validation::{positive, ValidationError};

use super::gap::{Chamber, ChamberRange, CycleMotion, GapProfile, HeightGaps, MantleSample};

/// Most zones a chamber may stack; reaching it means the fall per opening is tiny compared
/// with the chamber (a gyration far faster than any crusher runs).
pub const MAX_ZONES: usize = 200;
/// Upper bound on `samples × sectors × zones × bands` node evaluations of one analysis pass.
pub const MAX_NODE_EVALUATIONS: usize = 50_000_000;
/// Standard gravity (m/s²), the default fall acceleration.
pub const STANDARD_GRAVITY: f64 = 9.80665;
/// A cell whose bed volume changes by less than this fraction over the cycle is not compressed
/// (round-off of a gap that does not move).
const MIN_COMPRESSION: f64 = 1e-12;

/// One zone-sector bed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneCell {
    /// Bed volume at the open position, `V_o = max_t V` (m³).
    pub open_volume: f64,
    /// Bed volume at the closed position, `V_c = min_t V` (m³).
    pub closed_volume: f64,
    /// Mantle liner area in the cell, cycle mean (m²).
    pub area: f64,
}

impl ZoneCell {
    /// Volumetric compression `1 − V_c/V_o` (dimensionless).
    pub fn epsilon(&self) -> f64 {
        let e = 1.0 - self.closed_volume / self.open_volume;
        if e > MIN_COMPRESSION {
            e
        } else {
            0.0
        }
    }

    /// Mean bed thickness at the open position, `V_o / A` (m).
    pub fn bed_height(&self) -> f64 {
        self.open_volume / self.area
    }
}

/// A crushing zone (MODEL.md §6–7).
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Upper edge (m): the feed level or the previous zone's compression height.
    pub top: f64,
    /// Lower edge (m): the compression height, or the discharge level for the last zone.
    pub bottom: f64,
    /// Opening time at the upper edge, the free fall that set the zone's height (s).
    pub fall_time: f64,
    /// Sector-mean horizontal open gap at the compression height (m).
    pub open_gap: f64,
    /// Sector-mean horizontal closed gap at the compression height (m); §6's `g_c`.
    pub closed_gap: f64,
    /// Bed compression ratio `1 − ΣV_c/ΣV_o` (dimensionless); §6–7's `ε_k`.
    pub epsilon: f64,
    /// Mantle liner area in the zone, `A_k` (m²).
    pub area: f64,
    /// Bed height `b_k = ΣV_o / A_k` (m).
    pub bed_height: f64,
    /// The zone's beds, one per azimuth sector.
    pub cells: Vec<ZoneCell>,
}

/// Something the caller should know about the chamber result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ChamberWarning {
    /// The first free fall from the feed level (`fall`, m) passes the discharge: the material
    /// falls through the chamber in one opening and the whole chamber is a single zone.
    FallsThrough { fall: f64, chamber_height: f64 },
}

/// The chamber over one cycle: height range, gap profile, zones, warnings.
#[derive(Debug, Clone, PartialEq)]
pub struct ChamberCycle {
    pub range: ChamberRange,
    pub profile: GapProfile,
    pub zones: Vec<Zone>,
    /// Fall acceleration used for the stacking (m/s²).
    pub gravity: f64,
    pub warnings: Vec<ChamberWarning>,
}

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

impl Chamber {
    /// Quadrature over cell (zone `[bottom, top]`, sector `s`) at one sample. On the mantle
    /// surface written as `ρ_m(z, θ)`, `n̂ dA = ρ n̂/(n̂·e_r) dθ dz` and the normal velocity gives
    /// `n̂·v dA = ρ ∂ρ_m/∂t dθ dz = −dV` per node, so load and bed volume share their nodes.
    pub(crate) fn cell_state(
        &self,
        m: &MantleSample,
        bottom: f64,
        top: f64,
        s: usize,
    ) -> Result<CellState, super::gap::GapFailureAt> {
        let theta = self.sector_angle(s);
        let cs = (theta.cos(), theta.sin());
        let dz = (top - bottom) / self.bands_per_zone as f64;
        let w = self.sector_width() * dz;
        let mut st =
            CellState { volume: 0.0, volume_rate: 0.0, force: Vec3::zeros(), moment: Vec3::zeros(), area: 0.0 };
        for j in 0..self.bands_per_zone {
            let z = bottom + (j as f64 + 0.5) * dz;
            let pt = self.mantle_point(m, z, cs).map_err(|f| super::gap::GapFailureAt { failure: f, z, theta })?;
            let x = Vec3::new(pt.rho * cs.0, pt.rho * cs.1, z);
            let da = pt.rho / pt.radial_normal * w;
            let f = -pt.normal * da;
            st.volume += 0.5 * (pt.concave_radius.powi(2) - pt.rho.powi(2)) * w;
            st.volume_rate -= pt.normal.dot(&m.point_velocity(&x)) * da;
            st.force += f;
            st.moment += (x - m.position).cross(&f);
            st.area += da;
        }
        Ok(st)
    }

    /// Guard on the work of one pass over the cells.
    pub(crate) fn check_work(&self, samples: usize, zones: usize) -> Result<(), ValidationError> {
        let work = (samples as f64) * (self.sectors as f64) * (zones as f64) * (self.bands_per_zone as f64);
        if work > MAX_NODE_EVALUATIONS as f64 {
            return Err(ValidationError::new(
                "sectors",
                format!(
                    "{samples} samples × {} sectors × {zones} zones × {} bands = {work:e} surface evaluations; \
                     at most {MAX_NODE_EVALUATIONS} are allowed: use fewer sectors, bands or samples",
                    self.sectors, self.bands_per_zone
                ),
            ));
        }
        Ok(())
    }
}

/// One zone's edges from the stacking, with the gaps at its compression height.
struct ZoneEdge {
    bottom: f64,
    top: f64,
    fall_time: f64,
    bottom_gaps: HeightGaps,
}

/// Zone edges by the free-fall rule, from the feed level down.
fn stack(
    chamber: &Chamber,
    motion: &CycleMotion,
    range: &ChamberRange,
    gravity: f64,
) -> Result<(Vec<ZoneEdge>, Option<ChamberWarning>), ValidationError> {
    let mut edges = Vec::new();
    let mut top = chamber.feed_level;
    for k in 0..MAX_ZONES {
        let gaps = HeightGaps::at(chamber, motion, top)?;
        let fall_time = gaps.mean_opening_time();
        // MODEL.md §7: the next compression starts ½ g t_open² lower. A gap that does not move
        // lets the material fall straight through.
        let fall = if gaps.moves() { 0.5 * gravity * fall_time * fall_time } else { f64::INFINITY };
        let bottom = (top - fall).max(range.discharge);
        edges.push(ZoneEdge { bottom, top, fall_time, bottom_gaps: HeightGaps::at(chamber, motion, bottom)? });
        if bottom <= range.discharge {
            let warning = (k == 0)
                .then_some(ChamberWarning::FallsThrough { fall, chamber_height: chamber.feed_level - range.discharge });
            return Ok((edges, warning));
        }
        top = bottom;
    }
    Err(ValidationError::new(
        "period",
        format!(
            "the free fall per opening stacks more than {MAX_ZONES} zones between the feed level and the \
             discharge: the gyration is far faster than the chamber can be modelled with"
        ),
    ))
}

impl ChamberCycle {
    /// Zones, gap profile and warnings of `chamber` under `motion`. `gravity` is the fall
    /// acceleration (m/s², field `gravity`), `profile_levels` the heights of the gap profile.
    /// A chamber in which no zone is compressed is an error (field `poses`).
    pub fn new(
        chamber: &Chamber,
        motion: &CycleMotion,
        gravity: f64,
        profile_levels: usize,
    ) -> Result<Self, ValidationError> {
        positive("gravity", gravity)?;
        let range = ChamberRange::new(chamber, motion)?;
        let profile = GapProfile::new(chamber, motion, &range, profile_levels)?;
        let (edges, warning) = stack(chamber, motion, &range, gravity)?;
        chamber.check_work(motion.len(), edges.len())?;
        let mut zones = Vec::with_capacity(edges.len());
        for ZoneEdge { bottom, top, fall_time, bottom_gaps: gaps } in &edges {
            let (bottom, top, fall_time) = (*bottom, *top, *fall_time);
            let mut cells = Vec::with_capacity(chamber.sectors);
            for s in 0..chamber.sectors {
                let (mut v_max, mut v_min, mut area) = (f64::NEG_INFINITY, f64::INFINITY, 0.0);
                for i in 0..motion.len() {
                    crate::model::progress::work(1)?; // one cell at one sample per unit (model/progress.rs)
                    let st = chamber
                        .cell_state(&motion.sample(i), bottom, top, s)
                        .map_err(|f| f.failure.at(motion.time(i), f.z, f.theta))?;
                    v_max = v_max.max(st.volume);
                    v_min = v_min.min(st.volume);
                    area += st.area;
                }
                cells.push(ZoneCell { open_volume: v_max, closed_volume: v_min, area: area / motion.len() as f64 });
            }
            let v_open: f64 = cells.iter().map(|c| c.open_volume).sum();
            let v_closed: f64 = cells.iter().map(|c| c.closed_volume).sum();
            let area: f64 = cells.iter().map(|c| c.area).sum();
            let eps = 1.0 - v_closed / v_open;
            zones.push(Zone {
                top,
                bottom,
                fall_time,
                open_gap: gaps.mean_open(),
                closed_gap: gaps.mean_closed(),
                epsilon: if eps > MIN_COMPRESSION { eps } else { 0.0 },
                area,
                bed_height: v_open / area,
                cells,
            });
        }
        if zones.iter().all(|z| z.epsilon <= 0.0) {
            return Err(ValidationError::new(
                "poses",
                "no zone is compressed over the cycle (the gap never closes anywhere): nothing is crushed",
            ));
        }
        Ok(Self { range, profile, zones, gravity, warnings: warning.into_iter().collect() })
    }

    /// Number of zones.
    pub fn zone_count(&self) -> usize {
        self.zones.len()
    }
}
