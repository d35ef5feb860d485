//! `massless` leg model: the legs are two-force members, `f = J_x^{-T} [F; N]` (MODEL.md §4).

use super::{mantle_wrench, solve_transposed, DrivingForces, SingularPose, Wrench};
use crate::model::design::Design;
use crate::model::kinematics::Kinematics;
use crate::model::math::Vec3;
use crate::model::pose::PoseState;

/// Inverse dynamics of one sample with massless legs: the actuator masses in the design are ignored.
pub fn massless(
    design: &Design,
    state: &PoseState,
    kin: &Kinematics,
    gravity: &Vec3,
    external: &Wrench,
) -> Result<DrivingForces, SingularPose> {
    let wrench = mantle_wrench(design, state, kin, gravity, external);
    solve_transposed(&kin.twist_jacobian, &wrench).map(|force| DrivingForces { force })
}
