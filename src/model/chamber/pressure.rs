//! Bed pressure and crushing energy of a compressed zone (MODEL.md §7, seed eq. 46 and 53).

use crate::model::validation::{finite, non_negative, ValidationError};

/// Default linear pressure coefficient k1 (Pa). MODEL.md §7: a placeholder, calibrate.
pub const DEFAULT_K1: f64 = 0.0;
/// Default quadratic pressure coefficient k2 (Pa), sized to a Bond-law energy. Placeholder.
pub const DEFAULT_K2: f64 = 2.5e8;
/// Default spread sensitivity kσ (dimensionless). Placeholder.
pub const DEFAULT_K_SIGMA: f64 = 0.0;

/// `p(ε, σ) = (k1 ε + k2 ε²)(1 + kσ σ)`: pressure of a particle bed compressed by the
/// compression ratio ε (dimensionless) with size spread σ (seed eq. 50).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureLaw {
    /// k1 (Pa).
    pub k1: f64,
    /// k2 (Pa).
    pub k2: f64,
    /// kσ (dimensionless).
    pub k_sigma: f64,
}

impl Default for PressureLaw {
    fn default() -> Self {
        Self { k1: DEFAULT_K1, k2: DEFAULT_K2, k_sigma: DEFAULT_K_SIGMA }
    }
}

impl PressureLaw {
    /// A physical law never pulls: k1, k2 ≥ 0 and 1 + kσ σ ≥ 0 for the spreads met (σ ≥ 0,
    /// so kσ ≥ 0 suffices and is required).
    pub fn new(k1: f64, k2: f64, k_sigma: f64) -> Result<Self, ValidationError> {
        non_negative("k1", k1)?;
        non_negative("k2", k2)?;
        finite("k_sigma", k_sigma)?;
        non_negative("k_sigma", k_sigma)?;
        Ok(Self { k1, k2, k_sigma })
    }

    /// Bed pressure p(ε, σ) (Pa); zero for ε ≤ 0 (an opening gap does not load the bed).
    pub fn pressure(&self, epsilon: f64, sigma: f64) -> f64 {
        if epsilon <= 0.0 {
            return 0.0;
        }
        (self.k1 * epsilon + self.k2 * epsilon * epsilon) * (1.0 + self.k_sigma * sigma)
    }

    /// `∫_0^ε p(e, σ) de = (k1 ε²/2 + k2 ε³/3)(1 + kσ σ)` (J/m³): the work per unit bed volume.
    pub fn energy_density(&self, epsilon: f64, sigma: f64) -> f64 {
        if epsilon <= 0.0 {
            return 0.0;
        }
        (self.k1 * epsilon.powi(2) / 2.0 + self.k2 * epsilon.powi(3) / 3.0) * (1.0 + self.k_sigma * sigma)
    }

    /// Energy one zone absorbs per cycle, `E1_k = A_k b_k ∫_0^{ε_k} p dε` (J) (MODEL.md §7):
    /// liner area `area` (m²), bed height (open gap) `bed_height` (m).
    pub fn zone_energy(&self, area: f64, bed_height: f64, epsilon: f64, sigma: f64) -> f64 {
        area * bed_height * self.energy_density(epsilon, sigma)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_density_is_the_integral_of_pressure() {
        let law = PressureLaw::new(3.0e6, 2.5e8, 0.4).unwrap();
        let (eps, sigma, n) = (0.23, 0.7, 20_000);
        // Midpoint rule: error O(h²) ≈ 1e-10 relative here.
        let h = eps / n as f64;
        let numeric: f64 = (0..n).map(|k| law.pressure((k as f64 + 0.5) * h, sigma) * h).sum();
        assert!((numeric - law.energy_density(eps, sigma)).abs() < 1e-8 * law.energy_density(eps, sigma));
    }

    #[test]
    fn no_compression_no_pressure() {
        let law = PressureLaw::default();
        assert_eq!(law.pressure(-0.1, 0.5), 0.0);
        assert_eq!(law.zone_energy(1.0, 0.02, 0.0, 0.5), 0.0);
    }
}
