//! C² cubic spline through knots `(t_k, y_k)`, `y ∈ R⁶` (MODEL.md §2, sampled trajectories).
//!
//! The spline is the classic second-derivative ("moment") form: with `M_k = s''(t_k)`, on
//! `[t_k, t_{k+1}]`, `h = t_{k+1} − t_k`, `A = (t_{k+1} − t)/h`, `B = 1 − A`:
//! `s = A y_k + B y_{k+1} + ((A³ − A) M_k + (B³ − B) M_{k+1}) h²/6`.
//! Continuity of `s'` at interior knots gives a tridiagonal system for `M` (strictly diagonally
//! dominant, solved without pivoting); the end conditions close it:
//! - **natural**: `M_0 = M_{n−1} = 0`;
//! - **periodic**: `y_{n−1} = y_0`, `M_{n−1} = M_0` and `s'` continuous across the wrap, a cyclic
//!   tridiagonal system solved by Sherman–Morrison.
//!
//! Error order for a smooth `f` sampled at spacing `h`: `O(h⁴)` in the value, `O(h³)` in the
//! first and `O(h²)` in the second derivative (Hall & Meyer 1976: `‖f − s‖ ≤ 5/384 h⁴ ‖f⁗‖`,
//! `‖f' − s'‖ ≤ 1/24 h³ ‖f⁗‖`, `‖f'' − s''‖ ≤ 3/8 h² ‖f⁗‖`). For the natural spline these hold
//! away from the ends only: the forced `s'' = 0` costs `O(h²)` in the value near an end where
//! `f'' ≠ 0`.

use crate::model::math::Vec6;
use crate::model::validation::ValidationError;

/// Fewest knots a spline accepts (a cubic needs four points to be determined by the data).
pub const MIN_KNOTS: usize = 4;

/// End conditions of the spline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplineEnds {
    /// `s'' = 0` at both ends.
    Natural,
    /// The data cover whole periods: `y_{n−1} = y_0`, and `s, s', s''` wrap continuously.
    Periodic,
}

/// A C² cubic spline of six coordinates on shared knots.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline6 {
    t: Vec<f64>,
    y: Vec<Vec6>,
    /// Second derivatives at the knots.
    m: Vec<Vec6>,
}

impl CubicSpline6 {
    /// `t` strictly increasing and finite, `y` finite, same length ≥ [`MIN_KNOTS`]. For
    /// [`SplineEnds::Periodic`] the caller has made `y[n−1] == y[0]`. Field paths: `t[k]`, `y[k][j]`.
    pub fn new(t: Vec<f64>, y: Vec<Vec6>, ends: SplineEnds) -> Result<Self, ValidationError> {
        if t.len() != y.len() {
            return Err(ValidationError::new("", format!("{} times but {} poses", t.len(), y.len())));
        }
        if t.len() < MIN_KNOTS {
            return Err(ValidationError::new(
                "t",
                format!("at least {MIN_KNOTS} samples are needed for a cubic spline, got {}", t.len()),
            ));
        }
        for (k, tk) in t.iter().enumerate() {
            if !tk.is_finite() {
                return Err(ValidationError::new(format!("t[{k}]"), "must be a finite number"));
            }
            if k > 0 && *tk <= t[k - 1] {
                return Err(ValidationError::new(
                    format!("t[{k}]"),
                    format!("times must be strictly increasing: {tk} s follows {} s", t[k - 1]),
                ));
            }
        }
        for (k, yk) in y.iter().enumerate() {
            if let Some(j) = yk.iter().position(|v| !v.is_finite()) {
                return Err(ValidationError::new(format!("y[{k}][{j}]"), "must be a finite number"));
            }
        }
        let m = match ends {
            SplineEnds::Natural => natural_moments(&t, &y),
            SplineEnds::Periodic => periodic_moments(&t, &y),
        };
        if m.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(ValidationError::new(
                "t",
                "the spline's curvature overflows: samples too close in time for their change in pose",
            ));
        }
        Ok(Self { t, y, m })
    }

    /// First and last knot time (s).
    pub fn span(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    /// Number of knots.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Always false: a spline has at least [`MIN_KNOTS`] knots.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Value, first and second derivative at `t` (clamped into the span; callers check the span).
    pub fn eval(&self, t: f64) -> (Vec6, Vec6, Vec6) {
        let n = self.t.len();
        let (t0, tn) = self.span();
        let t = if t.is_nan() { t0 } else { t.clamp(t0, tn) };
        // Interval k with t_k ≤ t ≤ t_{k+1}, k ∈ [0, n−2].
        let k = self.t.partition_point(|&tk| tk <= t).saturating_sub(1).min(n - 2);
        let h = self.t[k + 1] - self.t[k];
        let a = (self.t[k + 1] - t) / h;
        let b = 1.0 - a;
        let (y0, y1, m0, m1) = (self.y[k], self.y[k + 1], self.m[k], self.m[k + 1]);
        let value = y0 * a + y1 * b + (m0 * (a * a * a - a) + m1 * (b * b * b - b)) * (h * h / 6.0);
        let slope = (y1 - y0) / h - m0 * ((3.0 * a * a - 1.0) * h / 6.0) + m1 * ((3.0 * b * b - 1.0) * h / 6.0);
        let curvature = m0 * a + m1 * b;
        (value, slope, curvature)
    }
}

