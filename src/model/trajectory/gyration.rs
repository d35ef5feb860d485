//! Gyration trajectory (MODEL.md §2): the mantle axis tilted by the eccentric angle θ about a
//! pivot, precessing at ω — what a cone crusher's eccentric does.
//!
//! With the precession angle `φ = ωt + phase` and the spin angle `ψ = spin·t`:
//! `R(t) = Rz(φ) Ry(θ) Rz(−φ) Rz(ψ)`, `p(t) = pivot + R(t)(home − pivot)`.
//! `Rz(φ) Ry(θ) Rz(−φ)` is a rotation by θ about the horizontal axis `Rz(φ) e_y`: it tilts the
//! mantle axis `n = R e_z` to `(sin θ cos φ, sin θ sin φ, cos θ)` with no twist about it.
//! `Rz(ψ)` (body frame, applied first) is the twist about the mantle's own axis; in the
//! swing–twist decomposition `R = S·Rz(ψ)` the twist angle is exactly ψ, so `spin = 0` means
//! the mantle does not turn about its axis (the usual idealisation of a cone crusher whose
//! mantle is free to roll on the material).
//!
//! Analytic derivatives: `R = Rz(φ) Ry(θ) Rz(ψ − φ)` is a ZYZ product, so the base-frame angular
//! velocity is `ω_v = ω e_z + (spin − ω) n`, `ṅ = ω_v × n = ω e_z × n`, `ω̇_v = (spin − ω) ṅ`;
//! with `r = R(home − pivot)`: `ṗ = ω_v × r`, `p̈ = ω̇_v × r + ω_v × (ω_v × r)`.
//! The pose is reported as Euler ZYX like every source: `q_e` from R, `q̇_e = E⁻¹ ω_v`,
//! `q̈_e = E⁻¹ (ω̇_v − Ė q̇_e)` (MODEL.md §3, seed eq. 19), so the kinematics recover ω_v, ω̇_v.

use std::f64::consts::TAU;

use crate::model::math::{euler_rate_matrix_dot, euler_zyx_from_rotation, Mat3, Vec3, Vec6};
use crate::model::pose::PoseState;
use crate::model::validation::{finite, finite_slice, ValidationError};

/// Largest accepted eccentric angle (rad, 85°). The Euler pitch satisfies |β| ≤ θ, so `E(β, γ)`
/// stays invertible with `1/cos β ≤ 11.5`; real crushers use a few degrees.
pub const MAX_ECCENTRIC_ANGLE: f64 = 85.0 * std::f64::consts::PI / 180.0;

/// A precessing (gyrating) mantle.
#[derive(Debug, Clone, PartialEq)]
pub struct Gyration {
    /// Precession rate ω (rad/s); its sign is the sense of gyration about +Z.
    pub omega: f64,
    /// Eccentric angle θ between the mantle axis and the vertical (rad), 0 ≤ θ ≤ 85°.
    pub eccentric_angle: f64,
    /// Pivot point, base frame (m): the fixed point of the motion.
    pub pivot: Vec3,
    /// Position of O1 when the axis is vertical (m): `design.home`.
    pub home: Vec3,
    /// Offset of the precession angle: `φ = ωt + phase` (rad). At φ = 0 the axis leans towards +X.
    pub phase: f64,
    /// Twist rate of the mantle about its own axis (rad/s), default 0.
    pub spin: f64,
}

impl Gyration {
    /// The gyration if its numbers are finite and θ in [0, 85°]. Field paths: `omega`,
    /// `eccentric_angle`, `pivot`, `phase`, `spin` (home comes from the design).
    pub fn validated(self) -> Result<Self, ValidationError> {
        let Self { omega, eccentric_angle, pivot, phase, spin, .. } = self;
        finite("omega", omega)?;
        finite("eccentric_angle", eccentric_angle)?;
        if !(0.0..=MAX_ECCENTRIC_ANGLE).contains(&eccentric_angle) {
            return Err(ValidationError::new(
                "eccentric_angle",
                format!("must be between 0 and {MAX_ECCENTRIC_ANGLE:.4} rad (85°), got {eccentric_angle} rad"),
            ));
        }
        finite_slice("pivot", pivot.as_slice())?;
        finite("phase", phase)?;
        finite("spin", spin)?;
        Ok(self)
    }

