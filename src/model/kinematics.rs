//! Inverse kinematics of the Stewart platform (MODEL.md §3, seed §2.2, eq. 3–19).
//!
//! One free function, [`inverse_kinematics`], maps a design and a pose state to a fresh
//! [`Kinematics`] value: leg vectors, lengths, unit vectors, rates, and the two Jacobians.

use super::design::{Design, LEG_COUNT};
use super::math::{condition_number, Mat3, Mat6, Vec3};
use super::pose::PoseState;

/// Legs shorter than this (m) have no direction: the pose is degenerate.
pub const MIN_LEG_LENGTH: f64 = 1e-9;

/// Kinematic state of one leg at one instant (base frame, SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegKinematics {
    /// `L_i = p + R a_i − b_i` (m), from the base joint to the top joint.
    pub vector: Vec3,
    /// `l_i = |L_i|` (m).
    pub length: f64,
    /// `u_i = L_i / l_i`.
    pub unit: Vec3,
    /// `R a_i` (m): the top joint relative to O1, in the base frame.
    pub arm: Vec3,
    /// Top-joint velocity `v_i = ṗ + ω × R a_i` (m/s).
    pub joint_velocity: Vec3,
    /// Top-joint acceleration `p̈ + ω̇ × R a_i + ω × (ω × R a_i)` (m/s²).
    pub joint_acceleration: Vec3,
    /// `l̇_i = u_i · v_i` (m/s).
    pub velocity: f64,
    /// `l̈_i = u_i · a_i + (|v_i|² − l̇_i²)/l_i` (m/s²).
    pub acceleration: f64,
}

/// Everything the kinematics gives at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// `R = Rz(γ) Ry(β) Rx(α)`.
    pub rotation: Mat3,
    /// `E(β, γ)`, seed eq. 19.
    pub euler_rate_matrix: Mat3,
    /// Angular velocity ω, base frame (rad/s).
    pub angular_velocity: Vec3,
    /// Angular acceleration ω̇, base frame (rad/s²).
    pub angular_acceleration: Vec3,
    pub legs: [LegKinematics; LEG_COUNT],
    /// Twist Jacobian `J_x`, row i = `[u_iᵀ, (R a_i × u_i)ᵀ]`: `l̇ = J_x [ṗ; ω]`.
    pub twist_jacobian: Mat6,
    /// Euler-rate Jacobian `J_q = J_x · blockdiag(I₃, E)`: `l̇ = J_q q̇` (seed eq. 13–14).
    pub euler_rate_jacobian: Mat6,
}

impl Kinematics {
    /// `cond(J_x) = σ_max/σ_min` in SI units, clamped at [`crate::model::math::CONDITION_CAP`].
    pub fn condition(&self) -> f64 {
        condition_number(&self.twist_jacobian)
    }
}

/// The pose puts a top joint on its base joint: the leg has no direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DegenerateLeg {
    /// Leg index, 0-based.
    pub leg: usize,
    pub length: f64,
}

/// Inverse kinematics of one sample (MODEL.md §3).
pub fn inverse_kinematics(design: &Design, state: &PoseState) -> Result<Kinematics, DegenerateLeg> {
    let rotation = state.rotation();
    let euler_rate_matrix = state.euler_rate_matrix();
    let omega = state.angular_velocity();
    let omega_dot = state.angular_acceleration();
    let p = state.position();
    let p_dot = state.velocity();
    let p_ddot = state.acceleration();

    let mut legs = [LegKinematics {
        vector: Vec3::zeros(),
        length: 0.0,
        unit: Vec3::zeros(),
        arm: Vec3::zeros(),
        joint_velocity: Vec3::zeros(),
        joint_acceleration: Vec3::zeros(),
        velocity: 0.0,
        acceleration: 0.0,
    }; LEG_COUNT];
    let mut twist_jacobian = Mat6::zeros();

    for (i, leg) in legs.iter_mut().enumerate() {
        let arm = rotation * design.platform_joints[i];
        let vector = p + arm - design.base_joints[i]; // §3, seed eq. 3
        let length = vector.norm();
        if !(length >= MIN_LEG_LENGTH) {
            return Err(DegenerateLeg { leg: i, length });
        }
        let unit = vector / length;
        let joint_velocity = p_dot + omega.cross(&arm);
        let joint_acceleration = p_ddot + omega_dot.cross(&arm) + omega.cross(&omega.cross(&arm));
        let velocity = unit.dot(&joint_velocity);
        let acceleration =
            unit.dot(&joint_acceleration) + (joint_velocity.norm_squared() - velocity * velocity) / length;
        let moment_arm = arm.cross(&unit);
        for c in 0..3 {
            twist_jacobian[(i, c)] = unit[c];
            twist_jacobian[(i, c + 3)] = moment_arm[c];
        }
        *leg = LegKinematics { vector, length, unit, arm, joint_velocity, joint_acceleration, velocity, acceleration };
    }

    let mut euler_rate_jacobian = twist_jacobian;
    let angular_part = twist_jacobian.fixed_view::<6, 3>(0, 3) * euler_rate_matrix;
    euler_rate_jacobian.fixed_view_mut::<6, 3>(0, 3).copy_from(&angular_part);

    Ok(Kinematics {
        rotation,
        euler_rate_matrix,
        angular_velocity: omega,
        angular_acceleration: omega_dot,
        legs,
        twist_jacobian,
        euler_rate_jacobian,
    })
}
