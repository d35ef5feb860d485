//! Fixed-size linear-algebra aliases and the rotation helpers of MODEL.md §1 and §3.
//!
//! Everything is SI: metres, radians, seconds.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::lane::Lane;

/// A 3-vector (position, displacement, velocity, force, moment…), SI units.
pub type Vec3 = Vector3<f64>;
/// A 3×3 matrix (rotation, inertia tensor…).
pub type Mat3 = Matrix3<f64>;
/// A 6-vector: pose `[x, y, z, α, β, γ]`, leg quantities, wrenches.
pub type Vec6 = Vector6<f64>;
/// A 6×6 matrix: Jacobians, mass matrices.
pub type Mat6 = Matrix6<f64>;

/// `body` six times, with `$k` the constant 0, 1, …, 5.
macro_rules! unroll_six {
    ($k:ident => $body:block) => {{
        {
            let $k: usize = 0;
            $body
        }
        {
            let $k: usize = 1;
            $body
        }
        {
            let $k: usize = 2;
            $body
        }
        {
            let $k: usize = 3;
            $body
        }
        {
            let $k: usize = 4;
            $body
        }
        {
            let $k: usize = 5;
            $body
        }
    }};
}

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
        let (sa, ca) = alpha.sin_cos();
        let (sb, cb) = beta.sin_cos();
        let (sg, cg) = gamma.sin_cos();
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

