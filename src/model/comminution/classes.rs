//! Size classes on a sieve series, mass distributions over them, P80-style quantiles and the
//! spread (MODEL.md §6, seed eq. 50).
//!
//! Conventions are the mineral-processing ones: sieves (apertures, m) in strictly descending
//! order `x_1 > … > x_N`; class j (1..N) is the mass *retained* on sieve j (between `x_j` and
//! `x_{j−1}`); class N+1 is the pan. Cumulative passing at sieve j is `Σ_{k>j} c_k`.

use nalgebra::DVector;

use crate::model::validation::{finite_slice, positive, ValidationError};

/// Most sieves a series may have (N). 200 sieves span a ratio of 2^100 in a √2 series, far more
/// than any real sieve stack; the bound keeps the (N+1)² breakage matrices small.
pub const MAX_SIEVES: usize = 200;

/// How far the mass fractions may sum from 1 before the input is refused (0.1 %, i.e. the
/// rounding of laboratory screen analyses reported to one decimal of a percent). Within it the
/// fractions are renormalised to sum exactly 1.
pub const SUM_TOLERANCE: f64 = 1e-3;

/// The class boundaries `x_0 > x_1 > … > x_N` (m), `x_0 = √2 x_1` unless a top size is given.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeClasses {
    /// `x_0, x_1, …, x_N` (m), strictly descending.
    bounds: Vec<f64>,
}

impl SizeClasses {
    /// Sieves `x_1 > … > x_N` (m), 1 ≤ N ≤ [`MAX_SIEVES`], and an optional top size `x_0 > x_1`.
    /// Field paths: `sieves[i]`, `top_size`.
    pub fn new(sieves: &[f64], top_size: Option<f64>) -> Result<Self, ValidationError> {
        if sieves.is_empty() || sieves.len() > MAX_SIEVES {
            return Err(ValidationError::new(
                "sieves",
                format!("give between 1 and {MAX_SIEVES} sieves, got {}", sieves.len()),
            ));
        }
        finite_slice("sieves", sieves)?;
        for (i, pair) in sieves.windows(2).enumerate() {
            if pair[1] >= pair[0] {
                return Err(ValidationError::new(
                    format!("sieves[{}]", i + 1),
                    format!("sieves must be strictly descending (coarsest first): {} m follows {} m", pair[1], pair[0]),
                ));
            }
        }
        let finest = sieves[sieves.len() - 1];
        if finest <= 0.0 {
            return Err(ValidationError::new(
                format!("sieves[{}]", sieves.len() - 1),
                format!("sieve apertures must be > 0 m, got {finest}"),
            ));
        }
        let first = sieves[0];
        let top = match top_size {
            Some(t) => {
                positive("top_size", t)?;
                if t <= first {
                    return Err(ValidationError::new(
                        "top_size",
                        format!("the top size must exceed the coarsest sieve {first} m, got {t} m"),
                    ));
                }
                t
            }
            // MODEL.md §6: x_0 = √2 x_1.
            None => std::f64::consts::SQRT_2 * first,
        };
        let mut bounds = Vec::with_capacity(sieves.len() + 1);
        bounds.push(top);
        bounds.extend_from_slice(sieves);
        Ok(Self { bounds })
    }

    /// Number of sieves N.
    pub fn sieve_count(&self) -> usize {
        self.bounds.len() - 1
    }

    /// Number of classes N+1 (the sieves and the pan).
    pub fn len(&self) -> usize {
        self.bounds.len()
    }

    /// Always false: a series has at least one sieve, hence two classes.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The sieves `x_1 … x_N` (m).
    pub fn sieves(&self) -> &[f64] {
        &self.bounds[1..]
    }

    /// Class boundaries `x_0 … x_N` (m).
    pub fn bounds(&self) -> &[f64] {
        &self.bounds
    }

    /// Top size `x_0` (m).
    pub fn top(&self) -> f64 {
        self.bounds[0]
    }

    /// Finest sieve `x_N` (m).
    pub fn finest(&self) -> f64 {
        self.bounds[self.bounds.len() - 1]
    }

    /// Smallest particle size of the model, `x_min = x_N / 2` (m): the pan's representative size
    /// and the lower end of the breakage law (MODEL.md §6).
    pub fn x_min(&self) -> f64 {
        self.finest() / 2.0
    }

