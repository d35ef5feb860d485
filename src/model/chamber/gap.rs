//! The chamber geometry and the gap between the liners (MODEL.md §7); the mantle's motion over a
//! cycle is motion.rs.
//!
//! **Gap definition.** The gap at base height `z` and azimuth `θ` is the *normal* gap: the
//! shortest 3-D distance from the concave point `P = (r_c(z) cos θ, r_c(z) sin θ, z)` to the
//! moved mantle surface, what a lead plug squeezed at that point measures. The mantle is a
//! surface of revolution in its own frame, so the nearest point lies in the meridional half-plane
//! of `X = Rᵀ(P − p)`: the gap is the plane distance from `(|X_⊥|, X_3)` to the profile polyline
//! `(r_m(ζ), ζ)`, exact per liner piece ([`LinerProfile::signed_distance`]). CSS and OSS are the
//! smallest and largest normal gap at the discharge level over the period.
//!
//! **Horizontal ray (named as such).** The bed volumes and the load quadrature integrate over the
//! mantle surface written as `ρ_m(z, θ, t)`, where the horizontal half-line
//! `{ρ e_r(θ) + z e_z, ρ ≥ 0}` meets it ([`SurfacePoint`], [`Chamber::horizontal_gap_at`]): a
//! parametrisation of the surface, not a gap measure. `ρ_m` solves
//! `f(ρ) = |X_⊥(ρ)| − r_m(X_3(ρ)) = 0`, exactly on the linear mantle piece the ray crosses (a
//! quadratic in ρ), with a bracketing Illinois iteration as the fallback.

use crate::model::math::Vec3;
use crate::model::validation::{finite, ValidationError};

use super::liner::{LinearPiece, LinerProfile};
use super::motion::{CycleMotion, MantleSample};

/// Most azimuth sectors: 0.5° resolution, far finer than a crusher's gap varies.
pub const MAX_SECTORS: usize = 720;
/// Default azimuth sectors (10° each).
pub const DEFAULT_SECTORS: usize = 36;
/// Most height bands per zone in the load quadrature.
pub const MAX_BANDS_PER_ZONE: usize = 64;
/// Default height bands per zone (midpoint rule in z).
pub const DEFAULT_BANDS_PER_ZONE: usize = 8;
/// Root-search iteration cap; Illinois needs 5–10 here, so 200 never binds on valid geometry.
const MAX_ROOT_ITERATIONS: usize = 200;
/// Heights within this distance (m) of a profile end count as on the profile (root round-off).
pub(crate) const PROFILE_TOLERANCE: f64 = 1e-9;
/// `n̂·e_r` below this: the mantle surface is horizontal there and `ρ_m(z, θ)` is not a graph.
pub(crate) const MIN_RADIAL_NORMAL: f64 = 1e-6;

/// The crushing chamber: liners, feed level and the azimuth/height resolution of the load model.
#[derive(Debug, Clone, PartialEq)]
pub struct Chamber {
    /// Concave liner `r_c(z)`, base frame (m).
    pub concave: LinerProfile,
    /// Mantle liner `r_m(ζ)`, mantle frame (m).
    pub mantle: LinerProfile,
    /// Height (base frame, m) at which the feed enters the chamber; the top of the first zone.
    pub feed_level: f64,
    /// Number of equal azimuth sectors; sector s spans `[s, s+1)·2π/n`, evaluated at its middle.
    pub sectors: usize,
    /// Height bands per zone of the load quadrature (midpoint rule).
    pub bands_per_zone: usize,
}

