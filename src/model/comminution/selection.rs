//! Selection function: the probability that a particle of a class is broken in a zone
//! (MODEL.md §6, seed eq. 48). King/Whiten ramp on the zone's closed gap g_c:
//! `K1 = α1 g_c`, `K2 = α2 g_c`; `s = 0` for `d ≤ K1`, `1` for `d ≥ K2`, else
//! `1 − ((K2 − d)/(K2 − K1))^K3`.

use nalgebra::DVector;

use super::classes::SizeClasses;
use crate::model::validation::{non_negative, positive, ValidationError};

/// Default α1 (dimensionless): below `α1 g_c` nothing breaks. King (2001), *Modeling and
/// Simulation of Mineral Processing Systems*, ch. 5 (Whiten crusher classification function);
/// Dyssol and PrOMMiS use the same defaults.
pub const DEFAULT_ALPHA1: f64 = 0.6;
/// Default α2 (dimensionless): above `α2 g_c` everything breaks. King (2001).
pub const DEFAULT_ALPHA2: f64 = 2.0;
/// Default ramp exponent K3 (dimensionless). King (2001).
pub const DEFAULT_K3: f64 = 2.3;

/// The King/Whiten selection ramp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    pub alpha1: f64,
    pub alpha2: f64,
    pub k3: f64,
}

impl Default for Selection {
    fn default() -> Self {
        Self { alpha1: DEFAULT_ALPHA1, alpha2: DEFAULT_ALPHA2, k3: DEFAULT_K3 }
    }
}

impl Selection {
    /// `0 ≤ α1 < α2`, `K3 > 0`. Field paths `alpha1`, `alpha2`, `k3`.
    pub fn new(alpha1: f64, alpha2: f64, k3: f64) -> Result<Self, ValidationError> {
        non_negative("alpha1", alpha1)?;
        positive("alpha2", alpha2)?;
        positive("k3", k3)?;
        if alpha2 <= alpha1 {
            return Err(ValidationError::new("alpha2", format!("alpha2 must exceed alpha1 = {alpha1}, got {alpha2}")));
        }
        Ok(Self { alpha1, alpha2, k3 })
    }

    /// Probability in [0, 1] that a particle of size `d` (m) breaks at closed gap `closed_gap` (m).
    pub fn probability(&self, d: f64, closed_gap: f64) -> f64 {
        let (k1, k2) = (self.alpha1 * closed_gap, self.alpha2 * closed_gap);
        if d <= k1 {
            0.0
        } else if d >= k2 {
            1.0
        } else {
            1.0 - ((k2 - d) / (k2 - k1)).powf(self.k3)
        }
    }

    /// Diagonal of `S_k` over the classes: the ramp at each representative size, 0 for the pan
    /// (which never breaks) and everywhere in a zone with ε ≤ 0 (not compressed).
    pub fn diagonal(&self, classes: &SizeClasses, closed_gap: f64, compression_ratio: f64) -> DVector<f64> {
        let n = classes.sieve_count();
        let d = classes.representative_sizes();
        DVector::from_fn(n + 1, |j, _| {
            if compression_ratio <= 0.0 || j == n {
                0.0
            } else {
                self.probability(d[j], closed_gap)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_ends_and_interior() {
        let s = Selection::default();
        let g = 0.01;
        assert_eq!(s.probability(0.006, g), 0.0);
        assert_eq!(s.probability(0.02, g), 1.0);
        // Midway: 1 − 0.5^K3.
        assert!((s.probability(0.013, g) - (1.0 - 0.5f64.powf(2.3))).abs() < 1e-15);
        assert_eq!(Selection::new(0.6, 0.5, 2.3).unwrap_err().field, "alpha2");
        assert_eq!(Selection::new(0.6, 2.0, 0.0).unwrap_err().field, "k3");
    }

    #[test]
    fn pan_and_uncompressed_zones_select_nothing() {
        let c = SizeClasses::new(&[0.1, 0.05, 0.025], None).unwrap();
        let s = Selection::default();
        let tiny_gap = 1e-6;
        let d = s.diagonal(&c, tiny_gap, 0.2);
        assert_eq!(d[3], 0.0);
        assert!(d.iter().take(3).all(|&x| x == 1.0));
        assert!(s.diagonal(&c, tiny_gap, 0.0).iter().all(|&x| x == 0.0));
    }
}
