//! Fixed-size linear-algebra aliases and the rotation helpers of MODEL.md §1 and §3.
//!
//! Everything is SI: metres, radians, seconds.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A 3-vector (position, displacement, velocity, force, moment…), SI units.
pub type Vec3 = Vector3<f64>;
/// A 3×3 matrix (rotation, inertia tensor…).
pub type Mat3 = Matrix3<f64>;
/// A 6-vector: pose `[x, y, z, α, β, γ]`, leg quantities, wrenches.
pub type Vec6 = Vector6<f64>;
/// A 6×6 matrix: Jacobians, mass matrices.
pub type Mat6 = Matrix6<f64>;

/// Rotation `R = Rz(γ) Ry(β) Rx(α)` (MODEL.md §1, seed eq. 1–2).
///
/// Equals nalgebra's `Rotation3::from_euler_angles(α, β, γ)` (pinned by a test).
pub fn rotation_zyx(alpha: f64, beta: f64, gamma: f64) -> Mat3 {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    let (sg, cg) = gamma.sin_cos();
    Mat3::new(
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

/// Euler ZYX angles `[α, β, γ]` of a rotation, the inverse of [`rotation_zyx`], with
/// `β = −asin(R₃₁) ∈ [−π/2, π/2]`, `α = atan2(R₃₂, R₃₃)`, `γ = atan2(R₂₁, R₁₁)` (MODEL.md §1).
/// At `|β| = π/2` (gimbal lock, `E` singular) α and γ are not unique; callers check `cos β`.
pub fn euler_zyx_from_rotation(r: &Mat3) -> Vec3 {
    let beta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    Vec3::new(r[(2, 1)].atan2(r[(2, 2)]), beta, r[(1, 0)].atan2(r[(0, 0)]))
}

/// Euler-rate map `E(β, γ)` with `ω = E q̇_e`, `q_e = [α, β, γ]` (MODEL.md §3, seed eq. 19).
///
/// `E = [[cγcβ, −sγ, 0], [sγcβ, cγ, 0], [−sβ, 0, 1]]`: its columns are the rotation axes of
/// α (`Rz Ry e_x`), β (`Rz e_y`) and γ (`e_z`) in the base frame.
pub fn euler_rate_matrix(beta: f64, gamma: f64) -> Mat3 {
    let (sb, cb) = beta.sin_cos();
    let (sg, cg) = gamma.sin_cos();
    Mat3::new(cg * cb, -sg, 0.0, sg * cb, cg, 0.0, -sb, 0.0, 1.0)
}

/// Time derivative `Ė` of [`euler_rate_matrix`] for rates `β̇, γ̇` (MODEL.md §3, `ω̇ = E q̈_e + Ė q̇_e`).
pub fn euler_rate_matrix_dot(beta: f64, gamma: f64, beta_dot: f64, gamma_dot: f64) -> Mat3 {
    let (sb, cb) = beta.sin_cos();
    let (sg, cg) = gamma.sin_cos();
    Mat3::new(
        -sg * cb * gamma_dot - cg * sb * beta_dot,
        -cg * gamma_dot,
        0.0,
        cg * cb * gamma_dot - sg * sb * beta_dot,
        -sg * gamma_dot,
        0.0,
        -cb * beta_dot,
        0.0,
        0.0,
    )
}

/// Skew-symmetric cross-product matrix: `skew(a) b = a × b`.
pub fn skew(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Largest singular value over the smallest, `σ_max / σ_min`, in SI units (m, rad): the exact
/// 2-norm condition number.
///
/// Fast path: the σ² are the eigenvalues of the Gram matrix `JᵀJ` (nalgebra's symmetric
/// tridiagonal QR; ~1.4× faster than the SVD in `benches/cycle.rs`). Their absolute error is a small multiple of `ε σ_max²`, so the
/// relative error of the result is ~`ε cond²`: below 1e-7 up to cond = [`GRAM_CONDITION_LIMIT`].
/// Beyond it (and for any doubt) the SVD decides, [`condition_number_svd`].
/// A numerically singular matrix returns [`CONDITION_CAP`], so callers never see `inf` or `NaN`.
pub fn condition_number(m: &Mat6) -> f64 {
    if !m.iter().all(|x| x.is_finite()) {
        return CONDITION_CAP;
    }
    let eigenvalues = m.tr_mul(m).symmetric_eigenvalues();
    let (max, min) = (eigenvalues.max(), eigenvalues.min());
    if max > 0.0 && min * GRAM_CONDITION_LIMIT * GRAM_CONDITION_LIMIT >= max {
        return (max / min).sqrt();
    }
    condition_number_svd(m)
}

/// Up to this condition number [`condition_number`] trusts the Gram-matrix eigenvalues.
pub const GRAM_CONDITION_LIMIT: f64 = 1e4;

/// `σ_max / σ_min` from the singular value decomposition (accurate up to the cap, slower).
pub fn condition_number_svd(m: &Mat6) -> f64 {
    let sv = m.singular_values();
    let max = sv.max();
    let min = sv.min();
    if !(max.is_finite() && min.is_finite()) || min <= max * f64::EPSILON {
        return CONDITION_CAP;
    }
    (max / min).min(CONDITION_CAP)
}

/// Condition numbers are clamped here: beyond 1/ε the value carries no information.
pub const CONDITION_CAP: f64 = 1.0 / f64::EPSILON;

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;

    #[test]
    fn rotation_matches_nalgebra_euler_convention() {
        let (a, b, g) = (0.3, -0.7, 1.9);
        let ours = rotation_zyx(a, b, g);
        let theirs = *Rotation3::from_euler_angles(a, b, g).matrix();
        assert_relative_eq!(ours, theirs, epsilon = 1e-15);
    }

    #[test]
    fn euler_angles_invert_the_rotation() {
        let (a, b, g) = (0.3, -0.7, 1.9);
        let e = euler_zyx_from_rotation(&rotation_zyx(a, b, g));
        assert_relative_eq!(e, Vec3::new(a, b, g), epsilon = 1e-14);
    }

    #[test]
    fn euler_rate_matrix_dot_matches_finite_difference() {
        let (b, g, bd, gd) = (0.4, -1.1, 0.7, -2.3);
        let h = 1e-6;
        let fd = (euler_rate_matrix(b + bd * h, g + gd * h) - euler_rate_matrix(b - bd * h, g - gd * h))
            / (2.0 * h);
        assert_relative_eq!(euler_rate_matrix_dot(b, g, bd, gd), fd, epsilon = 1e-8);
    }

    #[test]
    fn angular_velocity_from_rotation_derivative() {
        // skew(ω) = Ṙ Rᵀ, compared with ω = E q̇_e.
        let q = Vec3::new(0.2, -0.3, 0.9);
        let qd = Vec3::new(1.3, -0.4, 0.8);
        let h = 1e-6;
        let r = |s: f64| rotation_zyx(q.x + qd.x * s, q.y + qd.y * s, q.z + qd.z * s);
        let r_dot = (r(h) - r(-h)) / (2.0 * h);
        let w_skew = r_dot * r(0.0).transpose();
        let w = Vec3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]);
        assert_relative_eq!(euler_rate_matrix(q.y, q.z) * qd, w, epsilon = 1e-8);
    }

    #[test]
    fn gram_fast_path_agrees_with_the_svd() {
        // Matrices U diag(σ) Vᵀ with known condition numbers from 1 to 1e6 (fast path and fallback).
        let u = *Rotation3::from_euler_angles(0.3, -0.7, 1.9).matrix();
        let v = *Rotation3::from_euler_angles(-1.1, 0.4, 0.2).matrix();
        let mut q = Mat6::zeros();
        q.fixed_view_mut::<3, 3>(0, 0).copy_from(&u);
        q.fixed_view_mut::<3, 3>(3, 3).copy_from(&v);
        let mut p = Mat6::identity();
        p.swap_columns(1, 4);
        p.swap_columns(2, 3);
        let turn = q * p * q.transpose();
        for cond in [1.0_f64, 7.0, 3e2, 9.9e3, 1.2e4, 1e6] {
            let sv = Vec6::from_fn(|i, _| cond.powf(i as f64 / 5.0));
            let m = turn * Mat6::from_diagonal(&sv) * q.transpose();
            // ε cond² bound of the fast path, with the SVD as the fallback beyond 1e4.
            assert_relative_eq!(condition_number(&m), cond, max_relative = 1e-7);
            assert_relative_eq!(condition_number(&m), condition_number_svd(&m), max_relative = 1e-7);
        }
    }

    #[test]
    fn condition_of_identity_is_one_and_singular_is_capped() {
        assert_relative_eq!(condition_number(&Mat6::identity()), 1.0, epsilon = 1e-12);
        assert_eq!(condition_number(&Mat6::zeros()), CONDITION_CAP);
        let mut rank_five = Mat6::identity();
        rank_five[(5, 5)] = 0.0;
        assert_eq!(condition_number(&rank_five), CONDITION_CAP);
        let mut nan = Mat6::identity();
        nan[(2, 2)] = f64::NAN;
        assert_eq!(condition_number(&nan), CONDITION_CAP);
    }
}