/// Right-hand side `6 [(y_{k+1} − y_k)/h_k − (y_k − y_{k−1})/h_{k−1}]` of knot k's equation.
fn rhs(y_prev: Vec6, y: Vec6, y_next: Vec6, h_prev: f64, h: f64) -> Vec6 {
    ((y_next - y) / h - (y - y_prev) / h_prev) * 6.0
}

/// Natural end conditions: interior equations `h_{k−1} M_{k−1} + 2(h_{k−1} + h_k) M_k + h_k M_{k+1} = rhs_k`.
fn natural_moments(t: &[f64], y: &[Vec6]) -> Vec<Vec6> {
    let n = t.len();
    let interior = n - 2;
    let mut sub = Vec::with_capacity(interior);
    let mut diag = Vec::with_capacity(interior);
    let mut sup = Vec::with_capacity(interior);
    let mut d = Vec::with_capacity(interior);
    for k in 1..n - 1 {
        let (hp, h) = (t[k] - t[k - 1], t[k + 1] - t[k]);
        sub.push(hp);
        diag.push(2.0 * (hp + h));
        sup.push(h);
        d.push(rhs(y[k - 1], y[k], y[k + 1], hp, h));
    }
    let inner = solve_tridiagonal(&sub, &diag, &sup, &d);
    let mut m = Vec::with_capacity(n);
    m.push(Vec6::zeros());
    m.extend(inner);
    m.push(Vec6::zeros());
    m
}

/// Periodic end conditions: unknowns `M_0 … M_{N−1}`, `N = n − 1`, indices cyclic.
fn periodic_moments(t: &[f64], y: &[Vec6]) -> Vec<Vec6> {
    let n = t.len();
    let big_n = n - 1;
    let h = |k: usize| t[k + 1] - t[k]; // k ∈ [0, N−1]
    let mut sub = Vec::with_capacity(big_n);
    let mut diag = Vec::with_capacity(big_n);
    let mut sup = Vec::with_capacity(big_n);
    let mut d = Vec::with_capacity(big_n);
    for k in 0..big_n {
        let kp = (k + big_n - 1) % big_n;
        let (hp, hk) = (h(kp), h(k));
        sub.push(hp);
        diag.push(2.0 * (hp + hk));
        sup.push(hk);
        // y_{k−1} wraps to y_{N−1}; y_{k+1} for k = N−1 is y_N = y_0 (the closing sample).
        d.push(rhs(y[kp], y[k], y[k + 1], hp, hk));
    }
    // Corners: row 0 couples M_{N−1} (coefficient h_{N−1}), row N−1 couples M_0 (h_{N−1}).
    let corner = h(big_n - 1);
    let mut m = solve_cyclic(&sub, &diag, &sup, corner, corner, &d);
    m.push(m[0]);
    m
}

/// Thomas algorithm for `sub_k x_{k−1} + diag_k x_k + sup_k x_{k+1} = d_k` (`sub_0`, `sup_{n−1}`
/// unused). Stable without pivoting for the strictly diagonally dominant spline matrices.
fn solve_tridiagonal(sub: &[f64], diag: &[f64], sup: &[f64], d: &[Vec6]) -> Vec<Vec6> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut x = vec![Vec6::zeros(); n];
    if n == 0 {
        return x;
    }
    c[0] = sup[0] / diag[0];
    x[0] = d[0] / diag[0];
    for k in 1..n {
        let denom = diag[k] - sub[k] * c[k - 1];
        c[k] = sup[k] / denom;
        x[k] = (d[k] - x[k - 1] * sub[k]) / denom;
    }
    for k in (0..n - 1).rev() {
        let next = x[k + 1];
        x[k] -= next * c[k];
    }
    x
}