impl Chamber {
    /// The chamber if its feed level is inside the concave and its resolution in range. Field
    /// paths: `feed_level`, `sectors`, `bands_per_zone` (profiles are validated by
    /// [`LinerProfile::new`]; the caller prefixes those with `concave` / `mantle`).
    pub fn validated(self) -> Result<Self, ValidationError> {
        let Self { ref concave, feed_level, sectors, bands_per_zone, .. } = self;
        finite("feed_level", feed_level)?;
        if !(1..=MAX_SECTORS).contains(&sectors) {
            return Err(ValidationError::new("sectors", format!("must be in 1..={MAX_SECTORS}, got {sectors}")));
        }
        if !(1..=MAX_BANDS_PER_ZONE).contains(&bands_per_zone) {
            return Err(ValidationError::new(
                "bands_per_zone",
                format!("must be in 1..={MAX_BANDS_PER_ZONE}, got {bands_per_zone}"),
            ));
        }
        if feed_level <= concave.z_min() {
            return Err(ValidationError::new(
                "feed_level",
                format!(
                    "the feed level {feed_level} m is at or below the bottom of the concave ({} m): the chamber is empty",
                    concave.z_min()
                ),
            ));
        }
        Ok(self)
    }

    /// Angular width of a sector (rad).
    pub fn sector_width(&self) -> f64 {
        std::f64::consts::TAU / self.sectors as f64
    }

    /// Azimuth of the middle of sector `s` (rad).
    pub fn sector_angle(&self, s: usize) -> f64 {
        (s as f64 + 0.5) * self.sector_width()
    }

    /// The mantle surface on the horizontal half-line at height `z`, azimuth `(cos θ, sin θ)`.
    pub(crate) fn mantle_point(&self, m: &MantleSample, z: f64, cs: (f64, f64)) -> Result<SurfacePoint, GapFailure> {
        let (c, s) = cs;
        let (r_c, _) = self.concave.radius_clamped(z);
        let rt = m.rotation.transpose();
        let a = rt * Vec3::new(c, s, 0.0);
        let b = rt * (Vec3::new(0.0, 0.0, z) - m.position);
        let f = |rho: f64| {
            let x = b + a * rho;
            horizontal_distance(&x) - self.mantle.radius_clamped(x.z).0
        };
        let (f_lo, f_hi) = (f(0.0), f(r_c));
        if f_hi <= 0.0 {
            return Err(GapFailure::Touch { gap: -f_hi });
        }
        if f_lo >= 0.0 {
            return Err(GapFailure::AxisOutside);
        }
        // The exact root on the mantle piece the ray crosses (verified), else the iterative search.
        let guess = r_c * f_lo / (f_lo - f_hi);
        let rho = piece_root(&self.mantle, &a, &b, guess, r_c)
            .map(|(rho, _)| rho)
            .filter(|&rho| f(rho).abs() <= ROOT_TOLERANCE * r_c)
            .unwrap_or_else(|| illinois_root(f, r_c, f_lo, f_hi));
        let x = b + a * rho;
        if !self.mantle.covers(x.z, PROFILE_TOLERANCE) {
            return Err(GapFailure::OffProfile { zeta: x.z });
        }
        let radial = horizontal_distance(&x);
        let (_, slope) = self.mantle.radius_clamped(x.z);
        // Outward normal of r = r_m(ζ) in the mantle frame, then in the base frame.
        let normal_m = Vec3::new(x.x / radial, x.y / radial, -slope);
        let normal = (m.rotation * normal_m).normalize();
        let radial_normal = normal.x * c + normal.y * s;
        if radial_normal < MIN_RADIAL_NORMAL {
            return Err(GapFailure::Horizontal);
        }
        Ok(SurfacePoint { rho, gap: r_c - rho, concave_radius: r_c, normal, radial_normal })
    }

    /// The mantle surface point on the horizontal ray at height `z`, azimuth `theta`, at sample
    /// `i` of `motion` (its `gap` is the horizontal gap), with errors that name the field and say
    /// when and where.
    pub fn horizontal_gap_at(
        &self,
        motion: &CycleMotion,
        i: usize,
        z: f64,
        theta: f64,
    ) -> Result<SurfacePoint, ValidationError> {
        let m = motion.sample(i);
        let t = motion.time(i);
        self.mantle_point(&m, z, (theta.cos(), theta.sin())).map_err(|e| e.at(t, z, theta))
    }

