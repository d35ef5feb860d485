//! Pose `q = [x, y, z, α, β, γ]` and its time derivatives (MODEL.md §1, §3).

use super::math::{EulerTrig, Mat3, Vec3, Vec6};

/// Names of the six pose coordinates, in order; used in field paths and column names.
pub const POSE_COORDINATES: [&str; 6] = ["x", "y", "z", "alpha", "beta", "gamma"];

/// Pose, velocity and acceleration of the mantle at one instant.
///
/// `q = [x, y, z, α, β, γ]`: position of O1 in the base frame (m) and Euler ZYX angles (rad),
/// `R = Rz(γ) Ry(β) Rx(α)`. `q̇`, `q̈` are the plain time derivatives of those numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseState {
    pub q: Vec6,
    pub q_dot: Vec6,
    pub q_ddot: Vec6,
}

impl PoseState {
    /// A pose at rest.
    pub fn at_rest(q: Vec6) -> Self {
        Self { q, q_dot: Vec6::zeros(), q_ddot: Vec6::zeros() }
    }

    pub fn position(&self) -> Vec3 {
        self.q.fixed_rows::<3>(0).into_owned()
    }
    pub fn velocity(&self) -> Vec3 {
        self.q_dot.fixed_rows::<3>(0).into_owned()
    }
    pub fn acceleration(&self) -> Vec3 {
        self.q_ddot.fixed_rows::<3>(0).into_owned()
    }
    pub fn euler(&self) -> Vec3 {
        self.q.fixed_rows::<3>(3).into_owned()
    }
    pub fn euler_dot(&self) -> Vec3 {
        self.q_dot.fixed_rows::<3>(3).into_owned()
    }
    pub fn euler_ddot(&self) -> Vec3 {
        self.q_ddot.fixed_rows::<3>(3).into_owned()
    }

    /// Sines and cosines of the Euler angles (one evaluation serves R, E and Ė).
    pub fn euler_trig(&self) -> EulerTrig {
        EulerTrig::new(self.q[3], self.q[4], self.q[5])
    }

    /// `R = Rz(γ) Ry(β) Rx(α)` (seed eq. 1–2).
    pub fn rotation(&self) -> Mat3 {
        self.euler_trig().rotation()
    }

    /// `E(β, γ)` of seed eq. 19.
    pub fn euler_rate_matrix(&self) -> Mat3 {
        self.euler_trig().rate_matrix()
    }

    /// Angular velocity in the base frame, `ω = E q̇_e` (MODEL.md §3).
    pub fn angular_velocity(&self) -> Vec3 {
        self.angular_velocity_from(&self.euler_trig())
    }

    /// `ω = E q̇_e` from this pose's [`Self::euler_trig`] `trig`.
    pub fn angular_velocity_from(&self, trig: &EulerTrig) -> Vec3 {
        trig.rate_matrix() * self.euler_dot()
    }

    /// Angular acceleration in the base frame, `ω̇ = E q̈_e + Ė q̇_e` (MODEL.md §3).
    pub fn angular_acceleration(&self) -> Vec3 {
        self.angular_rates(&self.euler_trig()).1
    }

    /// `(ω, ω̇)` from this pose's [`Self::euler_trig`] `trig`: `ω = E q̇_e`, `ω̇ = E q̈_e + Ė q̇_e`.
    pub fn angular_rates(&self, trig: &EulerTrig) -> (Vec3, Vec3) {
        let e_dot = trig.rate_matrix_dot(self.q_dot[4], self.q_dot[5]);
        let omega_dot = trig.rate_matrix() * self.euler_ddot() + e_dot * self.euler_dot();
        (self.angular_velocity_from(trig), omega_dot)
    }
}