    /// Representative sizes (m): `d_j = √(x_j x_{j−1})` for the N sieve classes, `x_N / 2` for
    /// the pan (MODEL.md §6).
    pub fn representative_sizes(&self) -> DVector<f64> {
        let n = self.sieve_count();
        DVector::from_fn(n + 1, |j, _| if j < n { (self.bounds[j] * self.bounds[j + 1]).sqrt() } else { self.x_min() })
    }
}

/// Whether fractions are given as mass fractions (sum 1) or percentages (sum 100).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum FractionUnit {
    #[default]
    Fraction,
    Percent,
}

impl FractionUnit {
    fn scale(self) -> f64 {
        match self {
            FractionUnit::Fraction => 1.0,
            FractionUnit::Percent => 0.01,
        }
    }
}

/// A size quantile such as P80 (m), with whether it fell below the finest sieve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantile {
    /// The size (m) through which the asked fraction passes.
    pub size: f64,
    /// True when the fraction passes the finest sieve already, so the size lies in the pan and
    /// was interpolated towards `x_min = x_N / 2`, where the model puts zero passing (the
    /// breakage law has `B(x_min) = 0`). Add finer sieves to resolve it.
    pub in_pan: bool,
}

/// Mass fractions over the N+1 classes of a [`SizeClasses`], non-negative and summing to 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Distribution {
    retained: DVector<f64>,
}

impl Distribution {
    /// From the fractions retained on each sieve then the pan (N+1 values). Field paths are
    /// `retained` and `retained[i]`. Within [`SUM_TOLERANCE`] of 1 (or 100 %) the fractions are
    /// renormalised to sum 1.
    pub fn from_retained(classes: &SizeClasses, retained: &[f64], unit: FractionUnit) -> Result<Self, ValidationError> {
        if retained.len() != classes.len() {
            return Err(ValidationError::new(
                "retained",
                format!("give {} fractions (one per sieve, then the pan), got {}", classes.len(), retained.len()),
            ));
        }
        finite_slice("retained", retained)?;
        if let Some(i) = retained.iter().position(|&c| c < 0.0) {
            return Err(ValidationError::new(
                format!("retained[{i}]"),
                format!("mass fractions must be ≥ 0, got {}", retained[i]),
            ));
        }
        let scale = unit.scale();
        let sum: f64 = retained.iter().sum::<f64>() * scale;
        if (sum - 1.0).abs() > SUM_TOLERANCE {
            let (shown, full) = match unit {
                FractionUnit::Fraction => (sum, "1"),
                FractionUnit::Percent => (sum * 100.0, "100 %"),
            };
            return Err(ValidationError::new(
                "retained",
                format!(
                    "fractions must sum to {full} (within {SUM_TOLERANCE} as a mass fraction), they sum to {shown}"
                ),
            ));
        }
        Ok(Self { retained: DVector::from_iterator(retained.len(), retained.iter().map(|c| c * scale / sum)) })
    }

    /// From the cumulative fraction passing each sieve (N values, in [0, 1] or [0, 100] %,
    /// non-increasing from the coarsest sieve). All material above `x_1` counts as retained on
    /// `x_1`. Field paths `passing`, `passing[i]`.
    pub fn from_passing(classes: &SizeClasses, passing: &[f64], unit: FractionUnit) -> Result<Self, ValidationError> {
        let n = classes.sieve_count();
        if passing.len() != n {
            return Err(ValidationError::new(
                "passing",
                format!("give {n} cumulative passing values (one per sieve), got {}", passing.len()),
            ));
        }
        finite_slice("passing", passing)?;
        let scale = unit.scale();
        let full = 1.0 / scale;
        let mut previous = full;
        for (i, &p) in passing.iter().enumerate() {
            if !(0.0..=full).contains(&p) {
                return Err(ValidationError::new(
                    format!("passing[{i}]"),
                    format!("cumulative passing must lie in [0, {full}], got {p}"),
                ));
            }
            if p > previous {
                return Err(ValidationError::new(
                    format!("passing[{i}]"),
                    format!("cumulative passing cannot increase on a finer sieve: {p} after {previous}"),
                ));
            }
            previous = p;
        }
        // c_1 = 1 − P_1, c_j = P_{j−1} − P_j, pan c_{N+1} = P_N (MODEL.md §6).
        let mut retained = DVector::zeros(n + 1);
        let mut above = 1.0;
        for (j, &p) in passing.iter().enumerate() {
            retained[j] = above - p * scale;
            above = p * scale;
        }
        retained[n] = above;
        Ok(Self { retained })
    }