    /// The normal gap (m) at height `z`, azimuth `(cos θ, sin θ)`: the shortest distance from the
    /// concave point there to the mantle surface at pose `m` (see the module docs).
    pub(crate) fn normal_gap(&self, m: &MantleSample, z: f64, cs: (f64, f64)) -> Result<f64, GapFailure> {
        let (r_c, _) = self.concave.radius_clamped(z);
        let x = m.rotation.transpose() * (Vec3::new(r_c * cs.0, r_c * cs.1, z) - m.position);
        let d = self.mantle.signed_distance(horizontal_distance(&x), x.z);
        if d <= 0.0 {
            return Err(GapFailure::Touch { gap: -d });
        }
        Ok(d)
    }

    /// The normal gap at height `z`, azimuth `theta`, at sample `i` of `motion` (m).
    pub fn gap_at(&self, motion: &CycleMotion, i: usize, z: f64, theta: f64) -> Result<f64, ValidationError> {
        self.normal_gap(&motion.sample(i), z, (theta.cos(), theta.sin())).map_err(|e| e.at(motion.time(i), z, theta))
    }
}

/// Why the gap could not be evaluated (mapped to a [`ValidationError`] with time and place).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum GapFailure {
    Touch { gap: f64 },
    AxisOutside,
    OffProfile { zeta: f64 },
    Horizontal,
}

impl GapFailure {
    pub(crate) fn at(self, t: f64, z: f64, theta: f64) -> ValidationError {
        let deg = theta.to_degrees();
        match self {
            GapFailure::Touch { gap } => ValidationError::new(
                "mantle",
                format!(
                    "the mantle liner touches or crosses the concave at t = {t} s, z = {z} m, θ = {deg:.1}° \
                     (penetration {gap:.3e} m): the mantle must stay inside the concave at every pose"
                ),
            ),
            GapFailure::AxisOutside => ValidationError::new(
                "mantle",
                format!(
                    "at t = {t} s, z = {z} m the base axis lies outside the mantle: the mantle moves off \
                     the axis by more than its radius"
                ),
            ),
            GapFailure::OffProfile { zeta } => ValidationError::new(
                "mantle",
                format!(
                    "at t = {t} s the chamber height z = {z} m (θ = {deg:.1}°) meets the mantle at ζ = {zeta} m, \
                     beyond its profile: extend the mantle profile"
                ),
            ),
            GapFailure::Horizontal => ValidationError::new(
                "mantle",
                format!(
                    "the mantle surface is horizontal at t = {t} s, z = {z} m, θ = {deg:.1}°: the gap is undefined"
                ),
            ),
        }
    }
}

/// A [`GapFailure`] with the place it happened (the time is added by the caller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GapFailureAt {
    pub failure: GapFailure,
    pub z: f64,
    pub theta: f64,
}

/// The mantle surface where the horizontal half-line at (z, θ) meets it (the quadrature's
/// parametrisation of the surface).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Radius of the mantle surface point, `ρ_m` (m).
    pub rho: f64,
    /// Horizontal gap `r_c(z) − ρ_m` (m).
    pub gap: f64,
    /// Concave radius `r_c(z)` (m).
    pub concave_radius: f64,
    /// Outward unit normal of the mantle surface, base frame.
    pub normal: Vec3,
    /// `n̂ · e_r(θ)` (dimensionless, > 0).
    pub radial_normal: f64,
}

/// A root `ρ` of the mantle-surface function is accepted when `|f(ρ)| ≤ ROOT_TOLERANCE · r_c`:
/// 64 ε, a few roundings of `f` itself.
const ROOT_TOLERANCE: f64 = 64.0 * f64::EPSILON;

