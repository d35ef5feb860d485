//! Inverse kinematics of the Stewart platform (MODEL.md §3, seed §2.2, eq. 3–19).
//!
//! [`inverse_kinematics_into`] maps a design and a pose state into a [`Kinematics`] workspace
//! (leg vectors, lengths, unit vectors, rates, the twist Jacobian), overwritten sample after
//! sample along a cycle; [`inverse_kinematics`] returns a fresh one.

use nalgebra::{Matrix3, Matrix6, Vector3};

use super::design::{Design, LEG_COUNT};
use super::lane::{mat_vec, splat3, Lane};
use super::math::{condition_number, Mat6};
use super::pose::PoseState;

/// Legs shorter than this (m) have no direction: the pose is degenerate.
pub const MIN_LEG_LENGTH: f64 = 1e-9;

/// Kinematic state of one leg at one instant (base frame, SI); of four samples with `S` =
/// [`crate::model::lane::F64x4`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LegKinematics<S: Lane = f64> {
    /// `L_i = p + R a_i − b_i` (m), from the base joint to the top joint.
    pub vector: Vector3<S>,
    /// `l_i = |L_i|` (m).
    pub length: S,
    /// `u_i = L_i / l_i`.
    pub unit: Vector3<S>,
    /// `R a_i` (m): the top joint relative to O1, in the base frame.
    pub arm: Vector3<S>,
    /// Top-joint velocity `v_i = ṗ + ω × R a_i` (m/s).
    pub joint_velocity: Vector3<S>,
    /// Top-joint acceleration `p̈ + ω̇ × R a_i + ω × (ω × R a_i)` (m/s²).
    pub joint_acceleration: Vector3<S>,
    /// `l̇_i = u_i · v_i` (m/s).
    pub velocity: S,
    /// `l̈_i = u_i · a_i + (|v_i|² − l̇_i²)/l_i` (m/s²).
    pub acceleration: S,
}

/// Everything the kinematics gives at one instant (at four, with `S` = [`crate::model::lane::F64x4`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Kinematics<S: Lane = f64> {
    /// `R = Rz(γ) Ry(β) Rx(α)`.
    pub rotation: Matrix3<S>,
    /// `E(β, γ)`, seed eq. 19.
    pub euler_rate_matrix: Matrix3<S>,
    /// Angular velocity ω, base frame (rad/s).
    pub angular_velocity: Vector3<S>,
    /// Angular acceleration ω̇, base frame (rad/s²).
    pub angular_acceleration: Vector3<S>,
    pub legs: [LegKinematics<S>; LEG_COUNT],
    /// Twist Jacobian `J_x`, row i = `[u_iᵀ, (R a_i × u_i)ᵀ]`: `l̇ = J_x [ṗ; ω]`.
    pub twist_jacobian: Matrix6<S>,
}

impl Kinematics {
    /// Euler-rate Jacobian `J_q = J_x · blockdiag(I₃, E)`: `l̇ = J_q q̇` (seed eq. 13–14).
    pub fn euler_rate_jacobian(&self) -> Mat6 {
        let mut j_q = self.twist_jacobian;
        let angular_part = self.twist_jacobian.fixed_view::<6, 3>(0, 3) * self.euler_rate_matrix;
        j_q.fixed_view_mut::<6, 3>(0, 3).copy_from(&angular_part);
        j_q
    }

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

/// Inverse kinematics of one sample (MODEL.md §3), into a fresh [`Kinematics`].
pub fn inverse_kinematics(design: &Design, state: &PoseState) -> Result<Kinematics, DegenerateLeg> {
    let mut kin = Kinematics::default();
    inverse_kinematics_into(design, state, &mut kin)?;
    Ok(kin)
}

/// Inverse kinematics of one sample (MODEL.md §3), overwriting the workspace `kin` (a cycle
/// reuses one: no per-sample allocation or copy); of every lane with `S` =
/// [`crate::model::lane::F64x4`]. On error (a degenerate leg in some lane; `length` is the first
/// such lane's) `kin` holds a partial sample.
#[inline(always)]
pub fn inverse_kinematics_into<S: Lane>(
    design: &Design,
    state: &PoseState<S>,
    kin: &mut Kinematics<S>,
) -> Result<(), DegenerateLeg> {
    let trig = state.euler_trig();
    let rotation = trig.rotation();
    let (omega, omega_dot) = state.angular_rates(&trig);
    let p = state.position();
    let p_dot = state.velocity();
    let p_ddot = state.acceleration();

    for (i, leg) in kin.legs.iter_mut().enumerate() {
        let arm = mat_vec(&rotation, &splat3(&design.platform_joints[i]));
        let vector = p + arm - splat3(&design.base_joints[i]); // §3, seed eq. 3
        let length = vector.dot(&vector).sqrt();
        let long_enough = length.ge(S::splat(MIN_LEG_LENGTH));
        if !S::all(long_enough) {
            let lane = (0..S::LANES).find(|j| !S::mask_lane(long_enough, *j)).unwrap_or(0);
            return Err(DegenerateLeg { leg: i, length: length.lane(lane) });
        }
        let inv_length = S::one() / length;
        let unit = vector * inv_length;
        let joint_velocity = p_dot + omega.cross(&arm);
        let joint_acceleration = p_ddot + omega_dot.cross(&arm) + omega.cross(&omega.cross(&arm));
        let velocity = unit.dot(&joint_velocity);
        let acceleration =
            unit.dot(&joint_acceleration) + (joint_velocity.dot(&joint_velocity) - velocity * velocity) * inv_length;
        let moment_arm = arm.cross(&unit);
        for c in 0..3 {
            kin.twist_jacobian[(i, c)] = unit[c];
            kin.twist_jacobian[(i, c + 3)] = moment_arm[c];
        }
        *leg = LegKinematics { vector, length, unit, arm, joint_velocity, joint_acceleration, velocity, acceleration };
    }
    kin.rotation = rotation;
    kin.euler_rate_matrix = trig.rate_matrix();
    kin.angular_velocity = omega;
    kin.angular_acceleration = omega_dot;
    Ok(())
}
