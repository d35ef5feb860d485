//! Rotations `R = Rz(γ) Ry(β) Rx(α)` and the Euler-rate maps `E`, `Ė` (MODEL.md §1, §3).

use nalgebra::Matrix3;

use super::{Mat3, Vec3};
use crate::model::lane::Lane;
use crate::model::sincos::sin_cos;

/// Sines and cosines of the Euler angles `[α, β, γ]`: the rotation and the Euler-rate maps all
/// derive from these six numbers, computed once per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerTrig<S: Lane = f64> {
    pub sa: S,
    pub ca: S,
    pub sb: S,
    pub cb: S,
    pub sg: S,
    pub cg: S,
}

impl<S: Lane> EulerTrig<S> {
    #[inline(always)]
    pub fn new(alpha: S, beta: S, gamma: S) -> Self {
        let (sa, ca) = sin_cos(alpha);
        let (sb, cb) = sin_cos(beta);
        let (sg, cg) = sin_cos(gamma);
        Self { sa, ca, sb, cb, sg, cg }
    }

    /// `R = Rz(γ) Ry(β) Rx(α)` (MODEL.md §1, seed eq. 1–2).
    #[inline(always)]
    pub fn rotation(&self) -> Matrix3<S> {
        let Self { sa, ca, sb, cb, sg, cg } = *self;
        Matrix3::new(
            cg * cb,
            cg * sb * sa - sg * ca,
            cg * sb * ca + sg * sa,
            sg * cb,
            sg * sb * sa + cg * ca,
            sg * sb * ca - cg * sa,
            -sb,
            cb * sa,
            cb * ca,
        )
    }

    /// Euler-rate map `E(β, γ)` with `ω = E q̇_e`, `q_e = [α, β, γ]` (MODEL.md §3, seed eq. 19).
    ///
    /// `E = [[cγcβ, −sγ, 0], [sγcβ, cγ, 0], [−sβ, 0, 1]]`: its columns are the rotation axes of
    /// α (`Rz Ry e_x`), β (`Rz e_y`) and γ (`e_z`) in the base frame.
    #[inline(always)]
    pub fn rate_matrix(&self) -> Matrix3<S> {
        let Self { sb, cb, sg, cg, .. } = *self;
        let (zero, one) = (S::zero(), S::one());
        Matrix3::new(cg * cb, -sg, zero, sg * cb, cg, zero, -sb, zero, one)
    }

    /// Time derivative `Ė` of [`Self::rate_matrix`] for rates `β̇, γ̇` (MODEL.md §3,
    /// `ω̇ = E q̈_e + Ė q̇_e`).
    #[inline(always)]
    pub fn rate_matrix_dot(&self, beta_dot: S, gamma_dot: S) -> Matrix3<S> {
        let Self { sb, cb, sg, cg, .. } = *self;
        let zero = S::zero();
        Matrix3::new(
            -sg * cb * gamma_dot - cg * sb * beta_dot,
            -cg * gamma_dot,
            zero,
            cg * cb * gamma_dot - sg * sb * beta_dot,
            -sg * gamma_dot,
            zero,
            -cb * beta_dot,
            zero,
            zero,
        )
    }
}

/// Rotation `R = Rz(γ) Ry(β) Rx(α)` (MODEL.md §1, seed eq. 1–2), see [`EulerTrig::rotation`].
///
/// Equals nalgebra's `Rotation3::from_euler_angles(α, β, γ)` (pinned by a test).
pub fn rotation_zyx(alpha: f64, beta: f64, gamma: f64) -> Mat3 {
    EulerTrig::new(alpha, beta, gamma).rotation()
}

/// Euler ZYX angles `[α, β, γ]` of a rotation, the inverse of [`rotation_zyx`], with
/// `β = −asin(R₃₁) ∈ [−π/2, π/2]`, `α = atan2(R₃₂, R₃₃)`, `γ = atan2(R₂₁, R₁₁)` (MODEL.md §1).
/// At `|β| = π/2` (gimbal lock, `E` singular) α and γ are not unique; callers check `cos β`.
pub fn euler_zyx_from_rotation(r: &Mat3) -> Vec3 {
    let beta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    Vec3::new(r[(2, 1)].atan2(r[(2, 2)]), beta, r[(1, 0)].atan2(r[(0, 0)]))
}

/// Euler-rate map `E(β, γ)`, see [`EulerTrig::rate_matrix`].
pub fn euler_rate_matrix(beta: f64, gamma: f64) -> Mat3 {
    EulerTrig::new(0.0, beta, gamma).rate_matrix()
}

/// Time derivative `Ė` of [`euler_rate_matrix`] for rates `β̇, γ̇`, see [`EulerTrig::rate_matrix_dot`].
pub fn euler_rate_matrix_dot(beta: f64, gamma: f64, beta_dot: f64, gamma_dot: f64) -> Mat3 {
    EulerTrig::new(0.0, beta, gamma).rate_matrix_dot(beta_dot, gamma_dot)
}
