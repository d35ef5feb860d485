//! Harmonic (Fourier) trajectory, MODEL.md §2; seed eq. 51 is a first-order one.

use crate::model::lane::{zeros6, Lane};
use crate::model::math::Vec6;
use crate::model::pose::{PoseState, POSE_COORDINATES};
use crate::model::sincos::sin_cos;
use crate::model::validation::{finite_slice, non_negative, ValidationError};

/// Most harmonics a request may carry: bounds the per-sample work.
pub const MAX_HARMONICS: usize = 64;

/// `q_j(t) = c0_j + Σ_k (a_kj cos kωt + b_kj sin kωt)`, k = 1..K, for each pose coordinate j.
#[derive(Debug, Clone, PartialEq)]
pub struct Harmonic {
    /// Fundamental angular frequency ω (rad/s), ≥ 0.
    pub omega: f64,
    /// Mean values `c0` (m, m, m, rad, rad, rad).
    pub mean: Vec6,
    /// `cos[k]` = coefficients `a_{k+1}` of `cos((k+1)ωt)`.
    pub cos: Vec<Vec6>,
    /// `sin[k]` = coefficients `b_{k+1}` of `sin((k+1)ωt)`.
    pub sin: Vec<Vec6>,
}

impl Harmonic {
    /// Field paths in errors are relative to the `harmonic` object. `cos` and `sin` have one row
    /// per harmonic each, so the same number of rows (MODEL.md §2).
    pub fn new(omega: f64, mean: Vec6, cos: Vec<Vec6>, sin: Vec<Vec6>) -> Result<Self, ValidationError> {
        non_negative("omega", omega)?;
        finite_slice("mean", mean.as_slice())?;
        if cos.len() != sin.len() {
            return Err(ValidationError::new(
                "sin",
                format!(
                    "must have as many rows as `cos` (one per harmonic; write 0 for a missing term): {} rows of cos, {} of sin",
                    cos.len(),
                    sin.len()
                ),
            ));
        }
        for (name, rows) in [("cos", &cos), ("sin", &sin)] {
            if rows.len() > MAX_HARMONICS {
                return Err(ValidationError::new(
                    name,
                    format!("at most {MAX_HARMONICS} harmonics are accepted, got {}", rows.len()),
                ));
            }
            for (k, row) in rows.iter().enumerate() {
                if let Some(j) = row.iter().position(|x| !x.is_finite()) {
                    return Err(ValidationError::new(
                        format!("{name}[{k}][{j}]"),
                        format!("must be a finite number ({} of harmonic {})", POSE_COORDINATES[j], k + 1),
                    ));
                }
            }
        }
        Ok(Self { omega, mean, cos, sin })
    }

    /// Analytic pose, velocity and acceleration at `t`.
    pub fn state(&self, t: f64) -> PoseState {
        self.state_lanes(t)
    }

    /// [`Harmonic::state`] of every lane's time.
    ///
    /// One `sin_cos(ωt)`; the higher harmonics by the angle-addition recurrence
    /// `e^{i(k+1)ωt} = e^{ikωt} e^{iωt}` (a rotation: rounding errors grow by ~1 ulp per
    /// harmonic, never multiply).
    #[inline(always)]
    pub fn state_lanes<S: Lane>(&self, t: S) -> PoseState<S> {
        let mut state = PoseState { q: self.mean.map(S::splat), q_dot: zeros6(), q_ddot: zeros6() };
        let (s1, c1) = sin_cos(t * self.omega);
        let (mut s, mut c) = (s1, c1);
        for k in 0..self.cos.len().max(self.sin.len()) {
            let w = (k + 1) as f64 * self.omega;
            let a = self.cos.get(k).copied().unwrap_or_else(Vec6::zeros);
            let b = self.sin.get(k).copied().unwrap_or_else(Vec6::zeros);
            for r in 0..6 {
                let (a, b) = (S::splat(a[r]), S::splat(b[r]));
                let value = a * c + b * s;
                state.q[r] += value;
                state.q_dot[r] += (b * c - a * s) * w;
                state.q_ddot[r] -= value * (w * w);
            }
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn derivatives_match_central_differences() {
        let h = Harmonic::new(
            1.7,
            Vec6::new(0.0, 0.1, 0.45, 0.0, 0.01, 0.0),
            vec![Vec6::new(0.01, 0.0, 0.002, 0.03, 0.0, 0.01), Vec6::repeat(0.001)],
            vec![Vec6::new(0.0, -0.02, 0.0, 0.0, 0.04, -0.05), Vec6::zeros()],
        )
        .unwrap();
        let (t, dt) = (0.83, 1e-5);
        let (m, s, p) = (h.state(t - dt), h.state(t), h.state(t + dt));
        assert_relative_eq!(s.q_dot, (p.q - m.q) / (2.0 * dt), epsilon = 1e-8);
        assert_relative_eq!(s.q_ddot, (p.q_dot - m.q_dot) / (2.0 * dt), epsilon = 1e-8);
    }

    /// The angle-addition recurrence against `sin_cos(kωt)` term by term, with every harmonic
    /// allowed and times up to a thousand periods: the sum's error stays at rounding level.
    #[test]
    fn recurrence_equals_the_direct_series() {
        let coefficient = |k: usize, r: usize| 0.01 / (1 + k) as f64 * ((k * 7 + r * 3) % 5) as f64;
        let cos: Vec<Vec6> = (0..MAX_HARMONICS).map(|k| Vec6::from_fn(|r, _| coefficient(k, r))).collect();
        let sin: Vec<Vec6> = (0..MAX_HARMONICS).map(|k| Vec6::from_fn(|r, _| coefficient(k + 1, r))).collect();
        let omega = 1.483;
        let h = Harmonic::new(omega, Vec6::repeat(0.1), cos.clone(), sin.clone()).unwrap();
        for t in [0.0, 0.37, 4.2, 1000.0 * std::f64::consts::TAU / omega + 0.11] {
            let (mut q, mut q_dot) = (Vec6::repeat(0.1), Vec6::zeros());
            for k in 0..MAX_HARMONICS {
                let w = (k + 1) as f64 * omega;
                let (s, c) = (w * t).sin_cos();
                q += cos[k] * c + sin[k] * s;
                q_dot += (sin[k] * c - cos[k] * s) * w;
            }
            let state = h.state(t);
            // Both sides round: the direct series' arguments k ω t carry ~k ε ω t each, so the
            // bound grows with ω t (measured: 1.6e-13 and 6.8e-12 after a thousand periods).
            assert_relative_eq!(state.q, q, epsilon = 1e-15 * (1.0 + omega * t));
            assert_relative_eq!(state.q_dot, q_dot, epsilon = 1e-14 * (1.0 + omega * t));
        }
    }

    #[test]
    fn names_the_bad_coefficient() {
        let e =
            Harmonic::new(1.0, Vec6::zeros(), vec![Vec6::new(0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0)], vec![Vec6::zeros()])
                .unwrap_err();
        assert_eq!(e.field, "cos[0][3]");
    }

    #[test]
    fn cos_and_sin_have_as_many_rows() {
        let e = Harmonic::new(1.0, Vec6::zeros(), vec![Vec6::zeros(); 2], vec![Vec6::zeros()]).unwrap_err();
        assert_eq!(e.field, "sin");
    }
}
