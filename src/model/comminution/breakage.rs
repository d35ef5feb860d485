//! Breakage function (MODEL.md §6): cumulative passing `B(x; y)` of the fragments of a parent of
//! size y, by one of two laws.
//!
//! - Seed eq. 49: `B = (1 − κ) X^m + κ X` for `x_min ≤ x < y`, with
//!   `X = log2(x/x_min) / log2(y/x_min)`, `m = a1 + a2 ε`, `κ = a3 + a4 ε`.
//! - JK t10 (MODEL.md §6 "t10 breakage"): `t10 = A (1 − exp(−b Ecs))`, Ecs the specific
//!   compression energy of one stroke (kWh/t), and `B(y/n; y) = t_n(t10)` from the t-family table
//!   (`data/tn_t10_appearance.csv`), linear in t10 between its rows, log–log between its sizes.
use nalgebra::DMatrix;

use std::sync::OnceLock;

use super::classes::SizeClasses;
use crate::model::validation::{finite, positive, ValidationError};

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

/// The JK energy-based breakage index law `t10 = A (1 − exp(−b Ecs))` (MODEL.md §6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct T10Law {
    /// A as a fraction (dimensionless, 0 < A ≤ 1): the largest t10 (JK tables give it in %).
    pub a: f64,
    /// b (t/kWh), > 0: how fast t10 approaches A with the specific energy.
    pub b: f64,
}

impl T10Law {
    /// `0 < a ≤ 1`, `b > 0`, finite. Field paths `a`, `b`.
    pub fn new(a: f64, b: f64) -> Result<Self, ValidationError> {
        positive("a", a)?;
        if a > 1.0 {
            return Err(ValidationError::new(
                "a",
                format!("A is a fraction in (0, 1] (a JK table's A in % divided by 100), got {a}"),
            ));
        }
        positive("b", b)?;
        Ok(Self { a, b })
    }

    /// t10 as a fraction (dimensionless) at the specific energy `ecs` (kWh/t); 0 at ecs ≤ 0.
    pub fn t10(&self, ecs: f64) -> f64 {
        if ecs.is_nan() || ecs <= 0.0 {
            return 0.0;
        }
        // −expm1(−x) = 1 − e^{−x}, exact at small x (t10 ≈ A b Ecs).
        -self.a * (-self.b * ecs).exp_m1()
    }
}

/// Seed eq. 49's parameters: `m = a1 + a2 ε`, `κ = a3 + a4 ε` (dimensionless).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedLaw {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
}

impl Default for SeedLaw {
    fn default() -> Self {
        Self { a1: DEFAULT_A1, a2: DEFAULT_A2, a3: DEFAULT_A3, a4: DEFAULT_A4 }
    }
}

/// The breakage law (MODEL.md §6): the seed's eq. 49 or the JK t10 law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Breakage {
    /// Seed eq. 49, its shape from each zone's ε.
    Seed(SeedLaw),
    /// The JK t10 law, its shape from each stroke's specific energy.
    T10(T10Law),
}

impl Default for Breakage {
    fn default() -> Self {
        Self::Seed(SeedLaw::default())
    }
}

/// The shape of the breakage law in one zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BreakageShape {
    /// Seed eq. 49: exponent m > 0 and linear weight κ ∈ [0, 1].
    Seed { m: f64, kappa: f64 },
    /// t-family: `t[i]` = B(y/n_i; y) (fraction) at the sizes [`T_FAMILY_SIZES`], all 0 at t10 = 0.
    TFamily { t: [f64; 6] },
}

/// The relative sizes n of the t-family columns, finest first: t_n passes y/n.
pub const T_FAMILY_SIZES: [f64; 6] = [75.0, 50.0, 25.0, 10.0, 4.0, 2.0];

/// The t-family table (MODEL.md §6): rows `(t10, [t75, t50, t25, t10, t4, t2])` in %,
/// t10 ascending, with the row t10 = 0 (all t_n = 0) first.
fn t_family() -> &'static [(f64, [f64; 6])] {
    static TABLE: OnceLock<Vec<(f64, [f64; 6])>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut rows = vec![(0.0, [0.0; 6])];
        for line in include_str!("../../../data/tn_t10_appearance.csv").lines().filter(|l| !l.starts_with('#')) {
            let cells: Vec<f64> = line.split(',').filter_map(|c| c.trim().parse().ok()).collect();
            // Data rows: t10, t75, t50, t25, t4, t2 (comments and the header do not parse).
            if let [t10, t75, t50, t25, t4, t2] = cells[..] {
                rows.push((t10, [t75, t50, t25, t10, t4, t2]));
            }
        }
        rows
    })
}

