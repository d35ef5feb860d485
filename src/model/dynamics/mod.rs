//! Driving forces of the six actuators (MODEL.md §4): three leg models over one shared
//! mantle wrench and one shared solve.
//!
//! Every model is a free function of `(&Design, &PoseState, &Kinematics, gravity, &Wrench)`
//! returning [`DrivingForces`]; [`inverse_dynamics`] dispatches on [`LegModel`]. The external
//! wrench is the hook for the crushing load (MODEL.md §7): zero for the no-load cycle.

mod lagrange;
mod massless;
mod newton_euler;

pub use lagrange::lagrange;
pub use massless::massless;
pub use newton_euler::newton_euler;

use super::design::Design;
use super::kinematics::Kinematics;
use super::math::{self, Mat6, Vec3, Vec6};
use super::pose::PoseState;

/// Leg model of the dynamics (MODEL.md §4).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LegModel {
    /// Newton–Euler with cylinder and piston bodies (exact for the leg model of MODEL.md §1).
    #[default]
    Full,
    /// The seed's Lagrangian, legs lumped at their combined centre of mass (seed §3).
    Paper,
    /// Legs without mass.
    Massless,
}

/// An external wrench on the mantle, base frame: force (N) and moment about O1 (N·m).
/// `F_ext`, `N_ext` of MODEL.md §4; the crushing load of §7 enters here.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Wrench {
    /// Force `F_ext` (N), base frame.
    pub force: Vec3,
    /// Moment `N_ext` about O1 (N·m), base frame.
    pub moment: Vec3,
}

impl Wrench {
    /// No external load (the no-load cycle).
    pub const ZERO: Wrench = Wrench { force: Vec3::new(0.0, 0.0, 0.0), moment: Vec3::new(0.0, 0.0, 0.0) };

    /// Power of the wrench on the moving mantle, `F_ext·v_O1 + N_ext·ω` (W).
    pub fn power(&self, state: &PoseState, kin: &Kinematics) -> f64 {
        self.force.dot(&state.velocity()) + self.moment.dot(&kin.angular_velocity)
    }
}

/// Result of one sample's inverse dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivingForces {
    /// Actuator forces `f_i` (N), positive = pushing (extending).
    pub force: Vec6,
}

impl DrivingForces {
    /// Per-leg power `P_i = f_i l̇_i` (W), MODEL.md §5.
    pub fn power(&self, kin: &Kinematics) -> Vec6 {
        Vec6::from_fn(|i, _| self.force[i] * kin.legs[i].velocity)
    }
}

/// `J_xᵀ` is singular at this pose: no finite forces hold the mantle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SingularPose;

/// Forces of one sample with the chosen leg model.
pub fn inverse_dynamics(
    model: LegModel,
    design: &Design,
    state: &PoseState,
    kin: &Kinematics,
    gravity: &Vec3,
    external: &Wrench,
) -> Result<DrivingForces, SingularPose> {
    match model {
        LegModel::Full => newton_euler(design, state, kin, gravity, external),
        LegModel::Paper => lagrange(design, state, kin, gravity, external),
        LegModel::Massless => massless(design, state, kin, gravity, external),
    }
}

/// The wrench `[F; N]` the legs must apply to the mantle, about O1, base frame (MODEL.md §4):
/// `F = M (a_c − g) − F_ext`, `N = I_w ω̇ + ω × I_w ω + r_c × M (a_c − g) − N_ext`, with
/// `r_c = R c`, `a_c = p̈ + ω̇ × r_c + ω × (ω × r_c)`, `I_w = R I_c Rᵀ`.
pub fn mantle_wrench(design: &Design, state: &PoseState, kin: &Kinematics, gravity: &Vec3, external: &Wrench) -> Vec6 {
    let mantle = &design.mantle;
    let (w, w_dot) = (&kin.angular_velocity, &kin.angular_acceleration);
    let r_c = kin.rotation * mantle.com;
    let a_c = state.acceleration() + w_dot.cross(&r_c) + w.cross(&w.cross(&r_c));
    let inertia = kin.rotation * mantle.inertia * kin.rotation.transpose();
    let inertial = mantle.mass * (a_c - gravity);
    let force = inertial - external.force;
    let moment = inertia * w_dot + w.cross(&(inertia * w)) + r_c.cross(&inertial) - external.moment;
    Vec6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}

/// Solve `J_xᵀ φ = w` by LU (never an explicit inverse); a singular `J_x` is an error.
pub fn solve_transposed(twist_jacobian: &Mat6, wrench: &Vec6) -> Result<Vec6, SingularPose> {
    let phi = math::solve_transposed(twist_jacobian, wrench).ok_or(SingularPose)?;
    if phi.iter().all(|x| x.is_finite()) {
        Ok(phi)
    } else {
        Err(SingularPose)
    }
}

/// The wrench `[F; R a_i × F]` about O1 of a force `F` applied at top joint `i` (`arm` = `R a_i`).
pub(crate) fn wrench_at(arm: &Vec3, force: &Vec3) -> Vec6 {
    let m = arm.cross(force);
    Vec6::new(force.x, force.y, force.z, m.x, m.y, m.z)
}
