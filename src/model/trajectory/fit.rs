//! Least-squares fit of a harmonic trajectory (MODEL.md §2, the seed's eq. 51 fit to Table 2).
//!
//! For a given ω and order K, each pose coordinate `q_j` is fitted by
//! `c0_j + Σ_{k=1..K} a_kj cos kωt + b_kj sin kωt`: a linear least-squares problem `A c ≈ y`
//! with `A` = [1, cos ωt, sin ωt, …, cos Kωt, sin Kωt]. It is solved by Householder QR of the
//! augmented matrix `[A | Y]` (never the normal equations), streamed in blocks of rows so the
//! memory is O(K²) whatever the number of samples: `R ← qr([R; next rows]).R`. The top-left
//! block of the final triangle is `R_A`, the top-right `Qᵀ Y`, and the bottom-right block holds
//! the residual norms.
//!
//! **ω estimation** (when ω is not given), a bounded two-stage search:
//! 1. Coarse grid on `[ω_lo, ω_hi]`, default `ω_lo = 2π/span` (the samples must hold at least one
//!    period) and `ω_hi = π/(K·Δt̄)` (the K-th harmonic below the Nyquist rate of the mean spacing
//!    `Δt̄`), spacing `δ = π/(4 K span)` (an eighth of the K-th harmonic's spectral lobe
//!    `2π/(K span)`). The score of a candidate is the harmonic-sum periodogram
//!    `Σ_j Σ_k |Σ_i (q_ij − q̄_j) e^{−ikωt_i}|²`: it peaks where the K harmonics of ω carry the
//!    signal. At most [`MAX_OMEGA_CANDIDATES`] candidates and [`MAX_SEARCH_WORK`] sample·harmonic
//!    evaluations, else the request must give ω or a narrower range.
//! 2. Around each of the [`SEARCH_PEAKS`] highest local maxima ω*, golden-section minimisation of
//!    the order-K residual sum of squares on `[ω* − δ, ω* + δ]`, at most
//!    [`MAX_GOLDEN_ITERATIONS`] steps, down to a relative width of [`OMEGA_REL_TOL`]. The lowest
//!    residual wins; near-ties (a sub-multiple ω/m fits as well when the model has room for the
//!    harmonics of ω) go to the largest ω, the shortest period that explains the samples.

use nalgebra::DMatrix;

use super::harmonic::{Harmonic, MAX_HARMONICS};
use crate::model::math::Vec6;
use crate::model::validation::{finite, positive, ValidationError};

/// Rows added to the streamed QR per step.
const BLOCK_ROWS: usize = 256;
/// `R_A` with `min |R_ii| ≤ this · max |R_ii|` is rank deficient: ω aliases with the sampling.
const RANK_TOL: f64 = 1e-10;
/// Most grid candidates of the coarse ω search.
pub const MAX_OMEGA_CANDIDATES: usize = 50_000;
/// Most `candidates × samples × harmonics` terms of the coarse ω search (≈ 1 s of work).
pub const MAX_SEARCH_WORK: f64 = 2e8;
/// Most `fits × samples × (2K + 7)²` flops of all least-squares fits of one request.
pub const MAX_FIT_WORK: f64 = 5e9;
/// Periodogram peaks refined by golden section.
pub const SEARCH_PEAKS: usize = 5;
/// Steps of the golden-section refinement (0.618⁸⁰ ≈ 2e-17 of the bracket).
pub const MAX_GOLDEN_ITERATIONS: usize = 80;
/// Refinement stops when the bracket is narrower than this share of ω.
pub const OMEGA_REL_TOL: f64 = 1e-14;

/// How ω is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OmegaChoice {
    /// Known ω (rad/s).
    Given(f64),
    /// Estimated, optionally within `[lo, hi]` (rad/s).
    Estimate(Option<(f64, f64)>),
}

/// A fitted harmonic and how well it fits.
#[derive(Debug, Clone, PartialEq)]
pub struct HarmonicFit {
    pub harmonic: Harmonic,
    /// True when ω was estimated from the samples.
    pub omega_estimated: bool,
    /// Root-mean-square residual per coordinate (m, m, m, rad, rad, rad).
    pub residual_rms: Vec6,
    /// Largest absolute residual per coordinate.
    pub residual_max_abs: Vec6,
    /// Coefficient of determination per coordinate, `1 − RSS/TSS`; 1 for a constant coordinate
    /// the fit reproduces.
    pub r_squared: Vec6,
}