/// The crossing of the ray `x = b + aρ` (mantle frame, `ρ` in `(0, r_c)`) with the mantle, solved
/// exactly on the one linear piece of the profile that holds the ray at `guess`: there
/// `r(ρ) = v0 + v1 ρ`, and `|x_xy|² = r²` is a quadratic in `ρ`. `None` unless exactly one root
/// with `r ≥ 0` lies inside `(0, r_c)` and on that piece (then the iterative search decides).
pub(crate) fn piece_root(
    mantle: &LinerProfile,
    a: &Vec3,
    b: &Vec3,
    guess: f64,
    r_c: f64,
) -> Option<(f64, LinearPiece)> {
    let piece = mantle.piece(b.z + a.z * guess);
    let v1 = piece.slope * a.z;
    let v0 = piece.r0 + piece.slope * (b.z - piece.z0);
    // qa ρ² + 2 qb ρ + qc = 0.
    let qa = a.x * a.x + a.y * a.y - v1 * v1;
    let qb = a.x * b.x + a.y * b.y - v0 * v1;
    let qc = b.x * b.x + b.y * b.y - v0 * v0;
    let discriminant = qb * qb - qa * qc;
    if discriminant.is_nan() || discriminant < 0.0 || qa == 0.0 {
        return None;
    }
    // Both roots without cancellation: q/qa and qc/q.
    let q = -(qb + qb.signum() * discriminant.sqrt());
    if q == 0.0 {
        return None;
    }
    let on_piece = |rho: f64| {
        let zeta = b.z + a.z * rho;
        rho > 0.0
            && rho < r_c
            && v0 + v1 * rho >= 0.0
            && zeta >= piece.from - PROFILE_TOLERANCE
            && zeta <= piece.to + PROFILE_TOLERANCE
    };
    match (q / qa, qc / q) {
        (r1, r2) if on_piece(r1) && !on_piece(r2) => Some((r1, piece)),
        (r1, r2) if on_piece(r2) && !on_piece(r1) => Some((r2, piece)),
        _ => None,
    }
}

/// Illinois (modified regula falsi) on `f` over `[0, r_c]`, `f(0) = f_lo < 0 < f(r_c) = f_hi`:
/// stays in the bracket, superlinear.
fn illinois_root(f: impl Fn(f64) -> f64, r_c: f64, mut f_lo: f64, mut f_hi: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, r_c);
    let mut rho = lo;
    let mut side = 0i8;
    for _ in 0..MAX_ROOT_ITERATIONS {
        rho = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        let fr = f(rho);
        if fr == 0.0 || (hi - lo) <= 1e-14 * r_c {
            break;
        }
        if fr > 0.0 {
            hi = rho;
            f_hi = fr;
            if side == 1 {
                f_lo *= 0.5;
            }
            side = 1;
        } else {
            lo = rho;
            f_lo = fr;
            if side == -1 {
                f_hi *= 0.5;
            }
            side = -1;
        }
        if fr.abs() <= 1e-15 * r_c {
            break;
        }
    }
    rho
}

/// `√(x² + y²)` of a point (m), not `hypot`: liner coordinates are metres, far from over- or
/// underflow, and libm's `hypot` was 40 % of a loaded cycle's time.
fn horizontal_distance(x: &Vec3) -> f64 {
    (x.x * x.x + x.y * x.y).sqrt()
}

/// The height range where both liners exist at every pose of the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamberRange {
    /// Discharge level (m): the highest of the concave bottom and the mantle's lower rim at its
    /// highest point over the cycle.
    pub discharge: f64,
    /// Top of the liners (m): the lowest of the concave top and the mantle's upper rim at its
    /// lowest point over the cycle.
    pub top: f64,
}

