//! `massless` leg model: the legs are two-force members, `f = J_x^{-T} [F; N]` (MODEL.md §4).

use super::{mantle_wrench, DrivingForces, Wrench};
use crate::model::design::Design;
use crate::model::kinematics::Kinematics;
use crate::model::lane::{zeros6, Lane};
use crate::model::math::Vec3;
use crate::model::pose::PoseState;

/// Inverse dynamics of one sample (or of every lane) with massless legs: the actuator masses
/// in the design are ignored.
#[inline(always)]
pub fn massless<S: Lane>(
    design: &Design,
    state: &PoseState<S>,
    kin: &Kinematics<S>,
    gravity: &Vec3,
    external: &Wrench<S>,
) -> DrivingForces<S> {
    let wrench = mantle_wrench(design, state, kin, gravity, external);
    DrivingForces::solve(kin, &wrench, zeros6())
}
