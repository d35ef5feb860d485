//! Condition numbers of the Jacobian (Gram eigenvalues, SVD) and the warm-started
//! [`ConditionTracker`] along a trajectory.

use nalgebra::Matrix6;

use super::Mat6;
use crate::model::lane::Lane;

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

/// Certified `cond = σ_max/σ_min` (to the bound below) along a sequence of nearby matrices (a sampled trajectory),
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
///
/// **What "certified" guarantees in floating point** (n = 6, u = 2⁻⁵³, κ = the true
/// `σ_max/σ_min` of `J`, first order in u). The certificate is exact for the matrices the code
/// holds, not for `JᵀJ` itself: scaling `J` (≤ 2u per entry), forming `JᵀJ` (Weyl: ≤ n γ_n σ_max²),
/// rounding the Rayleigh quotients (≤ 2 n^{3/2} u σ_max²) and the backward error of the sign
/// tests' `LDLᵀ` (Higham, *Accuracy and Stability*, Thm 10.3: ≤ n γ_{n+2} σ_max², plus 2u σ_max²
/// for the shifts) each move an eigenvalue by at most a multiple of `u σ_max²`, about
/// 127 u σ_max² in all. So a certified answer κ̂ satisfies
/// `|κ̂ − κ| / κ ≤ δ/2 + 64 u (1 + κ²)`, δ = [`TRACKER_BRACKET`]: ≈ 5e-13 + 7e-15 κ²
/// (1.2e-12 at the paper's κ ≈ 10, 7e-9 at [`TRACKER_CONDITION_LIMIT`]). The κ² comes from
/// working on `JᵀJ`; it is a worst case (tests/model math: `exactness_tolerance`, against the
/// SVD). The warm start guarantees nothing about the value: it only proposes the vectors, and
/// every answer is certified on its own sample's matrix; a poor prediction costs speed (the
/// cold path), never accuracy. The cold path (nalgebra's symmetric eigensolver on `JᵀJ`) has the
/// same κ² form with the solver's unstated backward-error constant; the SVD beyond the limit is
/// O(u κ) with nalgebra's constant.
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
// Index loops over the fixed six keep the unrolled operation order of the lockstep kernel visible.
#[allow(clippy::needless_range_loop)]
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
// Index loops over the fixed six keep the unrolled operation order of the lockstep kernel visible.
#[allow(clippy::needless_range_loop)]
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
