//! Size-distribution laws and the √2 sieve series (MODEL.md §6).
//!
//! - Rosin–Rammler: passing `P(x) = 1 − exp(−(x/d63)^n)`, d63 the size 63.2 % passes.
//! - Gates–Gaudin–Schuhmann: passing `P(x) = (x/x_top)^m` below the top size, 1 above it.
//!
//! A law is sampled at the sieves; the mass above the coarsest sieve is retained on it.

use super::classes::{Distribution, FractionUnit, SizeClasses, MAX_SIEVES};
use crate::model::validation::{positive, ValidationError};

/// A √2 sieve series from `largest` down to no finer than `smallest` (m): `x_j = largest / √2^(j−1)`.
/// A sieve within 1e-9 (relative) of `smallest` is kept, so `smallest` = `largest / 2^k` is
/// included despite rounding. Field paths `largest`, `smallest`.
pub fn sqrt2_series(largest: f64, smallest: f64) -> Result<Vec<f64>, ValidationError> {
    positive("largest", largest)?;
    positive("smallest", smallest)?;
    if smallest > largest {
        return Err(ValidationError::new(
            "smallest",
            format!("the smallest sieve must not exceed the largest {largest} m, got {smallest} m"),
        ));
    }
    // Sieves k = 0.. with largest · 2^(−k/2) ≥ smallest (1 − 1e-9).
    let steps = 2.0 * (largest / smallest).log2() + 1e-9;
    let count = steps.floor() + 1.0;
    if count > MAX_SIEVES as f64 {
        return Err(ValidationError::new(
            "smallest",
            format!("a √2 series from {largest} m to {smallest} m has {count} sieves, more than {MAX_SIEVES}"),
        ));
    }
    Ok((0..count as usize).map(|k| largest * 0.5f64.powf(k as f64 / 2.0)).collect())
}

/// A size-distribution law given by two parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SizeLaw {
    /// Rosin–Rammler: `d63` (m) and exponent n.
    RosinRammler { d63: f64, exponent: f64 },
    /// Gates–Gaudin–Schuhmann: top size (m) and exponent m.
    GatesGaudinSchuhmann { top_size: f64, exponent: f64 },
}

impl SizeLaw {
    /// Rosin–Rammler; field paths `d63`, `exponent`.
    pub fn rosin_rammler(d63: f64, exponent: f64) -> Result<Self, ValidationError> {
        positive("d63", d63)?;
        positive("exponent", exponent)?;
        Ok(SizeLaw::RosinRammler { d63, exponent })
    }

    /// Gates–Gaudin–Schuhmann; field paths `top_size`, `exponent`.
    pub fn gates_gaudin_schuhmann(top_size: f64, exponent: f64) -> Result<Self, ValidationError> {
        positive("top_size", top_size)?;
        positive("exponent", exponent)?;
        Ok(SizeLaw::GatesGaudinSchuhmann { top_size, exponent })
    }

    /// Cumulative mass fraction passing size `x` (m).
    pub fn passing(&self, x: f64) -> f64 {
        match *self {
            SizeLaw::RosinRammler { d63, exponent } => 1.0 - (-(x / d63).powf(exponent)).exp(),
            SizeLaw::GatesGaudinSchuhmann { top_size, exponent } => (x / top_size).min(1.0).powf(exponent),
        }
    }

    /// The law sampled at the sieves of `classes`.
    pub fn sample(&self, classes: &SizeClasses) -> Result<Distribution, ValidationError> {
        let passing: Vec<f64> = classes.sieves().iter().map(|&x| self.passing(x)).collect();
        Distribution::from_passing(classes, &passing, FractionUnit::Fraction)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt2_series_spans_the_range() {
        let s = sqrt2_series(0.1, 0.0125).unwrap();
        assert_eq!(s.len(), 7);
        assert!((s[6] - 0.0125).abs() < 1e-15);
        assert!((s[1] - 0.1 / 2f64.sqrt()).abs() < 1e-15);
        assert!(sqrt2_series(0.1, 0.2).is_err());
        assert_eq!(sqrt2_series(1.0, 1e-40).unwrap_err().field, "smallest");
    }

    #[test]
    fn laws_hit_their_defining_points() {
        let rr = SizeLaw::rosin_rammler(0.04, 1.3).unwrap();
        assert!((rr.passing(0.04) - (1.0 - (-1f64).exp())).abs() < 1e-15);
        let ggs = SizeLaw::gates_gaudin_schuhmann(0.05, 0.8).unwrap();
        assert_eq!(ggs.passing(0.05), 1.0);
        assert_eq!(ggs.passing(0.2), 1.0);
        assert!((ggs.passing(0.025) - 0.5f64.powf(0.8)).abs() < 1e-15);
        assert_eq!(SizeLaw::rosin_rammler(0.0, 1.0).unwrap_err().field, "d63");
    }
}