/// Fit an order-`order` harmonic to `(t, q)`. Field paths: `order`, `omega`, `omega_range`, `t`.
pub fn fit_harmonic(t: &[f64], q: &[Vec6], order: usize, omega: OmegaChoice) -> Result<HarmonicFit, ValidationError> {
    if order > MAX_HARMONICS {
        return Err(ValidationError::new("order", format!("at most {MAX_HARMONICS} harmonics, got {order}")));
    }
    let unknowns = 2 * order + 1;
    if t.len() != q.len() || t.len() < unknowns.max(super::spline::MIN_KNOTS) {
        return Err(ValidationError::new(
            "t",
            format!(
                "{} samples for {unknowns} coefficients per coordinate: need at least {}",
                t.len(),
                unknowns.max(super::spline::MIN_KNOTS)
            ),
        ));
    }
    let span = t[t.len() - 1] - t[0];
    let fits = if matches!(omega, OmegaChoice::Given(_)) {
        1.0
    } else {
        SEARCH_PEAKS as f64 * (MAX_GOLDEN_ITERATIONS as f64 + 2.0) + 1.0
    };
    if fits * t.len() as f64 * ((unknowns + 6) as f64).powi(2) > MAX_FIT_WORK {
        return Err(ValidationError::new(
            "order",
            format!("a fit of order {order} on {} samples is over the work bound ({MAX_FIT_WORK:e} flops); lower `order`, use fewer samples or give `omega`", t.len()),
        ));
    }
    let (omega, estimated) = match omega {
        OmegaChoice::Given(w) => (positive("omega", w)?, false),
        OmegaChoice::Estimate(_) if order == 0 => {
            return Err(ValidationError::new("order", "ω can only be estimated for order ≥ 1; give `omega`"))
        }
        OmegaChoice::Estimate(range) => (estimate_omega(t, q, order, span, range)?, true),
    };
    let coefficients = solve(t, q, omega, order)?.coefficients;
    let harmonic = Harmonic::new(
        omega,
        coefficients[0],
        (0..order).map(|k| coefficients[1 + 2 * k]).collect(),
        (0..order).map(|k| coefficients[2 + 2 * k]).collect(),
    )?;
    let (residual_rms, residual_max_abs, r_squared) = quality(t, q, &harmonic);
    Ok(HarmonicFit { harmonic, omega_estimated: estimated, residual_rms, residual_max_abs, r_squared })
}

/// Residual statistics, computed from the fitted series evaluated at the samples.
fn quality(t: &[f64], q: &[Vec6], h: &Harmonic) -> (Vec6, Vec6, Vec6) {
    let n = t.len() as f64;
    let mean = q.iter().fold(Vec6::zeros(), |s, r| s + r) / n;
    let (mut rss, mut tss, mut max_abs) = (Vec6::zeros(), Vec6::zeros(), Vec6::zeros());
    for (ti, qi) in t.iter().zip(q) {
        let r = qi - h.state(*ti).q;
        rss += r.component_mul(&r);
        let d = qi - mean;
        tss += d.component_mul(&d);
        max_abs = max_abs.zip_map(&r, |m, x| m.max(x.abs()));
    }
    let rms = rss.map(|s| (s / n).sqrt());
    let r_squared = Vec6::from_fn(|j, _| {
        // A coordinate constant to rounding (TSS at the level of ε²·n·(1 + |mean|)²) has nothing to explain.
        let floor = n * (1e-12 * (1.0 + mean[j].abs())).powi(2);
        if tss[j] <= floor {
            if rss[j] <= floor {
                1.0
            } else {
                0.0
            }
        } else {
            1.0 - rss[j] / tss[j]
        }
    });
    (rms, max_abs, r_squared)
}

/// Coefficient rows: `[c0, a1, b1, a2, b2, …]`, and the total residual sum of squares.
struct Solution {
    coefficients: Vec<Vec6>,
    rss: f64,
}

