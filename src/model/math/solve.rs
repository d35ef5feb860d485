//! The 6×6 linear solves `Jᵀ x = b` (LU with partial pivoting, lockstep over lanes).

use nalgebra::{Matrix6, Vector6};

use super::{Mat6, Vec6};
use crate::model::lane::Lane;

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
