//! Sampled trajectory (MODEL.md §2): a table of `(t, pose)` such as seed Table 2, interpolated
//! by a C² cubic spline so that velocities and accelerations exist (see [`super::spline`]).

use super::spline::{CubicSpline6, SplineEnds};
use crate::model::math::{Vec3, Vec6};
use crate::model::pose::{PoseState, POSE_COORDINATES};
use crate::model::validation::{FieldPath, ValidationError};

/// A periodic table must close: `|pose[n−1] − pose[0]|` per coordinate at most this share of
/// that coordinate's range over the table (plus [`PERIODIC_CLOSURE_ABS`]). Loose enough for
/// exported simulation data printed to 5 significant digits, tight enough to catch a table that
/// does not end on a whole period.
pub const PERIODIC_CLOSURE_REL: f64 = 1e-3;
/// Absolute part of the closure test (m or rad): rounding of printed values near zero.
pub const PERIODIC_CLOSURE_ABS: f64 = 1e-9;

/// Largest number of whole periods a periodic table may declare.
pub const MAX_PERIODS: u32 = 1_000_000;

/// How raw table rows map to absolute SI poses: `q = [origin + length_scale·(x, y, z),
/// angle_scale·(α, β, γ)]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleConversion {
    /// Metres per unit of the x, y, z columns (1 for m, 1e-3 for mm).
    pub length_scale: f64,
    /// Radians per unit of the angle columns (1 for rad, π/180 for deg).
    pub angle_scale: f64,
    /// Added to the positions (m): `design.home` for samples relative to home, else 0.
    pub origin: Vec3,
}

impl SampleConversion {
    /// SI, absolute: the identity.
    pub const SI_ABSOLUTE: Self = Self { length_scale: 1.0, angle_scale: 1.0, origin: Vec3::new(0.0, 0.0, 0.0) };

    /// The absolute SI pose of one raw row `[x, y, z, α, β, γ]`.
    pub fn apply(&self, row: &Vec6) -> Vec6 {
        let p = self.origin + row.fixed_rows::<3>(0) * self.length_scale;
        let a = row.fixed_rows::<3>(3) * self.angle_scale;
        Vec6::new(p.x, p.y, p.z, a.x, a.y, a.z)
    }
}

/// Whether the table covers whole periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Periodicity {
    /// Natural spline; the motion is not assumed periodic.
    None,
    /// The table spans exactly `periods` whole periods: periodic spline, `ω = 2π·periods/span`.
    Periods(u32),
}

/// A spline-interpolated table of absolute SI poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampled {
    spline: CubicSpline6,
    periodicity: Periodicity,
}

impl Sampled {
    /// `t` (s) strictly increasing, `pose` absolute SI rows, at least 4 and at most `max_samples`.
    /// Field paths: `t[k]`, `pose[k][j]`, `periods`.
    pub fn new(
        t: Vec<f64>,
        mut pose: Vec<Vec6>,
        periodicity: Periodicity,
        max_samples: usize,
    ) -> Result<Self, ValidationError> {
        if t.len() > max_samples {
            return Err(ValidationError::new(
                "t",
                format!("at most {max_samples} samples are allowed per request, got {}", t.len()),
            ));
        }
        if t.len() != pose.len() {
            return Err(ValidationError::new(
                "pose",
                format!("must have one row per time: {} times but {} poses", t.len(), pose.len()),
            ));
        }
        for (k, row) in pose.iter().enumerate() {
            if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                return Err(ValidationError::new(
                    format!("pose[{k}][{j}]"),
                    format!("must be a finite number ({})", POSE_COORDINATES[j]),
                ));
            }
        }
        let ends = match periodicity {
            Periodicity::None => SplineEnds::Natural,
            Periodicity::Periods(p) => {
                if p == 0 || p > MAX_PERIODS {
                    return Err(ValidationError::new("periods", format!("must be 1 … {MAX_PERIODS}, got {p}")));
                }
                if let Some(last) = pose.len().checked_sub(1).filter(|&l| l > 0) {
                    check_closure(&pose)?;
                    pose[last] = pose[0];
                }
                SplineEnds::Periodic
            }
        };
        let spline = CubicSpline6::new(t, pose, ends).map_err(|mut e| {
            // The spline names its values `y`; here they are `pose`.
            e.field = std::mem::take(&mut e.field).replace_prefix(&FieldPath::name("y"), FieldPath::name("pose"));
            e
        })?;
        Ok(Self { spline, periodicity })
    }

    /// Pose, velocity and acceleration at `t`: spline value and its exact derivatives. Times
    /// outside [`Sampled::span`] are clamped; the cycle request refuses them up front
    /// (see [`super::Trajectory::span`]).
    pub fn state(&self, t: f64) -> PoseState {
        let (q, q_dot, q_ddot) = self.spline.eval(t);
        PoseState { q, q_dot, q_ddot }
    }

    /// First and last sample time (s).
    pub fn span(&self) -> (f64, f64) {
        self.spline.span()
    }

    /// ω = 2π·periods/span for a periodic table, else None.
    pub fn omega(&self) -> Option<f64> {
        match self.periodicity {
            Periodicity::None => None,
            Periodicity::Periods(p) => {
                let (t0, t1) = self.span();
                Some(std::f64::consts::TAU * f64::from(p) / (t1 - t0))
            }
        }
    }

    pub fn periodicity(&self) -> Periodicity {
        self.periodicity
    }
}

