//! The causal filters of the estimator (MODEL.md §9.2): Savitzky–Golay weights over a trailing
//! window, and the median of the spike detector's absolute deviations.

use nalgebra::{SMatrix, SVector};

/// Weights of a least-squares polynomial over a window evaluated at one time: value, first and
/// second derivative (MODEL.md §9.2). Window times are scaled to τ ∈ [−1, 0] by the span.
pub(super) fn sg_weights(
    times: impl ExactSizeIterator<Item = f64> + Clone,
    at: f64,
    order: usize,
    out: &mut [Vec<f64>; 3],
) {
    type M5 = SMatrix<f64, 5, 5>;
    type V5 = SVector<f64, 5>;
    let n = times.len();
    for w in out.iter_mut() {
        w.clear();
    }
    let mut it = times.clone();
    let first = it.next().unwrap_or(at);
    let span = (at - first).abs().max(f64::MIN_POSITIVE);
    // An order the window supports: at most n − 1.
    let m = order.min(n.saturating_sub(1)) + 1;
    let powers = |t: f64| {
        let tau = (t - at) / span;
        let mut v = V5::zeros();
        let mut p = 1.0;
        for c in 0..m {
            v[c] = p;
            p *= tau;
        }
        v
    };
    let mut gram = M5::identity();
    for c in 0..m {
        gram[(c, c)] = 0.0;
    }
    for t in times.clone() {
        let v = powers(t);
        gram += v * v.transpose();
    }
    for c in m..5 {
        gram[(c, c)] = 1.0;
    }
    let Some(chol) = gram.cholesky() else {
        // Not reachable with distinct times; keep the last value and zero derivatives.
        for (j, w) in out.iter_mut().enumerate() {
            w.extend((0..n).map(|i| if j == 0 && i + 1 == n { 1.0 } else { 0.0 }));
        }
        return;
    };
    // At τ = 0 the value is c₀, the derivatives c₁/span and 2c₂/span².
    let scale = [1.0, 1.0 / span, 2.0 / (span * span)];
    for (j, w) in out.iter_mut().enumerate() {
        if j >= m {
            w.extend(std::iter::repeat_n(0.0, n));
            continue;
        }
        let u = chol.solve(&V5::from_fn(|r, _| if r == j { 1.0 } else { 0.0 }));
        w.extend(times.clone().map(|t| u.dot(&powers(t)) * scale[j]));
    }
}

/// The median of `values` (reordered), which is not empty.
pub(super) fn median(values: &mut [f64]) -> f64 {
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    let m = *m;
    if values.len() % 2 == 1 {
        m
    } else {
        let below = values[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (m + below)
    }
}
