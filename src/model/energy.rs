//! Actuator power and the no-load energy of a cycle (MODEL.md §5, seed eq. 52–53).
//!
//! Quadrature: the trapezoid rule on the sample grid. Only intervals whose two end samples
//! both carry forces are integrated (samples above the Jacobian condition bound carry none);
//! the caller reports the excluded time.

use super::design::LEG_COUNT;
use super::validation::{finite, ValidationError};

/// Check a regeneration efficiency η ∈ [0, 1] (dimensionless): the share of the power an
/// actuator absorbs (`P_i < 0`) that is recovered.
pub fn regeneration_efficiency(eta: f64) -> Result<f64, ValidationError> {
    finite("regeneration_efficiency", eta)?;
    if (0.0..=1.0).contains(&eta) {
        Ok(eta)
    } else {
        Err(ValidationError::new("regeneration_efficiency", format!("must be in [0, 1], got {eta}")))
    }
}

/// The actuators' work over the analysed interval (J), MODEL.md §5: without a load (the
/// no-load energy E0 and its parts) or under one (the loaded energy of a crushing cycle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorEnergy {
    /// `∫ Σ P_i dt` (J): without load ≈ 0 over whole periods (the no-load system is conservative).
    pub net: f64,
    /// `E0_motoring = ∫ Σ max(P_i, 0) dt` (J): what actuators that cannot regenerate spend.
    pub motoring: f64,
    /// `∫ Σ max(−P_i, 0) dt` (J): what the actuators absorb; `net = motoring − braking`.
    pub braking: f64,
    /// What the actuators draw, `∫ Σ (P_i⁺ − η P_i⁻) dt = motoring − η·braking` (J): E0 without load.
    pub drawn: f64,
    /// η used for `drawn` (dimensionless).
    pub regeneration_efficiency: f64,
    /// Time actually integrated (s): the span minus intervals touching a sample without forces.
    pub integrated_time: f64,
}

/// No-load energies of the per-leg power columns `P_i(t_k)` (W) with efficiency η: one pass,
/// the trapezoid rule on every interval whose two end samples carry forces. A leg column
/// shorter than `t` counts as zero power past its end.
pub fn no_load_energy(t: &[f64], valid: &[bool], leg_power: &[Vec<f64>; LEG_COUNT], eta: f64) -> ActuatorEnergy {
    let mut integrator = EnergyIntegrator::default();
    integrator.add(t, valid, leg_power);
    integrator.finish(eta)
}

/// The trapezoid integrals of [`no_load_energy`] fed in consecutive pieces of the grid (the
/// interval between two pieces included): the same sums, in the same order, as one pass.
#[derive(Debug, Clone, Copy, Default)]
pub struct EnergyIntegrator {
    /// ∫ [Σ P_i, Σ max(P_i, 0), Σ max(−P_i, 0), 1] dt so far.
    integrals: [f64; 4],
    /// The last sample fed: its time, whether it carries forces, and its integrands.
    previous: Option<(f64, bool, [f64; 4])>,
}

impl EnergyIntegrator {
    /// Continue with the next samples of the grid (times `t`, in order, after those fed before).
    pub fn add(&mut self, t: &[f64], valid: &[bool], leg_power: &[Vec<f64>; LEG_COUNT]) {
        let n = t.len().min(valid.len());
        // Integrands at sample k: [Σ P_i, Σ max(P_i, 0), Σ max(−P_i, 0), 1].
        let integrands = |k: usize| {
            let mut y = [0.0, 0.0, 0.0, 1.0];
            for p in leg_power.iter().map(|p| p.get(k).copied().unwrap_or(0.0)) {
                y[0] += p;
                y[1] += p.max(0.0);
                y[2] += (-p).max(0.0);
            }
            y
        };
        for k in 0..n {
            let current = integrands(k);
            if let Some((t_previous, valid_previous, previous)) = self.previous {
                if valid_previous && valid[k] {
                    let half_step = 0.5 * (t[k] - t_previous);
                    for (integral, (a, b)) in self.integrals.iter_mut().zip(previous.iter().zip(&current)) {
                        *integral += half_step * (a + b);
                    }
                }
            }
            self.previous = Some((t[k], valid[k], current));
        }
    }