/// `t_n` (fractions, at [`T_FAMILY_SIZES`]) for t10 (fraction): linear in t10 between the
/// table's rows, linearly extrapolated past the last row (MODEL.md §6), each capped at 1 and
/// made non-decreasing towards the coarser sizes.
pub fn t_family_at(t10: f64) -> [f64; 6] {
    let rows = t_family();
    let x = 100.0 * t10.clamp(0.0, 1.0);
    let k = rows.iter().rposition(|r| r.0 <= x).unwrap_or(0).min(rows.len().saturating_sub(2));
    let (lo, hi) = (rows[k], rows[(k + 1).min(rows.len() - 1)]);
    let w = if hi.0 > lo.0 { (x - lo.0) / (hi.0 - lo.0) } else { 0.0 };
    let mut t = [0.0; 6];
    let mut floor: f64 = 0.0;
    for (i, ti) in t.iter_mut().enumerate() {
        let v = (lo.1[i] + w * (hi.1[i] - lo.1[i])) / 100.0;
        floor = floor.max(v.clamp(0.0, 1.0));
        *ti = floor;
    }
    t
}

impl Breakage {
    /// Seed eq. 49 with finite a1..a4 (field paths `a1`…`a4`); whether they are admissible
    /// depends on each zone's ε ([`SeedLaw::shape`]).
    pub fn new(a1: f64, a2: f64, a3: f64, a4: f64) -> Result<Self, ValidationError> {
        finite("a1", a1)?;
        finite("a2", a2)?;
        finite("a3", a3)?;
        finite("a4", a4)?;
        Ok(Self::Seed(SeedLaw { a1, a2, a3, a4 }))
    }

    /// The t10 law ([`T10Law::new`], field paths `t10.a`, `t10.b`).
    pub fn t10(a: f64, b: f64) -> Result<Self, ValidationError> {
        Ok(Self::T10(T10Law::new(a, b).map_err(|e| e.at("t10"))?))
    }

    /// Every invariant of [`Self::new`] and [`Self::t10`] (calibration's check).
    pub fn validated(self) -> Result<Self, ValidationError> {
        match self {
            Self::Seed(s) => Self::new(s.a1, s.a2, s.a3, s.a4),
            Self::T10(t) => Self::t10(t.a, t.b),
        }
    }

    /// The seed law's parameters, `None` with the t10 law.
    pub fn seed(&self) -> Option<&SeedLaw> {
        match self {
            Self::Seed(s) => Some(s),
            Self::T10(_) => None,
        }
    }

    /// The shape in a zone compressed by ε whose strokes take the specific energy `ecs` (kWh/t):
    /// seed eq. 49 from ε ([`SeedLaw::shape`]), the t-family from `ecs`.
    pub fn shape_at(&self, epsilon: f64, ecs: f64) -> Result<BreakageShape, ValidationError> {
        match self {
            Self::Seed(s) => s.shape(epsilon),
            Self::T10(law) => Ok(BreakageShape::TFamily { t: t_family_at(law.t10(ecs)) }),
        }
    }
}