    /// Wrap a vector the caller guarantees to be a distribution over `len` classes (non-negative,
    /// summing to 1 up to rounding): used for the zone outputs, which conserve mass.
    pub(crate) fn from_vector(retained: DVector<f64>) -> Self {
        Self { retained }
    }

    /// Mass fractions retained per class, pan last.
    pub fn retained(&self) -> &DVector<f64> {
        &self.retained
    }

    /// Total mass fraction (1 up to rounding).
    pub fn total(&self) -> f64 {
        self.retained.sum()
    }

    /// Cumulative fraction passing each sieve, `Σ_{k>j} c_k` (N values).
    pub fn passing(&self) -> Vec<f64> {
        let n = self.retained.len() - 1;
        let mut out = vec![0.0; n];
        let mut below = self.retained[n];
        for j in (0..n).rev() {
            out[j] = below;
            below += self.retained[j];
        }
        out
    }

    /// The size through which the fraction `q` ∈ (0, 1) passes (q = 0.8: P80/F80), linear in
    /// log(size) between the points (x_j, passing) (MODEL.md §6). The curve runs from
    /// (x_0, 1) down to (x_min, 0); the smallest size whose interpolated passing reaches q is
    /// returned, so plateaus resolve to their fine end.
    pub fn quantile(&self, classes: &SizeClasses, q: f64) -> Quantile {
        let passing = self.passing();
        // Points from fine to coarse: (x_min, 0), (x_N, P_N), …, (x_1, P_1), (x_0, 1).
        let mut points: Vec<(f64, f64)> = Vec::with_capacity(passing.len() + 2);
        points.push((classes.x_min(), 0.0));
        points.extend(classes.sieves().iter().zip(&passing).rev().map(|(&x, &p)| (x, p)));
        points.push((classes.top(), 1.0));
        let q = q.clamp(f64::MIN_POSITIVE, 1.0);
        for (k, pair) in points.windows(2).enumerate() {
            let ((x_lo, p_lo), (x_hi, p_hi)) = (pair[0], pair[1]);
            // p_hi ≥ q > p_lo guarantees a non-zero denominator.
            if p_hi >= q && q > p_lo {
                let t = (q - p_lo) / (p_hi - p_lo);
                let size = (x_lo.ln() + t * (x_hi.ln() - x_lo.ln())).exp();
                return Quantile { size, in_pan: k == 0 };
            }
        }
        // Unreachable for q ∈ (0, 1]: the last point has passing 1 and the first 0.
        Quantile { size: classes.top(), in_pan: false }
    }

    /// Size spread `σ = √(Σ c_j (d_j − d̄)²) / d̄`, `d̄ = Σ c_j d_j` (seed eq. 50, MODEL.md §6).
    pub fn spread(&self, classes: &SizeClasses) -> f64 {
        let d = classes.representative_sizes();
        let mean = self.retained.dot(&d);
        let variance: f64 = self.retained.iter().zip(d.iter()).map(|(c, di)| c * (di - mean).powi(2)).sum();
        variance.sqrt() / mean
    }