    /// The energies with regeneration efficiency η.
    pub fn finish(&self, eta: f64) -> ActuatorEnergy {
        let [net, motoring, braking, integrated_time] = self.integrals;
        ActuatorEnergy {
            net,
            motoring,
            braking,
            drawn: motoring - eta * braking,
            regeneration_efficiency: eta,
            integrated_time,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn trapezoid_is_exact_for_linear_and_skips_invalid_intervals() {
        let t: Vec<f64> = (0..11).map(|k| k as f64 * 0.1).collect();
        let mut p: [Vec<f64>; LEG_COUNT] = Default::default();
        p.iter_mut().for_each(|p| *p = vec![0.0; t.len()]);
        p[2] = t.iter().map(|t| 3.0 * t + 1.0).collect();
        let all = vec![true; t.len()];
        let e = no_load_energy(&t, &all, &p, 0.0);
        assert_relative_eq!(e.net, 2.5, epsilon = 1e-12);
        assert_relative_eq!(e.integrated_time, 1.0, epsilon = 1e-12);
        let mut gap = all.clone();
        gap[5] = false; // removes [0.4, 0.5] and [0.5, 0.6]
        let e = no_load_energy(&t, &gap, &p, 0.0);
        assert_relative_eq!(e.integrated_time, 0.8, epsilon = 1e-12);
        // ∫ (3t + 1) dt over [0, 0.4] ∪ [0.6, 1]: 0.64 + 1.36.
        assert_relative_eq!(e.net, 2.0, epsilon = 1e-12);
    }

    #[test]
    fn energies_split_into_motoring_and_braking() {
        // P_1 = sin(2πt) over one period: net 0, motoring = braking = 1/π.
        let n = 20_001;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
        let mut p: [Vec<f64>; LEG_COUNT] = Default::default();
        p[0] = t.iter().map(|x| (2.0 * std::f64::consts::PI * x).sin()).collect();
        let valid = vec![true; n];
        let e = no_load_energy(&t, &valid, &p, 0.25);
        // Trapezoid error on a smooth periodic integrand of |sin| is O(h²) at the kinks.
        const QUADRATURE_TOL: f64 = 1e-7;
        assert!(e.net.abs() < QUADRATURE_TOL);
        assert_relative_eq!(e.motoring, 1.0 / std::f64::consts::PI, epsilon = QUADRATURE_TOL);
        assert_relative_eq!(e.net, e.motoring - e.braking, epsilon = 1e-12);
        assert_relative_eq!(e.drawn, e.motoring - 0.25 * e.braking, epsilon = 1e-12);
    }

    #[test]
    fn energy_fed_in_pieces_equals_one_pass_bit_for_bit() {
        let n = 1001;
        let t: Vec<f64> = (0..n).map(|k| 0.3 + k as f64 * 1.7e-3).collect();
        let mut p: [Vec<f64>; LEG_COUNT] = Default::default();
        for (i, p) in p.iter_mut().enumerate() {
            *p = t.iter().map(|x| (x * (i + 2) as f64).sin() * 1e3).collect();
        }
        let valid: Vec<bool> = (0..n).map(|k| k % 97 != 13).collect();
        let whole = no_load_energy(&t, &valid, &p, 0.4);
        for cuts in [vec![1], vec![500], vec![13, 14, 700], vec![999, 1000]] {
            let mut integrator = EnergyIntegrator::default();
            let mut from = 0;
            for to in cuts.into_iter().chain([n]) {
                let piece: [Vec<f64>; LEG_COUNT] = std::array::from_fn(|i| p[i][from..to].to_vec());
                integrator.add(&t[from..to], &valid[from..to], &piece);
                from = to;
            }
            assert_eq!(integrator.finish(0.4), whole);
        }
    }

    #[test]
    fn efficiency_must_be_a_fraction() {
        assert!(regeneration_efficiency(0.0).is_ok() && regeneration_efficiency(1.0).is_ok());
        assert_eq!(regeneration_efficiency(1.5).unwrap_err().field, "regeneration_efficiency");
        assert!(regeneration_efficiency(f64::NAN).is_err());
    }
}