/// Cyclic tridiagonal solve by Sherman–Morrison (Numerical Recipes §2.7): `top_right` is the
/// coefficient of `x_{n−1}` in row 0, `bottom_left` that of `x_0` in row n−1.
fn solve_cyclic(sub: &[f64], diag: &[f64], sup: &[f64], top_right: f64, bottom_left: f64, d: &[Vec6]) -> Vec<Vec6> {
    let n = diag.len();
    let gamma = -diag[0];
    let mut bb = diag.to_vec();
    bb[0] -= gamma;
    bb[n - 1] -= bottom_left * top_right / gamma;
    let x = solve_tridiagonal(sub, &bb, sup, d);
    let mut u = vec![Vec6::zeros(); n];
    u[0] = Vec6::repeat(gamma);
    u[n - 1] = Vec6::repeat(bottom_left);
    let z = solve_tridiagonal(sub, &bb, sup, &u);
    // Same matrix for every coordinate, so `z` is the same in every component; use component 0.
    let (z0, zl) = (z[0][0], z[n - 1][0]);
    let fact = (x[0] + x[n - 1] * (top_right / gamma)) / (1.0 + z0 + top_right * zl / gamma);
    x.iter().zip(z.iter()).map(|(xk, zk)| xk - fact * zk[0]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn samples(f: impl Fn(f64) -> f64, t: &[f64]) -> Vec<Vec6> {
        t.iter().map(|&s| Vec6::repeat(f(s))).collect()
    }

    #[test]
    fn natural_spline_reproduces_a_line_and_interpolates() {
        let t = vec![0.0, 0.3, 0.5, 1.1, 2.0];
        let s = CubicSpline6::new(t.clone(), samples(|x| 2.0 * x - 1.0, &t), SplineEnds::Natural).unwrap();
        let (v, d, dd) = s.eval(0.77);
        assert_relative_eq!(v[0], 2.0 * 0.77 - 1.0, epsilon = 1e-14);
        assert_relative_eq!(d[3], 2.0, epsilon = 1e-13);
        assert_relative_eq!(dd[5], 0.0, epsilon = 1e-12);
        assert_relative_eq!(s.eval(1.1).0[2], 2.0 * 1.1 - 1.0, epsilon = 1e-14);
    }

    #[test]
    fn periodic_spline_wraps_smoothly() {
        // Non-uniform knots over one period of sin: s, s', s'' agree at both ends.
        let period = 2.0;
        let mut t: Vec<f64> = (0..23).map(|k| k as f64 * 0.09 + 0.01 * (k as f64).sin()).collect();
        t.push(period);
        let w = std::f64::consts::TAU / period;
        let mut y = samples(|x| (w * x).sin(), &t);
        let last = y.len() - 1;
        y[last] = y[0];
        let s = CubicSpline6::new(t, y, SplineEnds::Periodic).unwrap();
        let (a, b) = (s.eval(0.0), s.eval(period));
        assert_relative_eq!(a.0, b.0, epsilon = 1e-14);
        assert_relative_eq!(a.1, b.1, epsilon = 1e-12);
        assert_relative_eq!(a.2, b.2, epsilon = 1e-10);
        // Close to the function: h ≈ 0.09, ‖f''''‖ = w⁴ ≈ 97, so 3/8 h² w⁴ ≈ 0.3 bounds s''.
        assert!((s.eval(0.4).2[0] + w * w * (w * 0.4).sin()).abs() < 0.3);
    }

    #[test]
    fn refuses_unordered_or_short_input() {
        let y = vec![Vec6::zeros(); 4];
        assert_eq!(
            CubicSpline6::new(vec![0.0, 1.0, 1.0, 2.0], y.clone(), SplineEnds::Natural).unwrap_err().field,
            "t[2]"
        );
        assert_eq!(
            CubicSpline6::new(vec![0.0, 1.0, 2.0], y[..3].to_vec(), SplineEnds::Natural).unwrap_err().field,
            "t"
        );
    }
}