/// Skew-symmetric cross-product matrix: `skew(a) b = a × b`.
pub fn skew(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// `x` with `Jᵀ x = b` for a 6×6 `J`: LU with partial pivoting (never an explicit inverse),
/// on plain arrays with the pivot loop unrolled; `None` on an exactly zero pivot.
pub fn solve_transposed(j: &Mat6, b: &Vec6) -> Option<Vec6> {
    let (x, regular) = solve_transposed_lanes(j, b);
    regular.then_some(x)
}

/// [`solve_transposed`] of every lane: `x` and, per lane, whether every pivot was nonzero
/// (where one was zero, that lane of `x` is not a solution).
///
/// Lane 0's partial pivoting orders the rows of every lane, so all lanes share one instruction
/// stream; a lane for which some pivot is not its column's largest magnitude (the row order of
/// nearby samples rarely differs) is then solved again on its own, with its own pivoting.
#[inline(always)]
pub fn solve_transposed_lanes<S: Lane>(j: &Matrix6<S>, b: &Vector6<S>) -> (Vector6<S>, S::Mask) {
    // Jᵀ's rows are J's columns: nalgebra's column-major storage `[[_; 6]; 6]` is Jᵀ row by row.
    // Copied whole, not built entry by entry (a zero-filled array then filled costs a memset).
    let mut m: [[S; 6]; 6] = j.data.0;
    let mut y: [S; 6] = b.data.0[0];
    let mut regular = S::mask_splat(true);
    let mut pivoted = S::mask_splat(true);
    // 1/U_kk, reused by the back substitution (divisions are the slowest vector operation).
    let mut inv_pivot = [S::zero(); 6];
    unroll_six!(k => {
        // Partial pivoting by compare-and-swap into row k, decided by lane 0: the indexes stay
        // compile-time constants and, along a cycle, the branches repeat from one sample to the
        // next. The pivot has the column's largest magnitude, as in a textbook search; the other
        // rows' order differs, so on exact ties another row may be chosen.
        for i in k + 1..6 {
            if m[i][k].lane(0).abs() > m[k][k].lane(0).abs() {
                m.swap(i, k);
                y.swap(i, k);
            }
        }
        for row in m.iter().skip(k + 1) {
            pivoted = S::mask_and(pivoted, S::mask_not(row[k].abs().gt(m[k][k].abs())));
        }
        regular = S::mask_and(regular, S::mask_not(m[k][k].equal(S::zero())));
        let inv = S::one() / m[k][k];
        inv_pivot[k] = inv;
        let pivot_row = m[k];
        for i in k + 1..6 {
            let f = m[i][k] * inv;
            for c in k + 1..6 {
                m[i][c] -= f * pivot_row[c];
            }
            y[i] -= f * y[k];
        }
    });
    unroll_six!(n => {
        let k = 5 - n;
        for c in k + 1..6 {
            y[k] -= m[k][c] * y[c];
        }
        y[k] *= inv_pivot[k];
    });
    let mut x = Vector6::from_column_slice(&y);
    // Lane 0 always passes its own pivoting, so the one-lane instance never gets here.
    if S::LANES > 1 && !S::all(pivoted) {
        for lane in (0..S::LANES).filter(|l| !S::mask_lane(pivoted, *l)) {
            let (alone, ok) = solve_transposed_lanes(&j.map(|v| v.lane(lane)), &b.map(|v| v.lane(lane)));
            for r in 0..6 {
                x[r] = x[r].with_lane(lane, alone[r]);
            }
            regular = S::mask_with_lane(regular, lane, ok);
        }
    }
    (x, regular)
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
    condition_from_extremes(sv.max(), sv.min())
}

/// Condition numbers are clamped here: beyond 1/ε the value carries no information.
pub const CONDITION_CAP: f64 = 1.0 / f64::EPSILON;

/// `σ_max / σ_min` from singular values, with the clamping of [`condition_number_svd`].
fn condition_from_extremes(max: f64, min: f64) -> f64 {
    if !(max.is_finite() && min.is_finite()) || min <= max * f64::EPSILON {
        return CONDITION_CAP;
    }
    (max / min).min(CONDITION_CAP)
}

/// Relative width of the bracket [`ConditionTracker`] certifies around each extreme eigenvalue of
/// `JᵀJ`: cond is then exact to ~δ/2 plus the ~ε cond² rounding of forming `JᵀJ`.
pub const TRACKER_BRACKET: f64 = 1e-12;

/// [`ConditionTracker`] answers from `JᵀJ` up to this cond (error ≲ 10 ε cond² ≤ 2e-9 there,
/// ~2e-14 at the paper's cond ≈ 10); beyond it the SVD decides.
pub const TRACKER_CONDITION_LIMIT: f64 = 1e3;

/// Rayleigh-quotient steps per extreme eigenvalue before the cold path (cubic convergence: 1 suffices when warm).
const RQI_MAX_STEPS: usize = 3;

/// Eigenvectors kept per extreme and lane: the prediction is the quadratic through the last three.
const HISTORY: usize = 3;

/// Exact `cond = σ_max/σ_min` along a sequence of nearby matrices (a sampled trajectory),
/// warm-started from the previous samples.
///
/// `σ²` are the eigenvalues of `A = JᵀJ`; only the extreme two matter. Their eigenvectors are
/// predicted from the last three samples' (quadratic extrapolation, error O(h³)), and the
/// prediction's Rayleigh quotients `ρ_max ≤ λ_max`, `ρ_min ≥ λ_min` (error O(h⁶)) are *certified*
/// by two Cholesky-type factorisations: `A − ρ_max(1+δ) I` negative definite and
/// `A − ρ_min(1−δ) I` positive definite (every pivot of their `LDLᵀ` of that sign) prove that
/// every eigenvalue lies in `(ρ_min(1−δ), ρ_max(1+δ))`, δ = [`TRACKER_BRACKET`]. One solve with
/// those factors (inverse iteration shifted to within δ of the eigenvalue) then refines the
/// vectors for the next prediction. Where the prediction does not certify, Rayleigh-quotient
/// iteration refines it first (cubic convergence); where that does not certify either (first
/// sample, a jump, a crossing of eigenvalues) a full symmetric eigendecomposition decides and
/// re-seeds the vectors; beyond [`TRACKER_CONDITION_LIMIT`] the SVD. Same clamping at
/// [`CONDITION_CAP`] as [`condition_number`]; never `NaN` or `inf`.
#[derive(Debug, Clone)]
pub struct ConditionTracker<S: Lane = f64> {
    /// Unit eigenvectors of `JᵀJ` for λ_max and λ_min at the previous samples, newest first,
    /// per lane, of consistent sign. Entry `[h][r][0]`: λ_max's, `[h][r][1]`: λ_min's (see [`Pair`]).
    history: [PairVec6<S>; HISTORY],
    /// `depth[h]`: the lane holds at least `h + 1` vectors of history.
    depth: [S::Mask; HISTORY],
    warm: S::Mask,
}

impl<S: Lane> Default for ConditionTracker<S> {
    fn default() -> Self {
        Self {
            history: [[[S::zero(); 2]; 6]; HISTORY],
            depth: [S::mask_splat(false); HISTORY],
            warm: S::mask_splat(false),
        }
    }
}

impl<S: Lane> ConditionTracker<S> {
    /// A tracker whose first call starts cold.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the last call was answered (and certified) from the warm start, per lane.
    pub fn warm_started(&self) -> S::Mask {
        self.warm
    }

    /// `cond(m)` of every lane, each warm-started from the same lane of the previous calls.
    #[inline(always)]
    pub fn condition(&mut self, m: &Matrix6<S>) -> S {
        // cond is scale-invariant: scale the largest entry to 1 (no over- or underflow in JᵀJ).
        let scale = largest_magnitude(m);
        let usable = S::mask_and(scale.is_finite(), S::mask_not(scale.equal(S::zero())));
        let a = scaled_gram(m, S::select(usable, scale, S::one()));
        let mut result = S::splat(CONDITION_CAP);
        // `done`: lanes answered; `active`: lanes still refining their warm start.
        let mut done = S::mask_not(usable);
        let mut active = S::mask_and(self.depth[0], usable);
        let mut vectors = self.predicted();
        self.warm = S::mask_splat(false);
        // First the prediction itself; then Rayleigh-quotient steps from it.
        for step in 0..=RQI_MAX_STEPS {
            if !S::any(active) {
                break;
            }
            let [max, min] = if step == 0 {
                let (xx, xax) = (dot(&vectors, &vectors), quadratic_form(&a, &vectors));
                [xax[0] / xx[0], xax[1] / xx[1]]
            } else {
                let quotients;
                (quotients, vectors) = rayleigh_quotient_steps(&a, &vectors);
                quotients
            };
            // A lane whose extremes are not moderate goes to the cold path.
            active = S::mask_and(active, moderate(max, min));
            // A − ρ_max(1+δ)I negative definite and A − ρ_min(1−δ)I positive definite ⇔ every
            // pivot of their LDLᵀ (backward stable on definite matrices) has that sign.
            let mut bracket = shifted(&a, [max * (1.0 + TRACKER_BRACKET), min * (1.0 - TRACKER_BRACKET)]);
            let (pivots, inv_pivots) = ldlt_in_place(&mut bracket);
            let certified = pivots
                .iter()
                .fold(active, |all, d| S::mask_and(all, S::mask_and(d[0].lt(S::zero()), d[1].gt(S::zero()))));
            if !S::any(certified) {
                continue;
            }
            result = S::select(certified, (max / min).sqrt(), result);
            // The certifying matrices are within δ of singular along the extreme eigenvectors:
            // one solve with them is inverse iteration that leaves no other component.
            let refined = unit_or_kept(ldlt_solve(&bracket, &inv_pivots, &vectors), &vectors);
            self.record(certified, &refined);
            self.warm = S::mask_or(self.warm, certified);
            done = S::mask_or(done, certified);
            active = S::mask_and(active, S::mask_not(certified));
        }
        for depth in self.depth.iter_mut() {
            *depth = S::mask_and(*depth, usable);
        }
        for j in (0..S::LANES).filter(|j| !S::mask_lane(done, *j)) {
            let (condition, seed) = cold_condition(&a, m, j);
            result = result.with_lane(j, condition);
            // The history restarts from the decomposition's vectors (none past the SVD limit).
            for (h, depth) in self.depth.iter_mut().enumerate() {
                *depth = S::mask_with_lane(*depth, j, h == 0 && seed.is_some());
            }
            if let Some(seed) = seed {
                for (kept, fresh) in self.history[0].iter_mut().zip(seed) {
                    for p in 0..2 {
                        kept[p] = kept[p].with_lane(j, fresh[p]);
                    }
                }
            }
        }
        result
    }

    /// The eigenvectors expected at this sample: the quadratic through the last three
    /// (`3h₀ − 3h₁ + h₂`), the line through two, or the last one.
    #[inline(always)]
    fn predicted(&self) -> PairVec6<S> {
        let [h0, h1, h2] = &self.history;
        let mut x = *h0;
        for r in 0..6 {
            for p in 0..2 {
                let linear = h0[r][p] * 2.0 - h1[r][p];
                let quadratic = (h0[r][p] - h1[r][p]) * 3.0 + h2[r][p];
                x[r][p] = S::select(self.depth[2], quadratic, S::select(self.depth[1], linear, h0[r][p]));
            }
        }
        x
    }

    /// Push `vectors` (unit) onto the history of the lanes in `mask`, signed like the previous
    /// ones (eigenvectors are defined up to sign; the extrapolation needs one).
    #[inline(always)]
    fn record(&mut self, mask: S::Mask, vectors: &PairVec6<S>) {
        let alignment = dot(vectors, &self.history[0]);
        let mask_select =
            |m: S::Mask, yes: S::Mask, no: S::Mask| S::mask_or(S::mask_and(m, yes), S::mask_and(S::mask_not(m), no));
        for p in 0..2 {
            let flip = S::mask_and(self.depth[0], alignment[p].lt(S::zero()));
            for r in 0..6 {
                let v = S::select(flip, -vectors[r][p], vectors[r][p]);
                let [h0, h1, h2] = &mut self.history;
                h2[r][p] = S::select(mask, h1[r][p], h2[r][p]);
                h1[r][p] = S::select(mask, h0[r][p], h1[r][p]);
                h0[r][p] = S::select(mask, v, h0[r][p]);
            }
        }
        let [d0, d1, d2] = self.depth;
        self.depth = [S::mask_or(d0, mask), mask_select(mask, d0, d1), mask_select(mask, d1, d2)];
    }
}

/// `y` scaled to unit length, per extreme; where `y` is not usable (not finite, zero) `x` scaled.
#[inline(always)]
fn unit_or_kept<S: Lane>(mut y: PairVec6<S>, x: &PairVec6<S>) -> PairVec6<S> {
    let (yy, xx) = (dot(&y, &y), dot(x, x));
    for p in 0..2 {
        let usable = S::mask_and(yy[p].is_finite(), yy[p].gt(S::zero()));
        let inv_norm = S::one() / S::select(usable, yy[p], xx[p]).sqrt();
        for (row, kept) in y.iter_mut().zip(x) {
            row[p] = S::select(usable, row[p], kept[p]) * inv_norm;
        }
    }
    y
}

/// cond of lane `j` from a full symmetric eigendecomposition of its `JᵀJ` (`a`), with the
/// eigenvectors that seed the next warm start; beyond [`TRACKER_CONDITION_LIMIT`] the SVD of
/// `J` (`m`) decides and there is no seed.
fn cold_condition<S: Lane>(a: &Sym6<S>, m: &Matrix6<S>, j: usize) -> (f64, Option<PairVec6<f64>>) {
    let eigen = Mat6::from_fn(|r, c| a[r][c].lane(j)).symmetric_eigen();
    let (imax, max) = eigen.eigenvalues.argmax();
    let (imin, min) = eigen.eigenvalues.argmin();
    if max > 0.0 && moderate(max, min) {
        let seed = std::array::from_fn(|r| [eigen.eigenvectors[(r, imax)], eigen.eigenvectors[(r, imin)]]);
        return ((max / min).sqrt(), Some(seed));
    }
    (condition_number_svd(&m.map(|x| x.lane(j))), None)
}

/// The extremes `max ≥ min > 0` of `JᵀJ` give cond ≤ [`TRACKER_CONDITION_LIMIT`]: the tracker answers.
#[inline(always)]
fn moderate<S: Lane>(max: S, min: S) -> S::Mask {
    S::mask_and(min.gt(S::zero()), (min * (TRACKER_CONDITION_LIMIT * TRACKER_CONDITION_LIMIT)).ge(max))
}

/// A symmetric 6×6 matrix in full row-major storage.
type Sym6<S> = [[S; 6]; 6];

/// One value per extreme, `[for λ_max, for λ_min]`. The tracker's two problems are independent
/// and run in lockstep on pairs: the two dependent elimination chains hide each other's latency.
type Pair<S> = [S; 2];
/// A pair of 6-vectors, entry-wise: `v[r][p]` is entry r of vector p.
type PairVec6<S> = [Pair<S>; 6];
/// A pair of symmetric 6×6 matrices, entry-wise.
type PairSym6<S> = [[Pair<S>; 6]; 6];

/// `max |m_rc|`, or NaN when an entry is NaN (six independent running maxima: a single fold
/// would be a 36-long dependent chain).
#[inline(always)]
fn largest_magnitude<S: Lane>(m: &Matrix6<S>) -> S {
    let mut column_max = [S::zero(); 6];
    let mut nan = S::mask_splat(false);
    for column in m.as_slice().chunks_exact(6) {
        for (max, x) in column_max.iter_mut().zip(column) {
            nan = S::mask_or(nan, x.is_nan());
            *max = max.max(x.abs());
        }
    }
    let largest = column_max.into_iter().fold(S::zero(), S::max);
    S::select(nan, S::splat(f64::NAN), largest)
}

/// `(J/scale)ᵀ(J/scale)`: the Gram matrix of the Jacobian scaled by `1/scale` (`scale` finite, > 0).
#[inline(always)]
fn scaled_gram<S: Lane>(j: &Matrix6<S>, scale: S) -> Sym6<S> {
    // Multiply by the reciprocal unless it overflows (a subnormal `scale`).
    let inv = S::one() / scale;
    let reciprocal = inv.is_finite();
    // The select computes both sides: divide only when some lane needs it.
    let divide = !S::all(reciprocal);
    let scaled = |x: S| if divide { S::select(reciprocal, x * inv, x / scale) } else { x * inv };
    // nalgebra is column-major: `data.0[c]` is column c of J.
    let mut columns: [[S; 6]; 6] = j.data.0;
    for x in columns.iter_mut().flatten() {
        *x = scaled(*x);
    }
    let mut a = columns; // every entry is overwritten below (no zero fill)
    unroll_six!(r => {
        for c in r..6 {
            let mut v = columns[r][0] * columns[c][0];
            for k in 1..6 {
                v += columns[r][k] * columns[c][k];
            }
            a[r][c] = v;
            a[c][r] = v;
        }
    });
    a
}

/// `A − shifts[p]·I` for each lane `p`.
#[inline(always)]
fn shifted<S: Lane>(a: &Sym6<S>, shifts: Pair<S>) -> PairSym6<S> {
    let mut m = [[[S::zero(); 2]; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            m[r][c] = [a[r][c]; 2];
        }
        m[r][r] = [a[r][r] - shifts[0], a[r][r] - shifts[1]];
    }
    m
}

/// `x_pᵀ y_p` per lane.
#[inline(always)]
fn dot<S: Lane>(x: &PairVec6<S>, y: &PairVec6<S>) -> Pair<S> {
    let mut s = [S::zero(); 2];
    for r in 0..6 {
        for p in 0..2 {
            s[p] += x[r][p] * y[r][p];
        }
    }
    s
}

/// `x_pᵀ A x_p` per lane.
#[inline(always)]
fn quadratic_form<S: Lane>(a: &Sym6<S>, x: &PairVec6<S>) -> Pair<S> {
    let mut ax = [[S::zero(); 2]; 6];
    for r in 0..6 {
        for c in 0..6 {
            for p in 0..2 {
                ax[r][p] += a[r][c] * x[c][p];
            }
        }
    }
    dot(x, &ax)
}

/// One Rayleigh-quotient iteration step for each extreme, from the previous vectors
/// (lane 0 toward λ_max, lane 1 toward λ_min): the refined unit vectors and their quotients
/// `[ρ_max, ρ_min]`, a lower bound of λ_max and an upper bound of λ_min.
///
/// The shifted systems `(A − ρ I) y = x` are solved by `LDLᵀ` without pivoting: started from the
/// previous sample's eigenvectors, each `ρ` lies just inside its end of the spectrum, so `A − ρ_min I`
/// is positive definite and `A − ρ_max I` negative definite but for one tiny eigenvalue (the one
/// inverse iteration wants to amplify). A poor solve can only cost a certification, never a
/// wrong result.
#[inline(always)]
fn rayleigh_quotient_steps<S: Lane>(a: &Sym6<S>, x: &PairVec6<S>) -> (Pair<S>, PairVec6<S>) {
    let (xx, xax) = (dot(x, x), quadratic_form(a, x));
    let rho = [xax[0] / xx[0], xax[1] / xx[1]];
    let mut factors = shifted(a, rho);
    let (pivots, inv_pivots) = ldlt_in_place(&mut factors);
    let mut y = ldlt_solve(&factors, &inv_pivots, x);
    let (yy, yay) = (dot(&y, &y), quadratic_form(a, &y));
    let mut refined = [S::zero(); 2];
    for p in 0..2 {
        // A zero pivot means x is already an eigenvector to working precision: keep it.
        let singular = pivots.iter().fold(S::mask_splat(false), |any, d| S::mask_or(any, d[p].equal(S::zero())));
        let usable = S::mask_and(yy[p].is_finite(), yy[p].gt(S::zero()));
        let keep = S::mask_or(singular, S::mask_not(usable));
        for row in y.iter_mut().zip(x) {
            row.0[p] = S::select(keep, row.1[p], row.0[p]);
        }
        let norm_squared = S::select(keep, xx[p], yy[p]);
        let quotient = S::select(keep, rho[p] * xx[p], yay[p]);
        refined[p] = quotient / norm_squared;
        let inv_norm = S::one() / norm_squared.sqrt();
        for row in y.iter_mut() {
            row[p] *= inv_norm;
        }
    }
    (refined, y)
}

/// `m = L D Lᵀ` of both symmetric matrices, without pivoting, in place: on return the strictly
/// lower part of `m` holds the unit lower-triangular `L`s; the pivots `D` are returned, with
/// their reciprocals (for [`ldlt_solve`]: divisions are the slowest vector operation).
#[inline(always)]
fn ldlt_in_place<S: Lane>(l: &mut PairSym6<S>) -> (PairVec6<S>, PairVec6<S>) {
    let mut d = [[S::zero(); 2]; 6];
    let mut inv_d = [[S::zero(); 2]; 6];
    // Unrolled over the pivot index: every inner loop then has constant bounds and is unrolled
    // too (the rolled triangular loops cost more in branches than in arithmetic).
    unroll_six!(k => {
        d[k] = l[k][k];
        let inv = [S::one() / d[k][0], S::one() / d[k][1]];
        inv_d[k] = inv;
        // Schur complement of the pivot on the lower triangle, from the unscaled column k, bottom
        // row first: row i reads column k of rows k+1..=i only, so its own entry can then become L's.
        for i in (k + 1..6).rev() {
            let f = [l[i][k][0] * inv[0], l[i][k][1] * inv[1]];
            for c in k + 1..=i {
                for p in 0..2 {
                    l[i][c][p] -= f[p] * l[c][k][p];
                }
            }
            l[i][k] = f;
        }
    });
    (d, inv_d)
}

/// `y` with `L D Lᵀ y = x` per lane, from [`ldlt_in_place`]'s factors and reciprocal pivots.
#[inline(always)]
fn ldlt_solve<S: Lane>(l: &PairSym6<S>, inv_d: &PairVec6<S>, x: &PairVec6<S>) -> PairVec6<S> {
    let mut y = *x;
    unroll_six!(i => {
        for c in 0..i {
            for p in 0..2 {
                y[i][p] -= l[i][c][p] * y[c][p];
            }
        }
    });
    for i in 0..6 {
        for p in 0..2 {
            y[i][p] *= inv_d[i][p];
        }
    }
    unroll_six!(k => {
        let i = 5 - k;
        for r in i + 1..6 {
            for p in 0..2 {
                y[i][p] -= l[r][i][p] * y[r][p];
            }
        }
    });
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;
    use proptest::{prop_assert, prop_assert_eq};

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
        let fd = (euler_rate_matrix(b + bd * h, g + gd * h) - euler_rate_matrix(b - bd * h, g - gd * h)) / (2.0 * h);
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

    /// An orthogonal matrix from 36 entries (Q of their QR factorisation).
    fn orthogonal(entries: &[f64]) -> Mat6 {
        let q = Mat6::from_column_slice(entries).qr().q();
        assert_relative_eq!(q.transpose() * q, Mat6::identity(), epsilon = 1e-13);
        q
    }

    /// Forming `U Σ Vᵀ` in floating point perturbs it by ~ε σ_max, so σ_min — and any method's
    /// cond — is defined to ~ε cond only (64 ε cond covers 36-term rounding); forming `JᵀJ` adds
    /// ~ε cond² (16 ε cond²), and the certified bracket δ/2 (plus a floor).
    fn exactness_tolerance(cond: f64) -> f64 {
        1e-13 + TRACKER_BRACKET + 64.0 * f64::EPSILON * cond + 16.0 * f64::EPSILON * cond * cond
    }

    /// The agreement asked of cond where it is moderate (≤ 100; the paper's is ≈ 10): 1e-10 relative.
    const MODERATE_CONDITION: f64 = 1e2;
    const MODERATE_TOLERANCE: f64 = 1e-10;

    fn assert_condition_agrees(tracker: &mut ConditionTracker, m: &Mat6) {
        let svd = condition_number_svd(m);
        let ours = tracker.condition(m);
        // Beyond the tracker's limit the SVD answers: then only the SVD's own rounding.
        let tol = if svd <= MODERATE_CONDITION {
            MODERATE_TOLERANCE.min(exactness_tolerance(svd))
        } else if svd <= 1.01 * TRACKER_CONDITION_LIMIT {
            exactness_tolerance(svd)
        } else {
            0.0
        };
        assert!(ours.is_finite() && ours >= 1.0, "cond {ours}");
        assert!(
            (ours - svd).abs() <= tol * svd,
            "tracker {ours} vs SVD {svd}: relative {:e} > {tol:e}",
            (ours - svd).abs() / svd
        );
    }

    /// Singular values from log-uniform draws in [0, 1] scaled to span `10^decades`, optionally in
    /// equal pairs (σ₁ = σ₂, σ₃ = σ₄, σ₅ = σ₆: what symmetric designs give).
    fn singular_values(draws: &[f64], decades: f64, pairs: bool) -> Vec6 {
        let mut sv = Vec6::from_fn(|i, _| 10f64.powf(-decades * draws[if pairs { i / 2 * 2 } else { i }]));
        sv[0] = 1.0;
        if pairs {
            sv[1] = 1.0;
        }
        sv
    }

    #[test]
    fn tracker_is_scale_invariant_down_to_subnormal_entries() {
        // A largest entry below ~5.6e-309 has an infinite reciprocal: the scaling must divide then.
        let u = *Rotation3::from_euler_angles(0.3, -0.7, 1.9).matrix();
        let mut m = Mat6::from_diagonal(&Vec6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&u);
        let reference = condition_number_svd(&m);
        for scale in [1e-300, 1e-309, 1e-312, 1e300] {
            let cond = ConditionTracker::new().condition(&(m * scale));
            assert!((cond - reference).abs() <= 1e-9 * reference, "scale {scale:e}: {cond} vs {reference}");
        }
    }

    #[test]
    fn transposed_solve_rejects_a_zero_pivot() {
        let mut rank_five = Mat6::identity();
        rank_five[(3, 3)] = 0.0;
        assert_eq!(solve_transposed(&rank_five, &Vec6::repeat(1.0)), None);
        assert_eq!(solve_transposed(&Mat6::zeros(), &Vec6::repeat(1.0)), None);
    }

    proptest::proptest! {
        #[test]
        fn transposed_solve_satisfies_the_system_and_matches_nalgebra(
            entries in proptest::collection::vec(-1.0..1.0_f64, 36),
            rhs in proptest::collection::vec(-1e3..1e3_f64, 6),
        ) {
            let j = Mat6::from_column_slice(&entries);
            let b = Vec6::from_column_slice(&rhs);
            let reference = j.transpose().lu().solve(&b);
            let ours = solve_transposed(&j, &b);
            prop_assert_eq!(ours.is_some(), reference.is_some());
            if let (Some(x), Some(y)) = (ours, reference) {
                // Same pivots as nalgebra's partial pivoting: rounding-level agreement, scaled by cond.
                let tol = 1e-12 * condition_number_svd(&j) * (1.0 + y.amax());
                prop_assert!((x - y).amax() <= tol, "{} vs {}: {:e}", x, y, (x - y).amax());
                prop_assert!((j.transpose() * x - b).amax() <= 1e-9 * (1.0 + b.amax()) * condition_number_svd(&j));
            }
        }

        /// Four lanes with unrelated matrices (different pivot orders, so the per-lane fallback
        /// runs) and four lanes of one matrix slightly perturbed (lane 0's order serves all):
        /// every lane equals the one-lane solve bit for bit.
        #[test]
        fn lockstep_solve_equals_the_one_lane_solve_in_every_lane(
            entries in proptest::collection::vec(-1.0..1.0_f64, 4 * 36),
            rhs in proptest::collection::vec(-1e3..1e3_f64, 4 * 6),
            nearby in proptest::bool::ANY,
        ) {
            use crate::model::lane::{F64x4, BATCH};
            let matrix = |l: usize| {
                let base = if nearby { 0 } else { 36 * l };
                Mat6::from_fn(|r, c| entries[base + 6 * c + r] * if nearby { 1.0 + 1e-3 * entries[36 * l + 6 * c + r] } else { 1.0 })
            };
            let vector = |l: usize| Vec6::from_fn(|r, _| rhs[6 * l + r]);
            let j4 = Matrix6::<F64x4>::from_fn(|r, c| F64x4::from_lanes(|l| matrix(l)[(r, c)]));
            let b4 = Vector6::<F64x4>::from_fn(|r, _| F64x4::from_lanes(|l| vector(l)[r]));
            let (x4, regular) = solve_transposed_lanes(&j4, &b4);
            for l in 0..BATCH {
                let (x, ok) = solve_transposed_lanes(&matrix(l), &vector(l));
                prop_assert_eq!(F64x4::mask_lane(regular, l), ok);
                for r in 0..6 {
                    prop_assert_eq!(x4[r].lane(l).to_bits(), x[r].to_bits(), "lane {} row {}", l, r);
                }
            }
        }

        #[test]
        fn jacobi_condition_agrees_with_the_svd_on_random_matrices(
            u in proptest::collection::vec(-1.0..1.0_f64, 36),
            v in proptest::collection::vec(-1.0..1.0_f64, 36),
            draws in proptest::collection::vec(0.0..1.0_f64, 6),
            decades in 0.0..12.0_f64,
            pairs in proptest::bool::ANY,
        ) {
            let m = orthogonal(&u) * Mat6::from_diagonal(&singular_values(&draws, decades, pairs)) * orthogonal(&v).transpose();
            assert_condition_agrees(&mut ConditionTracker::new(), &m);
            // Warm start from an unrelated matrix (a discontinuity) converges to the same value.
            let mut tracker = ConditionTracker::new();
            tracker.condition(&orthogonal(&v));
            assert_condition_agrees(&mut tracker, &m);
        }

        #[test]
        fn jacobi_condition_agrees_with_the_svd_along_random_trajectories(
            u in proptest::collection::vec(-1.0..1.0_f64, 36),
            v in proptest::collection::vec(-1.0..1.0_f64, 36),
            rates in proptest::collection::vec(-1.0..1.0_f64, 36),
            draws in proptest::collection::vec(0.0..1.0_f64, 6),
            decades in 0.0..8.0_f64,
            pairs in proptest::bool::ANY,
            jump_at in 0usize..200,
        ) {
            // M(t) = U Σ Vᵀ + t Ṁ, sampled at 200 steps of 1e-3, with a jump to −M(t)ᵀ halfway
            // (same singular values, unrelated singular vectors: the warm start is then wrong).
            let m0 = orthogonal(&u) * Mat6::from_diagonal(&singular_values(&draws, decades, pairs)) * orthogonal(&v).transpose();
            let rate = Mat6::from_column_slice(&rates);
            let mut tracker = ConditionTracker::new();
            for k in 0..200 {
                let m = m0 + rate * (k as f64 * 1e-3);
                let m = if k >= jump_at && k < jump_at + 3 { -m.transpose() } else { m };
                assert_condition_agrees(&mut tracker, &m);
            }
        }
    }

    #[test]
    fn jacobi_condition_of_repeated_and_singular_matrices() {
        let mut tracker = ConditionTracker::new();
        assert_relative_eq!(tracker.condition(&Mat6::identity()), 1.0, epsilon = 1e-15);
        // Exactly repeated singular values, in a rotated basis.
        let q = *Rotation3::from_euler_angles(0.3, -0.7, 1.9).matrix();
        let mut r = Mat6::zeros();
        r.fixed_view_mut::<3, 3>(0, 0).copy_from(&q);
        r.fixed_view_mut::<3, 3>(3, 3).copy_from(&q.transpose());
        let m = r * Mat6::from_diagonal(&Vec6::new(2.0, 2.0, 2.0, 0.5, 0.5, 0.5)) * r.transpose();
        assert_relative_eq!(tracker.condition(&m), 4.0, max_relative = 1e-14);
        assert_eq!(tracker.condition(&Mat6::zeros()), CONDITION_CAP);
        let mut rank_five = m;
        rank_five.set_column(4, &m.column(1).clone_owned());
        assert_eq!(tracker.condition(&rank_five), CONDITION_CAP);
        let mut nan = m;
        nan[(2, 2)] = f64::NAN;
        assert_eq!(tracker.condition(&nan), CONDITION_CAP);
        assert_eq!(tracker.condition(&(m * f64::INFINITY)), CONDITION_CAP);
        // After the non-finite matrices, a cold start: still exact.
        assert_relative_eq!(tracker.condition(&m), 4.0, max_relative = 1e-14);
        // Scale invariance at extreme magnitudes (no over- or underflow of the squared norms).
        assert_relative_eq!(tracker.condition(&(m * 1e200)), 4.0, max_relative = 1e-14);
        assert_relative_eq!(tracker.condition(&(m * 1e-200)), 4.0, max_relative = 1e-14);
    }
}