/// Streamed Householder QR of `[A | Y]` for one ω.
fn solve(t: &[f64], q: &[Vec6], omega: f64, order: usize) -> Result<Solution, ValidationError> {
    let p = 2 * order + 1;
    let cols = p + 6;
    let mut tri = DMatrix::<f64>::zeros(0, cols);
    for (tb, qb) in t.chunks(BLOCK_ROWS).zip(q.chunks(BLOCK_ROWS)) {
        crate::model::progress::work(tb.len() as u64)?; // a unit per least-squares row (model/progress.rs)
        let mut stacked = DMatrix::<f64>::zeros(tri.nrows() + tb.len(), cols);
        stacked.rows_mut(0, tri.nrows()).copy_from(&tri);
        for (i, (ti, qi)) in tb.iter().zip(qb).enumerate() {
            let row = tri.nrows() + i;
            stacked[(row, 0)] = 1.0;
            for k in 1..=order {
                let (s, c) = (k as f64 * omega * ti).sin_cos();
                stacked[(row, 2 * k - 1)] = c;
                stacked[(row, 2 * k)] = s;
            }
            for j in 0..6 {
                stacked[(row, p + j)] = qi[j];
            }
        }
        tri = stacked.qr().r();
    }
    let r_a = tri.view((0, 0), (p, p)).into_owned();
    let diag = r_a.diagonal().map(f64::abs);
    // Rank deficient unless min > tol·max; a NaN on either side also fails the test.
    if !matches!(diag.min().partial_cmp(&(RANK_TOL * diag.max())), Some(std::cmp::Ordering::Greater)) {
        return Err(ValidationError::new(
            "omega",
            format!(
                "ω = {omega} rad/s with order {order} is not determined by these samples (its harmonics alias with the sampling \
                 or the samples cover too little of a period)"
            ),
        ));
    }
    let qty = tri.view((0, p), (p, 6)).into_owned();
    let c = r_a
        .solve_upper_triangular(&qty)
        .ok_or_else(|| ValidationError::new("omega", "singular least-squares problem"))?;
    let rss = if tri.nrows() > p { tri.view((p, p), (tri.nrows() - p, 6)).norm_squared() } else { 0.0 };
    let coefficients = (0..p).map(|r| Vec6::from_fn(|j, _| c[(r, j)])).collect();
    Ok(Solution { coefficients, rss })
}

/// Two-stage bounded ω search (module docs).
fn estimate_omega(
    t: &[f64],
    q: &[Vec6],
    order: usize,
    span: f64,
    range: Option<(f64, f64)>,
) -> Result<f64, ValidationError> {
    let n = t.len();
    let k = order as f64;
    let (lo, hi) = match range {
        Some((lo, hi)) => {
            positive("omega_range[0]", lo)?;
            finite("omega_range[1]", hi)?;
            if hi <= lo {
                return Err(ValidationError::new(
                    "omega_range",
                    format!("must be [min, max] with max > min, got [{lo}, {hi}]"),
                ));
            }
            (lo, hi)
        }
        None => (std::f64::consts::TAU / span, std::f64::consts::PI * (n - 1) as f64 / (k * span)),
    };
    if hi <= lo {
        return Err(ValidationError::new(
            "t",
            "too few samples per period to estimate ω at this order; give `omega` or lower `order`",
        ));
    }
    let delta = std::f64::consts::PI / (4.0 * k * span);
    let candidates = ((hi - lo) / delta).ceil() + 1.0;
    let work = candidates * n as f64 * k;
    if !(candidates <= MAX_OMEGA_CANDIDATES as f64 && work <= MAX_SEARCH_WORK) {
        return Err(ValidationError::new(
            "omega",
            format!(
                "estimating ω over [{lo:.6}, {hi:.6}] rad/s needs {candidates:.0} trial frequencies on {n} samples, over the bound \
                 ({MAX_OMEGA_CANDIDATES} trials, {MAX_SEARCH_WORK:e} evaluations); give `omega` or a narrower `omega_range`"
            ),
        ));
    }

    // Stage 1: harmonic-sum periodogram on the grid.
    let mean = q.iter().fold(Vec6::zeros(), |s, r| s + r) / n as f64;
    let centred: Vec<Vec6> = q.iter().map(|r| r - mean).collect();
    let count = candidates as usize;
    let grid = |c: usize| (lo + c as f64 * delta).min(hi);
    let scores: Vec<f64> = (0..count)
        .map(|c| {
            // A unit per 64 sample·harmonic products (model/progress.rs).
            crate::model::progress::work(1 + (n * order) as u64 / 64)?;
            let w = grid(c);
            Ok((1..=order)
                .map(|h| {
                    let (mut re, mut im) = (Vec6::zeros(), Vec6::zeros());
                    for (ti, yi) in t.iter().zip(&centred) {
                        let (s, co) = (h as f64 * w * ti).sin_cos();
                        re += yi * co;
                        im -= yi * s;
                    }
                    re.norm_squared() + im.norm_squared()
                })
                .sum())
        })
        .collect::<Result<_, crate::model::progress::Cancelled>>()?;
    // `f64::max` skips NaN and the fold starts at 0, so the maximum is a number, never NaN.
    if scores.iter().copied().fold(0.0, f64::max) <= 0.0 {
        return Err(ValidationError::new(
            "t",
            "the samples do not vary: there is no frequency to estimate; give `omega`",
        ));
    }
    // The few highest local maxima: a sub-multiple of ω can score almost as high as ω itself.
    let mut peaks: Vec<usize> = (0..count)
        .filter(|&c| (c == 0 || scores[c] >= scores[c - 1]) && (c + 1 == count || scores[c] >= scores[c + 1]))
        .collect();
    peaks.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    peaks.truncate(SEARCH_PEAKS);

    // Stage 2: golden section on the order-K residual around each peak.
    let refined: Vec<(f64, f64)> =
        peaks.iter().map(|&c| golden_section(t, q, order, grid(c), delta, lo)).collect::<Result<_, _>>()?;
    let best_rss = refined.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    // Ties (within what p extra parameters would explain, or rounding): the largest ω, i.e. the
    // shortest period that explains the samples, is the fundamental.
    let p = (2 * order + 1) as f64;
    let scale = q.iter().fold(0.0_f64, |m, r| m.max(r.amax()));
    let tie = best_rss * (1.0 + 2.0 * p / (n as f64 - p).max(1.0)) + n as f64 * (1e-12 * (1.0 + scale)).powi(2);
    refined
        .iter()
        .filter(|r| r.1 <= tie)
        .map(|r| r.0)
        .fold(None, |m: Option<f64>, w| Some(m.map_or(w, |m| m.max(w))))
        .ok_or_else(|| ValidationError::new("omega", "ω could not be estimated from these samples; give `omega`"))
}

