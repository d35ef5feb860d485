//! Pose `q = [x, y, z, α, β, γ]` and its time derivatives (MODEL.md §1, §3).

use nalgebra::{Matrix3, Vector3, Vector6};

use super::lane::{mat_vec, zeros6, Lane};
use super::math::EulerTrig;

/// Names of the six pose coordinates, in order; used in field paths and column names.
pub const POSE_COORDINATES: [&str; 6] = ["x", "y", "z", "alpha", "beta", "gamma"];

/// Pose, velocity and acceleration of the mantle at one instant.
///
/// `q = [x, y, z, α, β, γ]`: position of O1 in the base frame (m) and Euler ZYX angles (rad),
/// `R = Rz(γ) Ry(β) Rx(α)`. `q̇`, `q̈` are the plain time derivatives of those numbers.
/// With `S` = [`crate::model::lane::F64x4`], four samples' states in lockstep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseState<S: Lane = f64> {
    pub q: Vector6<S>,
    pub q_dot: Vector6<S>,
    pub q_ddot: Vector6<S>,
}

impl PoseState {
    /// A pose at rest.
    pub fn at_rest(q: Vector6<f64>) -> Self {
        Self { q, q_dot: Vector6::zeros(), q_ddot: Vector6::zeros() }
    }
}

impl<S: Lane> PoseState<S> {
    /// The lanes' states: lane `j` is `lanes[j]` (`S::LANES` of them).
    #[inline(always)]
    pub fn gather(lanes: &[PoseState]) -> Self {
        debug_assert_eq!(lanes.len(), S::LANES);
        let (mut q, mut q_dot, mut q_ddot) = (zeros6(), zeros6(), zeros6());
        for r in 0..6 {
            q[r] = S::from_lanes(|j| lanes[j].q[r]);
            q_dot[r] = S::from_lanes(|j| lanes[j].q_dot[r]);
            q_ddot[r] = S::from_lanes(|j| lanes[j].q_ddot[r]);
        }
        Self { q, q_dot, q_ddot }
    }

    #[inline(always)]
    pub fn position(&self) -> Vector3<S> {
        self.q.fixed_rows::<3>(0).into_owned()
    }
    #[inline(always)]
    pub fn velocity(&self) -> Vector3<S> {
        self.q_dot.fixed_rows::<3>(0).into_owned()
    }
    #[inline(always)]
    pub fn acceleration(&self) -> Vector3<S> {
        self.q_ddot.fixed_rows::<3>(0).into_owned()
    }
    #[inline(always)]
    pub fn euler(&self) -> Vector3<S> {
        self.q.fixed_rows::<3>(3).into_owned()
    }
    #[inline(always)]
    pub fn euler_dot(&self) -> Vector3<S> {
        self.q_dot.fixed_rows::<3>(3).into_owned()
    }
    #[inline(always)]
    pub fn euler_ddot(&self) -> Vector3<S> {
        self.q_ddot.fixed_rows::<3>(3).into_owned()
    }

    /// Sines and cosines of the Euler angles (one evaluation serves R, E and Ė).
    #[inline(always)]
    pub fn euler_trig(&self) -> EulerTrig<S> {
        EulerTrig::new(self.q[3], self.q[4], self.q[5])
    }

    /// `R = Rz(γ) Ry(β) Rx(α)` (seed eq. 1–2).
    pub fn rotation(&self) -> Matrix3<S> {
        self.euler_trig().rotation()
    }

    /// `E(β, γ)` of seed eq. 19.
    pub fn euler_rate_matrix(&self) -> Matrix3<S> {
        self.euler_trig().rate_matrix()
    }

    /// Angular velocity in the base frame, `ω = E q̇_e` (MODEL.md §3).
    pub fn angular_velocity(&self) -> Vector3<S> {
        self.angular_velocity_from(&self.euler_trig())
    }

    /// `ω = E q̇_e` from this pose's [`Self::euler_trig`] `trig`.
    #[inline(always)]
    pub fn angular_velocity_from(&self, trig: &EulerTrig<S>) -> Vector3<S> {
        mat_vec(&trig.rate_matrix(), &self.euler_dot())
    }

    /// Angular acceleration in the base frame, `ω̇ = E q̈_e + Ė q̇_e` (MODEL.md §3).
    pub fn angular_acceleration(&self) -> Vector3<S> {
        self.angular_rates(&self.euler_trig()).1
    }

    /// `(ω, ω̇)` from this pose's [`Self::euler_trig`] `trig`: `ω = E q̇_e`, `ω̇ = E q̈_e + Ė q̇_e`.
    #[inline(always)]
    pub fn angular_rates(&self, trig: &EulerTrig<S>) -> (Vector3<S>, Vector3<S>) {
        let e_dot = trig.rate_matrix_dot(self.q_dot[4], self.q_dot[5]);
        let omega_dot = mat_vec(&trig.rate_matrix(), &self.euler_ddot()) + mat_vec(&e_dot, &self.euler_dot());
        (self.angular_velocity_from(trig), omega_dot)
    }
}