/// The last row of a periodic table repeats the first (it closes the last period).
fn check_closure(pose: &[Vec6]) -> Result<(), ValidationError> {
    let (first, last) = match (pose.first(), pose.last()) {
        (Some(f), Some(l)) => (f, l),
        _ => return Ok(()),
    };
    for j in 0..6 {
        let (lo, hi) = pose.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| (lo.min(r[j]), hi.max(r[j])));
        let tol = PERIODIC_CLOSURE_REL * (hi - lo) + PERIODIC_CLOSURE_ABS;
        if (last[j] - first[j]).abs() > tol {
            return Err(ValidationError::new(
                format!("pose[{}][{j}]", pose.len() - 1),
                format!(
                    "periodic samples must end on a whole period: the last {} ({}) differs from the first ({}) by more than {tol:e}; \
                     set `periodic` to false for a natural spline",
                    POSE_COORDINATES[j], last[j], first[j]
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_relative_millimetres_to_absolute_metres() {
        let c = SampleConversion { length_scale: 1e-3, angle_scale: 1.0, origin: Vec3::new(0.0, 0.0, 0.45) };
        let q = c.apply(&Vec6::new(10.0, -5.0, 0.0, 0.01, 0.02, 0.03));
        assert_eq!(q, Vec6::new(0.01, -0.005, 0.45, 0.01, 0.02, 0.03));
    }

    #[test]
    fn periodic_table_must_close() {
        let t = vec![0.0, 1.0, 2.0, 3.0];
        let open = vec![Vec6::zeros(), Vec6::repeat(1.0), Vec6::repeat(2.0), Vec6::repeat(1.0)];
        let e = Sampled::new(t.clone(), open, Periodicity::Periods(1), 100).unwrap_err();
        assert_eq!(e.field, "pose[3][0]");
        let closed = vec![Vec6::zeros(), Vec6::repeat(1.0), Vec6::repeat(-1.0), Vec6::zeros()];
        let s = Sampled::new(t, closed, Periodicity::Periods(3), 100).unwrap();
        assert!((s.omega().unwrap() - std::f64::consts::TAU).abs() < 1e-15);
    }

    #[test]
    fn bad_values_are_named() {
        let t = vec![0.0, 1.0, 2.0, 3.0];
        let mut pose = vec![Vec6::zeros(); 4];
        pose[2][4] = f64::NAN;
        assert_eq!(Sampled::new(t.clone(), pose, Periodicity::None, 100).unwrap_err().field, "pose[2][4]");
        assert_eq!(Sampled::new(t, vec![Vec6::zeros(); 4], Periodicity::None, 3).unwrap_err().field, "t");
    }
}
