//! Forward kinematics (MODEL.md §3 inverted): the mantle pose from the six measured leg lengths,
//! closing the loop with the actuators' position sensors.
//!
//! Newton–Raphson on SE(3): with the leg residuals `r_i = |p + R a_i − b_i| − l_i`, the
//! derivative along a twist `(δp, δθ)` (base frame) is the twist Jacobian row
//! `[u_iᵀ, (R a_i × u_i)ᵀ]` of MODEL.md §3, so each step solves `J_x [δp; δθ] = −r` (LU) and
//! updates `p ← p + δp`, `R ← exp(skew(δθ)) R` — on the rotation group, never by adding to Euler
//! angles (which are singular at β = ±90° and not a vector space). The rotation is kept as a
//! unit quaternion, renormalised each step. Steps are clipped to [`MAX_ROTATION_STEP`] and a
//! translation of half the longest leg so a poor start cannot jump to the mirror pose.
//! Iterations are bounded; a pose whose `cond(J_x)` exceeds the bound is refused as singular.

use nalgebra::{UnitQuaternion, Vector6};

use super::design::{Design, LEG_COUNT};
use super::kinematics::MIN_LEG_LENGTH;
use super::math::{condition_number, euler_zyx_from_rotation, rotation_zyx, Mat3, Mat6, Vec3, Vec6};
use super::validation::{positive, ValidationError};

/// Default bound on the largest leg-length residual at convergence (m): a few hundred ulps of
/// a 0.5 m leg, far below any length sensor's resolution.
pub const DEFAULT_FK_TOLERANCE: f64 = 1e-12;
/// Tightest tolerance accepted (m): below it rounding of |L_i| itself (≈ 1e-16 m) dominates.
pub const MIN_FK_TOLERANCE: f64 = 1e-14;
/// Default and largest number of Newton iterations per pose.
pub const DEFAULT_FK_ITERATIONS: usize = 50;
pub const MAX_FK_ITERATIONS: usize = 500;
/// Largest rotation of one Newton step (rad).
pub const MAX_ROTATION_STEP: f64 = 0.5;
/// `|cos β|` below this: the Euler angles of the solution are not defined (gimbal lock).
const GIMBAL_LOCK_COS: f64 = 1e-9;

/// Bounds of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkOptions {
    /// Converged when every |l_i(q) − l_i| ≤ this (m).
    pub tolerance: f64,
    /// Most Newton iterations.
    pub max_iterations: usize,
    /// Solutions with `cond(J_x)` above this are singular.
    pub max_condition: f64,
}

impl FkOptions {
    /// Field paths: `tolerance`, `max_iterations`, `max_condition`.
    pub fn new(tolerance: f64, max_iterations: usize, max_condition: f64) -> Result<Self, ValidationError> {
        positive("tolerance", tolerance)?;
        if tolerance < MIN_FK_TOLERANCE {
            return Err(ValidationError::new(
                "tolerance",
                format!("must be ≥ {MIN_FK_TOLERANCE:e} m (rounding), got {tolerance:e} m"),
            ));
        }
        if max_iterations == 0 || max_iterations > MAX_FK_ITERATIONS {
            return Err(ValidationError::new(
                "max_iterations",
                format!("must be 1 … {MAX_FK_ITERATIONS}, got {max_iterations}"),
            ));
        }
        positive("max_condition", max_condition)?;
        Ok(Self { tolerance, max_iterations, max_condition })
    }
}

/// A pose found from leg lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkSolution {
    /// Position of O1, base frame (m).
    pub position: Vec3,
    pub rotation: Mat3,
    /// `[x, y, z, α, β, γ]` (m, rad), Euler ZYX of `rotation`.
    pub pose: Vec6,
    /// Newton iterations used.
    pub iterations: usize,
    /// Largest |l_i(q) − l_i| at the solution (m).
    pub residual: f64,
    /// `cond(J_x)` at the solution.
    pub condition: f64,
}

/// Why no pose was returned.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FkError {
    /// The iteration limit was reached: the lengths are unreachable or the start is too far.
    #[error(
        "Newton–Raphson did not converge in {iterations} iterations (leg residual {residual:.3e} m): the lengths are not reachable from the start pose"
    )]
    NotConverged { iterations: usize, residual: f64 },
    /// `J_x` singular (during the iteration or at the solution), or Euler angles undefined.
    #[error(
        "the pose is singular (cond(J_x) = {condition:.3e}, or β = ±90° where Euler angles are undefined): the lengths do not determine a pose"
    )]
    Singular { condition: f64 },
    /// A top joint landed on its base joint.
    #[error("leg {} has zero length during the iteration", leg + 1)]
    DegenerateLeg { leg: usize },
    /// The computation was cancelled ([`crate::model::progress`]).
    #[error("the computation was cancelled")]
    Cancelled,
}

impl From<crate::model::progress::Cancelled> for FkError {
    fn from(_: crate::model::progress::Cancelled) -> Self {
        FkError::Cancelled
    }
}