/// Golden-section minimisation of the residual sum of squares over `[centre − δ, centre + δ]`:
/// returns `(ω, RSS)`; an ω the samples do not determine scores ∞, a cancellation is an error.
fn golden_section(
    t: &[f64],
    q: &[Vec6],
    order: usize,
    centre: f64,
    delta: f64,
    lo: f64,
) -> Result<(f64, f64), ValidationError> {
    let rss = |w: f64| match solve(t, q, w, order) {
        Ok(s) => Ok(s.rss),
        Err(e) if e.is_cancelled() => Err(e),
        Err(_) => Ok(f64::INFINITY),
    };
    let (mut a, mut b) = ((centre - delta).max(lo * 0.5), centre + delta);
    let g = (5.0_f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (rss(x1)?, rss(x2)?);
    for _ in 0..MAX_GOLDEN_ITERATIONS {
        if b - a <= OMEGA_REL_TOL * b {
            break;
        }
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = rss(x1)?;
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = rss(x2)?;
        }
    }
    Ok(if f1 <= f2 { (x1, f1) } else { (x2, f2) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_series_with_and_without_omega() {
        let h = Harmonic::new(
            2.3,
            Vec6::new(0.1, 0.0, 0.45, 0.0, 0.01, 0.0),
            vec![Vec6::new(0.01, 0.0, 0.0, 0.02, 0.0, 0.0), Vec6::new(0.0, 0.003, 0.0, 0.0, 0.0, 0.001)],
            vec![Vec6::new(0.0, -0.01, 0.0, 0.0, 0.03, 0.0), Vec6::zeros()],
        )
        .unwrap();
        let t: Vec<f64> = (0..700).map(|k| k as f64 * 0.013).collect();
        let q: Vec<Vec6> = t.iter().map(|&s| h.state(s).q).collect();
        for choice in [OmegaChoice::Given(2.3), OmegaChoice::Estimate(None)] {
            let fit = fit_harmonic(&t, &q, 2, choice).unwrap();
            assert!((fit.harmonic.omega - 2.3).abs() < 1e-10, "{choice:?}: {}", fit.harmonic.omega);
            for (got, want) in fit.harmonic.cos.iter().chain(&fit.harmonic.sin).zip(h.cos.iter().chain(&h.sin)) {
                assert!((got - want).amax() < 1e-9, "{choice:?}");
            }
            assert!(fit.r_squared.iter().all(|r| (r - 1.0).abs() < 1e-12));
        }
    }

    #[test]
    fn bounds_the_search() {
        let t: Vec<f64> = (0..100_000).map(|k| k as f64 * 1e-3).collect();
        let q = vec![Vec6::zeros(); t.len()];
        assert_eq!(fit_harmonic(&t, &q, 1, OmegaChoice::Estimate(None)).unwrap_err().field, "omega");
        assert_eq!(fit_harmonic(&t[..10], &q[..10], 65, OmegaChoice::Given(1.0)).unwrap_err().field, "order");
    }
}
