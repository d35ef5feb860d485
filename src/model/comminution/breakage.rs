//! Breakage function (MODEL.md §6, seed eq. 49): cumulative passing of the fragments of a parent
//! of size y, `B(x; y) = (1 − κ) X^m + κ X` for `x_min ≤ x < y` and 1 for `x ≥ y`, with
//! `X = log2(x/x_min) / log2(y/x_min)`, `m = a1 + a2 ε`, `κ = a3 + a4 ε`.

use nalgebra::DMatrix;

use super::classes::SizeClasses;
use crate::model::validation::{finite, ValidationError};

/// Default a1 (dimensionless). MODEL.md §6: a fit to a published t10 appearance table, valid for
/// ε ≈ 0.1–0.3; a placeholder to calibrate.
pub const DEFAULT_A1: f64 = 5.74;
/// Default a2 (dimensionless), MODEL.md §6.
pub const DEFAULT_A2: f64 = -14.35;
/// Default a3 (dimensionless), MODEL.md §6.
pub const DEFAULT_A3: f64 = 0.152;
/// Default a4 (dimensionless), MODEL.md §6.
pub const DEFAULT_A4: f64 = -0.505;

/// The ε range the default a1..a4 were fitted over (MODEL.md §6: ε ≈ 0.1–0.3); outside it the
/// defaults extrapolate (warning `outside_calibrated_range`).
pub const DEFAULT_EPSILON_RANGE: (f64, f64) = (0.1, 0.3);

/// The breakage parameters a1..a4 of seed eq. 49.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breakage {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
}

impl Default for Breakage {
    fn default() -> Self {
        Self { a1: DEFAULT_A1, a2: DEFAULT_A2, a3: DEFAULT_A3, a4: DEFAULT_A4 }
    }
}

/// The shape of the breakage law in one zone: exponent m > 0 and linear weight κ ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakageShape {
    pub m: f64,
    pub kappa: f64,
}

impl Breakage {
    /// Finite a1..a4; whether they are admissible depends on each zone's ε ([`Breakage::shape`]).
    pub fn new(a1: f64, a2: f64, a3: f64, a4: f64) -> Result<Self, ValidationError> {
        finite("a1", a1)?;
        finite("a2", a2)?;
        finite("a3", a3)?;
        finite("a4", a4)?;
        Ok(Self { a1, a2, a3, a4 })
    }

    /// `m = a1 + a2 ε`, `κ = a3 + a4 ε` at compression ratio ε; an error (field
    /// `compression_ratio`, to be prefixed with the zone) when `m ≤ 0` or `κ ∉ [0, 1]`, for which
    /// B would not be a cumulative distribution (MODEL.md §6).
    pub fn shape(&self, epsilon: f64) -> Result<BreakageShape, ValidationError> {
        let m = self.a1 + self.a2 * epsilon;
        let kappa = self.a3 + self.a4 * epsilon;
        if !(m > 0.0 && m.is_finite()) {
            return Err(ValidationError::new(
                "compression_ratio",
                format!(
                    "the breakage exponent m = a1 + a2 ε = {} + {}·{epsilon} = {m} must be > 0; reduce ε or recalibrate a1, a2",
                    self.a1, self.a2
                ),
            ));
        }
        if !(0.0..=1.0).contains(&kappa) {
            return Err(ValidationError::new(
                "compression_ratio",
                format!(
                    "the breakage weight κ = a3 + a4 ε = {} + {}·{epsilon} = {kappa} must lie in [0, 1]; reduce ε or recalibrate a3, a4",
                    self.a3, self.a4
                ),
            ));
        }
        Ok(BreakageShape { m, kappa })
    }
}

impl BreakageShape {
    /// `B(x; y)`, the fraction of the fragments of a parent of size `y` finer than `x` (m).
    /// Zero at and below `x_min`, one at and above `y`.
    pub fn cumulative(&self, x: f64, y: f64, x_min: f64) -> f64 {
        if x >= y {
            return 1.0;
        }
        if x <= x_min {
            return 0.0;
        }
        let big_x = (x / x_min).log2() / (y / x_min).log2();
        (1.0 - self.kappa) * big_x.powf(self.m) + self.kappa * big_x
    }

    /// The (N+1)×(N+1) breakage matrix: column j holds the fragments of class j, `b_jj =
    /// 1 − B(x_j; d_j)`, `b_ij = B(x_{i−1}; d_j) − B(x_i; d_j)` for finer sieve classes i,
    /// `b_{N+1,j} = B(x_N; d_j)` in the pan; the pan column is the identity (the pan never breaks).
    /// Every column sums to 1 by telescoping (MODEL.md §6).
    pub fn matrix(&self, classes: &SizeClasses) -> DMatrix<f64> {
        let n = classes.sieve_count();
        let x = classes.bounds(); // x[i] = x_i, i = 0..=N
        let d = classes.representative_sizes();
        let x_min = classes.x_min();
        let mut b = DMatrix::zeros(n + 1, n + 1);
        for j in 0..n {
            // 0-based class j sits between x[j+1] (its sieve) and x[j].
            let y = d[j];
            let mut above = 1.0; // B at the upper bound of the current class, B(x_j; d_j) ≤ 1
            for i in j..n {
                let below = self.cumulative(x[i + 1], y, x_min);
                b[(i, j)] = above - below;
                above = below;
            }
            b[(n, j)] = above;
        }
        b[(n, n)] = 1.0;
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Telescoping sums of a few dozen terms in [0, 1].
    const COLUMN_SUM: f64 = 1e-14;

    #[test]
    fn default_shape_is_valid_on_the_calibrated_range() {
        let b = Breakage::default();
        for eps in [0.05, 0.1, 0.2, 0.3] {
            assert!(b.shape(eps).is_ok(), "ε = {eps}");
        }
        // κ = 0.152 − 0.505 ε < 0 beyond ε ≈ 0.301.
        assert_eq!(b.shape(0.35).unwrap_err().field, "compression_ratio");
        let m_bad = Breakage::new(1.0, -5.0, 0.1, 0.0).unwrap();
        assert!(m_bad.shape(0.2).unwrap_err().reason.contains("exponent"));
    }

    #[test]
    fn columns_sum_to_one_and_are_non_negative() {
        let c = SizeClasses::new(&[0.1, 0.07, 0.05, 0.03, 0.02, 0.01], None).unwrap();
        let b = Breakage::default().shape(0.2).unwrap().matrix(&c);
        for j in 0..c.len() {
            let col = b.column(j);
            assert!((col.sum() - 1.0).abs() < COLUMN_SUM);
            assert!(col.iter().all(|&v| v >= 0.0));
            // Nothing moves to a coarser class.
            assert!(col.iter().take(j).all(|&v| v == 0.0));
        }
    }

    #[test]
    fn cumulative_hand_values() {
        let s = BreakageShape { m: 2.0, kappa: 0.25 };
        // x_min = 1, y = 16, x = 4: X = 2/4 = 0.5, B = 0.75·0.25 + 0.25·0.5.
        assert!((s.cumulative(4.0, 16.0, 1.0) - (0.75 * 0.25 + 0.125)).abs() < 1e-15);
        assert_eq!(s.cumulative(16.0, 16.0, 1.0), 1.0);
        assert_eq!(s.cumulative(1.0, 16.0, 1.0), 0.0);
    }
}