impl SeedLaw {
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
        Ok(BreakageShape::Seed { m, kappa })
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
        match *self {
            BreakageShape::Seed { m, kappa } => {
                let big_x = (x / x_min).log2() / (y / x_min).log2();
                (1.0 - kappa) * big_x.powf(m) + kappa * big_x
            }
            BreakageShape::TFamily { t } => t_family_cumulative(&t, x / y),
        }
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

/// `B(r y; y)` from the t-family values `t` at `r = 1/n` (MODEL.md §6): log–log linear between
/// the sizes (a power law per interval), the end intervals' power laws beyond them, capped at 1.
/// Zero when t75 is (all t_n are then 0: at t10 = 0 nothing passes, the fragments stay).
fn t_family_cumulative(t: &[f64; 6], r: f64) -> f64 {
    if t[0] <= 0.0 || r <= 0.0 {
        return 0.0;
    }
    let ln_r: Vec<f64> = T_FAMILY_SIZES.iter().map(|n| -n.ln()).collect();
    let ln = r.ln();
    // The interval [ln_r[k], ln_r[k+1]] holding ln r, or the end one it extends.
    let k = ln_r.iter().rposition(|&l| l <= ln).unwrap_or(0).min(ln_r.len() - 2);
    let slope = (t[k + 1] / t[k]).ln() / (ln_r[k + 1] - ln_r[k]);
    (t[k] * (slope * (ln - ln_r[k])).exp()).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Telescoping sums of a few dozen terms in [0, 1].
    const COLUMN_SUM: f64 = 1e-14;

    #[test]
    fn default_shape_is_valid_on_the_calibrated_range() {
        let b = SeedLaw::default();
        for eps in [0.05, 0.1, 0.2, 0.3] {
            assert!(b.shape(eps).is_ok(), "ε = {eps}");
        }
        // κ = 0.152 − 0.505 ε < 0 beyond ε ≈ 0.301.
        assert_eq!(b.shape(0.35).unwrap_err().field, "compression_ratio");
        let m_bad = SeedLaw { a1: 1.0, a2: -5.0, a3: 0.1, a4: 0.0 };
        assert!(m_bad.shape(0.2).unwrap_err().reason.contains("exponent"));
    }

    #[test]
    fn columns_sum_to_one_and_are_non_negative() {
        let c = SizeClasses::new(&[0.1, 0.07, 0.05, 0.03, 0.02, 0.01], None).unwrap();
        let b = SeedLaw::default().shape(0.2).unwrap().matrix(&c);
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
        let s = BreakageShape::Seed { m: 2.0, kappa: 0.25 };
        // x_min = 1, y = 16, x = 4: X = 2/4 = 0.5, B = 0.75·0.25 + 0.25·0.5.
        assert!((s.cumulative(4.0, 16.0, 1.0) - (0.75 * 0.25 + 0.125)).abs() < 1e-15);
        assert_eq!(s.cumulative(16.0, 16.0, 1.0), 1.0);
        assert_eq!(s.cumulative(1.0, 16.0, 1.0), 0.0);
    }

    #[test]
    fn t_family_rows_are_reproduced_and_interpolated() {
        // The table's rows at their t10 (fractions), and the t10 column is t10 itself.
        let t = t_family_at(0.2);
        let row = [5.2, 6.7, 10.5, 20.0, 49.3, 81.4];
        for (a, b) in t.iter().zip(row) {
            assert!((a - b / 100.0).abs() < 1e-15, "{a} vs {b}");
        }
        // Halfway between rows 10 and 20: the mean; between 0 and 10: proportional to t10.
        let (a, b, mid) = (t_family_at(0.1), t_family_at(0.2), t_family_at(0.15));
        let near0 = t_family_at(0.01);
        for i in 0..6 {
            assert!((mid[i] - 0.5 * (a[i] + b[i])).abs() < 1e-15);
            assert!((near0[i] - 0.1 * a[i]).abs() < 1e-15);
        }
        assert!(t_family_at(0.0).iter().all(|&x| x == 0.0));
        // Extrapolated past 30 %: capped at 1 and non-decreasing towards coarse sizes.
        let high = t_family_at(0.9);
        assert!(high.windows(2).all(|w| w[0] <= w[1]) && high[5] == 1.0);
    }

    #[test]
    fn t_family_cumulative_passes_the_nodes_and_vanishes_at_zero_energy() {
        let law = T10Law::new(0.5, 1.2).unwrap();
        let ecs = 0.4;
        let t10 = law.t10(ecs);
        assert!((t10 - 0.5 * (1.0 - (-0.48f64).exp())).abs() < 1e-15);
        let shape = Breakage::t10(0.5, 1.2).unwrap().shape_at(0.0, ecs).unwrap();
        let y = 1.0;
        let x_min = 1e-4;
        let tn = t_family_at(t10);
        for (n, want) in T_FAMILY_SIZES.iter().zip(tn) {
            let got = shape.cumulative(y / n, y, x_min);
            assert!((got - want).abs() < 1e-12 * want.max(1e-300), "n = {n}: {got} vs {want}");
        }
        // No energy: nothing passes below the parent (the column is the identity).
        let none = Breakage::t10(0.5, 1.2).unwrap().shape_at(0.0, 0.0).unwrap();
        assert_eq!(none.cumulative(0.9, 1.0, x_min), 0.0);
        let c = SizeClasses::new(&[0.1, 0.07, 0.05, 0.03, 0.02, 0.01], None).unwrap();
        let m = shape.matrix(&c);
        for j in 0..c.len() {
            assert!((m.column(j).sum() - 1.0).abs() < COLUMN_SUM && m.column(j).iter().all(|&v| v >= 0.0));
        }
        assert_eq!(T10Law::new(1.5, 1.0).unwrap_err().field, "a");
        assert_eq!(Breakage::t10(0.5, 0.0).unwrap_err().field, "t10.b");
    }
}