    /// Rotation, angular velocity and angular acceleration (base frame) at `t`.
    pub fn rotation_state(&self, t: f64) -> (Mat3, Vec3, Vec3) {
        let phi = self.omega * t + self.phase;
        let psi = self.spin * t;
        let rotation = rot_z(phi) * rot_y(self.eccentric_angle) * rot_z(psi - phi);
        let axis = rotation.column(2).into_owned();
        let w = Vec3::z() * self.omega + axis * (self.spin - self.omega);
        let axis_dot = (Vec3::z() * self.omega).cross(&axis);
        let w_dot = axis_dot * (self.spin - self.omega);
        (rotation, w, w_dot)
    }

    /// Pose, velocity and acceleration at `t` (Euler ZYX coordinates).
    pub fn state(&self, t: f64) -> PoseState {
        let (rotation, w, w_dot) = self.rotation_state(t);
        let r = rotation * (self.home - self.pivot);
        let p = self.pivot + r;
        let p_dot = w.cross(&r);
        let p_ddot = w_dot.cross(&r) + w.cross(&w.cross(&r));

        let mut e = euler_zyx_from_rotation(&rotation);
        // Keep γ continuous when the mantle spins: take the branch nearest the twist ψ (for
        // θ < 90° the yaw differs from ψ by less than π).
        let psi = self.spin * t;
        e.z += TAU * ((psi - e.z) / TAU).round();
        let e_dot = euler_rates(e.y, e.z, &w);
        let e_dot_matrix = euler_rate_matrix_dot(e.y, e.z, e_dot.y, e_dot.z);
        let e_ddot = euler_rates(e.y, e.z, &(w_dot - e_dot_matrix * e_dot));
        PoseState {
            q: Vec6::new(p.x, p.y, p.z, e.x, e.y, e.z),
            q_dot: Vec6::new(p_dot.x, p_dot.y, p_dot.z, e_dot.x, e_dot.y, e_dot.z),
            q_ddot: Vec6::new(p_ddot.x, p_ddot.y, p_ddot.z, e_ddot.x, e_ddot.y, e_ddot.z),
        }
    }
}

/// `E(β, γ)⁻¹ v` in closed form (seed eq. 19 inverted): the first two rows of `ω = E q̇_e` read
/// `Rz(γ)ᵀ [ω_x, ω_y] = [cβ α̇, β̇]`, the third `γ̇ = ω_z + sβ α̇`. Needs `cos β ≠ 0`.
pub fn euler_rates(beta: f64, gamma: f64, w: &Vec3) -> Vec3 {
    let (sb, cb) = beta.sin_cos();
    let (sg, cg) = gamma.sin_cos();
    let alpha_dot = (cg * w.x + sg * w.y) / cb;
    let beta_dot = -sg * w.x + cg * w.y;
    Vec3::new(alpha_dot, beta_dot, w.z + sb * alpha_dot)
}

fn rot_z(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn rot_y(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::math::euler_rate_matrix;
    use approx::assert_relative_eq;

    #[test]
    fn euler_rates_invert_e() {
        let (b, g) = (0.3, -2.1);
        let qd = Vec3::new(0.7, -1.2, 0.4);
        assert_relative_eq!(euler_rates(b, g, &(euler_rate_matrix(b, g) * qd)), qd, epsilon = 1e-14);
    }

    #[test]
    fn refuses_a_lying_mantle() {
        let steep = Gyration {
            omega: 1.0,
            eccentric_angle: 1.6,
            pivot: Vec3::zeros(),
            home: Vec3::zeros(),
            phase: 0.0,
            spin: 0.0,
        };
        let e = steep.validated().unwrap_err();
        assert_eq!(e.field, "eccentric_angle");
    }
}