/// Measured lengths: six finite values > 0 (m). Field paths `[i]`.
pub fn check_lengths(lengths: &[f64; LEG_COUNT]) -> Result<(), ValidationError> {
    for (i, l) in lengths.iter().enumerate() {
        positive(&format!("[{i}]"), *l)?;
    }
    Ok(())
}

/// Residuals and twist Jacobian at `(p, R)`.
fn residuals(design: &Design, lengths: &[f64; LEG_COUNT], p: &Vec3, r: &Mat3) -> Result<(Vector6<f64>, Mat6), FkError> {
    let mut res = Vector6::zeros();
    let mut jac = Mat6::zeros();
    for i in 0..LEG_COUNT {
        let arm = r * design.platform_joints[i];
        let leg = p + arm - design.base_joints[i]; // §3: L_i = p + R a_i − b_i
        let l = leg.norm();
        if l.is_nan() || l < MIN_LEG_LENGTH {
            return Err(FkError::DegenerateLeg { leg: i });
        }
        let u = leg / l;
        let m = arm.cross(&u);
        res[i] = l - lengths[i];
        for c in 0..3 {
            jac[(i, c)] = u[c];
            jac[(i, c + 3)] = m[c];
        }
    }
    Ok((res, jac))
}

/// Solve one set of lengths from the start `(position, rotation)`.
pub fn forward_kinematics(
    design: &Design,
    lengths: &[f64; LEG_COUNT],
    start: (Vec3, Mat3),
    options: &FkOptions,
) -> Result<FkSolution, FkError> {
    let mut p = start.0;
    let mut q = UnitQuaternion::from_matrix(&start.1);
    let max_translation = 0.5 * lengths.iter().fold(0.0_f64, |m, l| m.max(*l));
    for iteration in 0..=options.max_iterations {
        crate::model::progress::work(1)?; // a unit per Newton iteration (model/progress.rs)
        let r = *q.to_rotation_matrix().matrix();
        let (res, jac) = residuals(design, lengths, &p, &r)?;
        let residual = res.amax();
        if !residual.is_finite() {
            return Err(FkError::NotConverged { iterations: iteration, residual });
        }
        if residual <= options.tolerance {
            let condition = condition_number(&jac);
            let euler = euler_zyx_from_rotation(&r);
            if condition > options.max_condition || euler.y.cos().abs() < GIMBAL_LOCK_COS {
                return Err(FkError::Singular { condition });
            }
            return Ok(FkSolution {
                position: p,
                rotation: r,
                pose: Vec6::new(p.x, p.y, p.z, euler.x, euler.y, euler.z),
                iterations: iteration,
                residual,
                condition,
            });
        }
        if iteration == options.max_iterations {
            return Err(FkError::NotConverged { iterations: iteration, residual });
        }
        let step = jac.lu().solve(&(-res)).filter(|s| s.iter().all(|x| x.is_finite()));
        let Some(step) = step else {
            return Err(FkError::Singular { condition: condition_number(&jac) });
        };
        let mut dp = Vec3::new(step[0], step[1], step[2]);
        let mut dtheta = Vec3::new(step[3], step[4], step[5]);
        // Clip the step (keeps direction): a damped Newton step from a poor start.
        let scale = (MAX_ROTATION_STEP / dtheta.norm()).min(max_translation / dp.norm()).min(1.0);
        if scale < 1.0 {
            dp *= scale;
            dtheta *= scale;
        }
        p += dp;
        q = UnitQuaternion::from_scaled_axis(dtheta) * q; // R ← exp(skew(δθ)) R
        q.renormalize();
    }
    Err(FkError::NotConverged { iterations: options.max_iterations, residual: f64::INFINITY })
}

/// A time series of length sets, each warm-started from the previous solution (the first from
/// `start`, by default the home pose with R = I). γ and α are unwrapped to stay continuous.
/// On failure returns the index of the sample with its error.
pub fn forward_kinematics_series(
    design: &Design,
    lengths: &[[f64; LEG_COUNT]],
    start: Option<Vec6>,
    options: &FkOptions,
) -> Result<Vec<FkSolution>, (usize, FkError)> {
    let mut guess = match start {
        Some(q) => (Vec3::new(q[0], q[1], q[2]), rotation_zyx(q[3], q[4], q[5])),
        None => (design.home, Mat3::identity()),
    };
    let mut previous: Option<Vec6> = start;
    let mut out = Vec::with_capacity(lengths.len());
    for (k, l) in lengths.iter().enumerate() {
        let mut solution = forward_kinematics(design, l, guess, options).map_err(|e| (k, e))?;
        if let Some(prev) = previous {
            for j in [3, 5] {
                let tau = std::f64::consts::TAU;
                solution.pose[j] += tau * ((prev[j] - solution.pose[j]) / tau).round();
            }
        }
        guess = (solution.position, solution.rotation);
        previous = Some(solution.pose);
        out.push(solution);
    }
    Ok(out)
}