impl ChamberRange {
    /// Field paths: `feed_level` (feed below the discharge or above the liners).
    pub fn new(chamber: &Chamber, motion: &CycleMotion) -> Result<Self, ValidationError> {
        let (mut rim_low, mut rim_high) = (f64::NEG_INFINITY, f64::INFINITY);
        for m in motion.samples() {
            let r = &m.rotation;
            // z of R (r cos φ, r sin φ, ζ) + p ranges over p_z + R₂₂ ζ ± r √(R₂₀² + R₂₁²).
            let tilt = r[(2, 0)].hypot(r[(2, 1)]);
            let bottom = m.position.z + r[(2, 2)] * chamber.mantle.z_min() + chamber.mantle.r_bottom() * tilt;
            let top = m.position.z + r[(2, 2)] * chamber.mantle.z_max() - chamber.mantle.r_top() * tilt;
            rim_low = rim_low.max(bottom);
            rim_high = rim_high.min(top);
        }
        let discharge = chamber.concave.z_min().max(rim_low);
        let top = chamber.concave.z_max().min(rim_high);
        if top <= discharge {
            return Err(ValidationError::new(
                "mantle",
                format!("the liners overlap nowhere over the cycle (discharge {discharge} m, top {top} m)"),
            ));
        }
        if chamber.feed_level <= discharge {
            return Err(ValidationError::new(
                "feed_level",
                format!(
                    "the feed level {} m is at or below the discharge level {discharge} m: the chamber is empty",
                    chamber.feed_level
                ),
            ));
        }
        if chamber.feed_level > top {
            return Err(ValidationError::new(
                "feed_level",
                format!(
                    "the feed level {} m is above the top of the liners ({top} m) over the cycle",
                    chamber.feed_level
                ),
            ));
        }
        Ok(Self { discharge, top })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::math::rotation_zyx;

    /// The exact piece root and the iterative search find the same mantle surface point, over
    /// random polyline mantles (2–6 points, narrowing and widening), tilts, offsets, heights
    /// (also beyond the profile's ends) and azimuths; and the exact root is the one in use.
    #[test]
    fn piece_root_agrees_with_the_iterative_search() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = |lo: f64, hi: f64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut cases, mut exact_used) = (0, 0);
        for _ in 0..20_000 {
            let count = 2 + (uniform(0.0, 4.999) as usize);
            let mut z = 0.0;
            let points: Vec<(f64, f64)> = (0..count)
                .map(|_| {
                    z += uniform(0.05, 0.5);
                    (z, uniform(0.2, 1.0))
                })
                .collect();
            let mantle = LinerProfile::new(&points).expect("valid profile");
            let rt = rotation_zyx(uniform(-0.08, 0.08), uniform(-0.08, 0.08), uniform(-3.2, 3.2)).transpose();
            let azimuth = uniform(0.0, std::f64::consts::TAU);
            let a = rt * Vec3::new(azimuth.cos(), azimuth.sin(), 0.0);
            let p = Vec3::new(uniform(-0.05, 0.05), uniform(-0.05, 0.05), uniform(-0.1, 0.1));
            let b = rt * (Vec3::new(0.0, 0.0, uniform(-0.1, 1.1) * z) - p);
            let r_c = 1.5;
            let f = |rho: f64| {
                let x = b + a * rho;
                horizontal_distance(&x) - mantle.radius_clamped(x.z).0
            };
            let (f_lo, f_hi) = (f(0.0), f(r_c));
            if !(f_lo < 0.0 && f_hi > 0.0) {
                continue;
            }
            cases += 1;
            let iterative = illinois_root(f, r_c, f_lo, f_hi);
            let exact = piece_root(&mantle, &a, &b, r_c * f_lo / (f_lo - f_hi), r_c)
                .map(|(rho, _)| rho)
                .filter(|&rho| f(rho).abs() <= ROOT_TOLERANCE * r_c);
            if let Some(exact) = exact {
                exact_used += 1;
                assert!((exact - iterative).abs() <= 1e-12, "exact {exact} vs iterative {iterative}");
            }
        }
        assert!(cases > 10_000, "{cases} bracketed cases");
        assert!(exact_used as f64 > 0.9 * cases as f64, "exact root used in {exact_used} of {cases} cases");
    }
}
