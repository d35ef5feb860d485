//! `full` leg model: Newton–Euler with cylinder and piston bodies (MODEL.md §4).
//!
//! Each leg is a cylinder (mass `m1`, CoM `s1` from the base joint, transverse inertia `I1t`)
//! and a piston (`m2`, CoM `s2` back from the top joint, `I2t`) on a common axis `u_i` that
//! turns without spin. The moment balance of the whole leg about its fixed base joint gives
//! the transverse force it applies to the mantle; the mantle's Newton–Euler equations about O1
//! give the axial forces `φ_i`; the piston's axial balance turns `φ_i` into the actuator force.

use super::{mantle_wrench, solve_transposed, wrench_at, DrivingForces, SingularPose, Wrench};
use crate::model::design::{Design, LEG_COUNT};
use crate::model::kinematics::Kinematics;
use crate::model::math::{Vec3, Vec6};
use crate::model::pose::PoseState;

/// Inverse dynamics of one sample with massive legs (MODEL.md §4, `full`).
pub fn newton_euler(
    design: &Design,
    state: &PoseState,
    kin: &Kinematics,
    gravity: &Vec3,
    external: &Wrench,
) -> Result<DrivingForces, SingularPose> {
    let act = &design.actuator;
    let transverse_inertia = act.i1t + act.i2t;
    let mut rhs = mantle_wrench(design, state, kin, gravity, external);
    // m2 (a2_i − g)·u_i per leg: the piston's axial inertia and weight (added after the solve).
    let mut piston_axial = [0.0; LEG_COUNT];

    for (i, leg) in kin.legs.iter().enumerate() {
        let (u, l, l_dot) = (&leg.unit, leg.length, leg.velocity);
        // Leg angular velocity and acceleration (no spin): ω_i = u × v / l,
        // α_i = (u × a − 2 l̇ ω_i)/l; u̇ = ω_i × u, ü = α_i × u + ω_i × (ω_i × u).
        let inv_l = 1.0 / l;
        let w_i = u.cross(&leg.joint_velocity) * inv_l;
        let alpha_i = (u.cross(&leg.joint_acceleration) - 2.0 * l_dot * w_i) * inv_l;
        let u_dot = w_i.cross(u);
        let u_ddot = alpha_i.cross(u) + w_i.cross(&u_dot);
        // CoM accelerations: a1 = s1 ü, a2 = l̈ u + 2 l̇ u̇ + (l − s2) ü.
        let a1 = act.s1 * u_ddot;
        let piston_arm = l - act.s2;
        let a2 = leg.acceleration * u + 2.0 * l_dot * u_dot + piston_arm * u_ddot;
        // Moment balance about the base joint: u × F_i = K_i, F⊥_i = K_i × u.
        let k = (act.m1 * act.s1 * u.cross(&(gravity - a1)) + act.m2 * piston_arm * u.cross(&(gravity - a2))
            - transverse_inertia * alpha_i)
            * inv_l;
        let f_perp = k.cross(u);
        // The legs' transverse forces are known: move them to the right-hand side.
        rhs -= wrench_at(&leg.arm, &f_perp);
        piston_axial[i] = act.m2 * (a2 - gravity).dot(u);
    }

    let phi = solve_transposed(&kin.twist_jacobian, &rhs)?;
    // Piston axial balance: f_i = φ_i + m2 (a2_i − g)·u_i.
    Ok(DrivingForces { force: Vec6::from_fn(|i, _| phi[i] + piston_axial[i]) })
}