    /// Mass-weighted mean representative size `d̄ = Σ c_j d_j` (m).
    pub fn mean_size(&self, classes: &SizeClasses) -> f64 {
        self.retained.dot(&classes.representative_sizes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rounding of a handful of additions of numbers of order 1.
    const EXACT: f64 = 1e-14;

    fn classes() -> SizeClasses {
        SizeClasses::new(&[0.04, 0.02, 0.01], None).unwrap()
    }

    #[test]
    fn bounds_and_representative_sizes() {
        let c = classes();
        assert!((c.top() - 0.04 * 2f64.sqrt()).abs() < EXACT);
        let d = c.representative_sizes();
        assert!((d[0] - (0.04 * 0.04 * 2f64.sqrt()).sqrt()).abs() < EXACT);
        assert!((d[1] - (0.04f64 * 0.02).sqrt()).abs() < EXACT);
        assert!((d[3] - 0.005).abs() < EXACT);
        assert_eq!(c.x_min(), 0.005);
        assert_eq!(SizeClasses::new(&[0.04, 0.02], Some(0.1)).unwrap().top(), 0.1);
    }

    #[test]
    fn bad_sieves_name_the_field() {
        assert_eq!(SizeClasses::new(&[0.02, 0.04], None).unwrap_err().field, "sieves[1]");
        assert_eq!(SizeClasses::new(&[0.02, 0.02], None).unwrap_err().field, "sieves[1]");
        assert_eq!(SizeClasses::new(&[0.02, -0.01], None).unwrap_err().field, "sieves[1]");
        assert_eq!(SizeClasses::new(&[], None).unwrap_err().field, "sieves");
        assert_eq!(SizeClasses::new(&[0.02], Some(0.01)).unwrap_err().field, "top_size");
    }

    #[test]
    fn retained_and_passing_are_inverse() {
        let c = classes();
        let d = Distribution::from_retained(&c, &[10.0, 20.0, 30.0, 40.0], FractionUnit::Percent).unwrap();
        let p = d.passing();
        assert!((p[0] - 0.9).abs() < EXACT && (p[1] - 0.7).abs() < EXACT && (p[2] - 0.4).abs() < EXACT);
        let back = Distribution::from_passing(&c, &p, FractionUnit::Fraction).unwrap();
        assert!((back.retained() - d.retained()).amax() < EXACT);
    }

    #[test]
    fn bad_fractions_name_the_field() {
        let c = classes();
        let u = FractionUnit::Fraction;
        assert_eq!(Distribution::from_retained(&c, &[0.5, 0.5, 0.1, -0.1], u).unwrap_err().field, "retained[3]");
        assert_eq!(Distribution::from_retained(&c, &[0.5, 0.5, 0.1, 0.1], u).unwrap_err().field, "retained");
        assert_eq!(Distribution::from_retained(&c, &[0.5, 0.5], u).unwrap_err().field, "retained");
        assert_eq!(Distribution::from_passing(&c, &[0.5, 0.6, 0.1], u).unwrap_err().field, "passing[1]");
        assert_eq!(Distribution::from_passing(&c, &[1.5, 0.6, 0.1], u).unwrap_err().field, "passing[0]");
        // Percent given as fractions by mistake sums to 1 %, far outside the tolerance.
        let err = Distribution::from_retained(&c, &[0.1, 0.2, 0.3, 0.4], FractionUnit::Percent).unwrap_err();
        assert_eq!(err.field, "retained");
    }

    #[test]
    fn quantile_interpolates_in_log_size() {
        let c = classes();
        // Passing 0.9, 0.5, 0.3 at 40, 20, 10 mm.
        let d = Distribution::from_passing(&c, &[0.9, 0.5, 0.3], FractionUnit::Fraction).unwrap();
        let p80 = d.quantile(&c, 0.8);
        // Between 20 mm (0.5) and 40 mm (0.9): t = 0.75 of the log interval.
        let expected = (0.02f64.ln() + 0.75 * (0.04f64.ln() - 0.02f64.ln())).exp();
        assert!((p80.size - expected).abs() < 1e-15 && !p80.in_pan);
        // At a sieve exactly.
        assert!((d.quantile(&c, 0.5).size - 0.02).abs() < 1e-15);
        // Below the finest sieve: interpolated towards x_min with zero passing.
        let p10 = d.quantile(&c, 0.1);
        assert!(p10.in_pan && p10.size > c.x_min() && p10.size < 0.01);
    }

    #[test]
    fn spread_of_a_single_class_is_zero() {
        let c = classes();
        let d = Distribution::from_retained(&c, &[0.0, 1.0, 0.0, 0.0], FractionUnit::Fraction).unwrap();
        assert!(d.spread(&c).abs() < EXACT);
        // Two equal masses at d1, d2: σ = |d1 − d2| / (d1 + d2).
        let e = Distribution::from_retained(&c, &[0.0, 0.5, 0.5, 0.0], FractionUnit::Fraction).unwrap();
        let s = c.representative_sizes();
        assert!((e.spread(&c) - (s[1] - s[2]).abs() / (s[1] + s[2])).abs() < EXACT);
    }
}
