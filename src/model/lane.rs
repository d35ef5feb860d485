//! The number type of the physics kernels: one sample (`f64`) or several samples in lockstep
//! ([`F64x4`]).
//!
//! The per-sample kernels (inverse kinematics, the three dynamics models, the `J_xᵀ` solve, the
//! cond(J_x) tracker) are latency-bound chains of dependent floating-point operations. Written
//! once over a [`Lane`], they run either on one sample or on four independent samples at once:
//! each operation then acts on four numbers (two SSE2 instructions on baseline x86-64), and the
//! four dependency chains hide each other's latency. Every lane performs exactly the operations
//! the `f64` instance performs, in the same order (Rust never contracts `a * b + c` into an FMA),
//! so a lane's results equal the `f64` kernel's bit for bit.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use nalgebra::{Matrix3, Vector3, Vector6};
use num_traits::{One, Zero};

/// A real number, or several in lockstep: everything the kernels do to a quantity.
///
/// Comparisons return a [`Lane::Mask`] (one truth value per lane); data-dependent choices are
/// [`Lane::select`]s, never branches, so all lanes follow one instruction stream.
pub trait Lane:
    nalgebra::Scalar
    + Copy
    + Default
    + Zero
    + One
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Mul<f64, Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// One truth value per lane.
    type Mask: Copy + Debug + PartialEq;
    /// Number of samples carried.
    const LANES: usize;

    /// The same value in every lane.
    fn splat(x: f64) -> Self;
    /// Lane `j`.
    fn lane(self, j: usize) -> f64;
    /// The lanes from `f(0), f(1), …`.
    fn from_lanes(f: impl FnMut(usize) -> f64) -> Self;

    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// Lane-wise `f64::signum` (±1 by the sign bit, so `-0.0` gives −1; NaN stays NaN).
    fn signum(self) -> Self;
    /// Lane-wise maximum (as `f64::max`).
    fn max(self, other: Self) -> Self;

    fn lt(self, other: Self) -> Self::Mask;
    fn gt(self, other: Self) -> Self::Mask;
    fn ge(self, other: Self) -> Self::Mask;
    fn equal(self, other: Self) -> Self::Mask;
    fn is_finite(self) -> Self::Mask;
    fn is_nan(self) -> Self::Mask;

    /// Per lane, `if mask { yes } else { no }`.
    fn select(mask: Self::Mask, yes: Self, no: Self) -> Self;
    fn mask_and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn mask_or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn mask_not(a: Self::Mask) -> Self::Mask;
    /// The mask's value in lane `j`.
    fn mask_lane(mask: Self::Mask, j: usize) -> bool;
    fn mask_splat(value: bool) -> Self::Mask;
    /// The mask whose lane `j` is `f(j)`.
    fn mask_from_lanes(f: impl FnMut(usize) -> bool) -> Self::Mask;
    /// True in every lane.
    fn all(mask: Self::Mask) -> bool;
    /// True in some lane.
    fn any(mask: Self::Mask) -> bool;

    /// `mask` with lane `j` replaced by `value`.
    #[inline(always)]
    fn mask_with_lane(mask: Self::Mask, j: usize, value: bool) -> Self::Mask {
        Self::mask_from_lanes(|i| if i == j { value } else { Self::mask_lane(mask, i) })
    }

    /// This value with lane `j` replaced by `value`.
    #[inline(always)]
    fn with_lane(self, j: usize, value: f64) -> Self {
        Self::from_lanes(|i| if i == j { value } else { self.lane(i) })
    }
}

impl Lane for f64 {
    type Mask = bool;
    const LANES: usize = 1;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn from_lanes(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn signum(self) -> Self {
        f64::signum(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn ge(self, other: Self) -> bool {
        self >= other
    }
    #[inline(always)]
    fn equal(self, other: Self) -> bool {
        self == other
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
    #[inline(always)]
    fn select(mask: bool, yes: Self, no: Self) -> Self {
        if mask {
            yes
        } else {
            no
        }
    }
    #[inline(always)]
    fn mask_and(a: bool, b: bool) -> bool {
        a & b
    }
    #[inline(always)]
    fn mask_or(a: bool, b: bool) -> bool {
        a | b
    }
    #[inline(always)]
    fn mask_not(a: bool) -> bool {
        !a
    }
    #[inline(always)]
    fn mask_lane(mask: bool, _: usize) -> bool {
        mask
    }
    #[inline(always)]
    fn mask_splat(value: bool) -> bool {
        value
    }
    #[inline(always)]
    fn mask_from_lanes(mut f: impl FnMut(usize) -> bool) -> bool {
        f(0)
    }
    #[inline(always)]
    fn all(mask: bool) -> bool {
        mask
    }
    #[inline(always)]
    fn any(mask: bool) -> bool {
        mask
    }
}

/// Number of samples an [`F64x4`] carries.
pub const BATCH: usize = 4;

/// Four samples' values of one quantity, operated on in lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C, align(32))]
pub struct F64x4(pub [f64; BATCH]);

/// Per-lane truth values of an [`F64x4`] comparison: all bits set (true) or clear (false), so
/// [`Lane::select`] is a bitwise blend the compiler keeps in vector registers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mask4(pub [u64; BATCH]);

impl F64x4 {
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        F64x4(std::array::from_fn(|j| f(self.0[j])))
    }
    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let (a, b) = (self.0, other.0);
        F64x4(std::array::from_fn(|j| f(a[j], b[j])))
    }
    #[inline(always)]
    fn compare(self, other: Self, f: impl Fn(f64, f64) -> bool) -> Mask4 {
        let (a, b) = (self.0, other.0);
        let m = |x: bool| if x { u64::MAX } else { 0 };
        Mask4(std::array::from_fn(|j| m(f(a[j], b[j]))))
    }
}

impl Mask4 {
    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(u64, u64) -> u64) -> Self {
        let (a, b) = (self.0, other.0);
        Mask4(std::array::from_fn(|j| f(a[j], b[j])))
    }
}

macro_rules! lane_binary_ops {
    ($($trait:ident $method:ident $assign_trait:ident $assign_method:ident $op:tt),*) => {$(
        impl $trait for F64x4 {
            type Output = F64x4;
            #[inline(always)]
            fn $method(self, other: F64x4) -> F64x4 {
                self.zip(other, |a, b| a $op b)
            }
        }
        impl $assign_trait for F64x4 {
            #[inline(always)]
            fn $assign_method(&mut self, other: F64x4) {
                *self = self.zip(other, |a, b| a $op b);
            }
        }
    )*};
}
lane_binary_ops!(Add add AddAssign add_assign +, Sub sub SubAssign sub_assign -, Mul mul MulAssign mul_assign *, Div div DivAssign div_assign /);

impl Mul<f64> for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn mul(self, other: f64) -> F64x4 {
        self.map(|a| a * other)
    }
}

impl Neg for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn neg(self) -> F64x4 {
        self.map(|a| -a)
    }
}

impl Zero for F64x4 {
    #[inline(always)]
    fn zero() -> Self {
        F64x4([0.0; BATCH])
    }
    fn is_zero(&self) -> bool {
        self.0.iter().all(|x| *x == 0.0)
    }
}

impl One for F64x4 {
    #[inline(always)]
    fn one() -> Self {
        F64x4([1.0; BATCH])
    }
}

impl Lane for F64x4 {
    type Mask = Mask4;
    const LANES: usize = BATCH;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        F64x4([x; BATCH])
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        self.0[j]
    }
    #[inline(always)]
    fn from_lanes(mut f: impl FnMut(usize) -> f64) -> Self {
        F64x4([f(0), f(1), f(2), f(3)])
    }
    #[inline(always)]
    fn with_lane(self, j: usize, value: f64) -> Self {
        let mut lanes = self.0;
        lanes[j] = value;
        F64x4(lanes)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        self.map(f64::abs)
    }
    #[inline(always)]
    fn signum(self) -> Self {
        self.map(f64::signum)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        self.zip(other, f64::max)
    }
    #[inline(always)]
    fn lt(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a < b)
    }
    #[inline(always)]
    fn gt(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a > b)
    }
    #[inline(always)]
    fn ge(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a >= b)
    }
    #[inline(always)]
    fn equal(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a == b)
    }
    #[inline(always)]
    fn is_finite(self) -> Mask4 {
        // |x| < ∞ is false for ±∞ and NaN.
        self.abs().compare(F64x4::splat(f64::INFINITY), |a, b| a < b)
    }
    #[inline(always)]
    fn is_nan(self) -> Mask4 {
        self.compare(self, |a, b| a != b)
    }
    #[inline(always)]
    fn select(mask: Mask4, yes: Self, no: Self) -> Self {
        let blend = |j: usize| f64::from_bits((yes.0[j].to_bits() & mask.0[j]) | (no.0[j].to_bits() & !mask.0[j]));
        F64x4(std::array::from_fn(blend))
    }
    #[inline(always)]
    fn mask_and(a: Mask4, b: Mask4) -> Mask4 {
        a.zip(b, |x, y| x & y)
    }
    #[inline(always)]
    fn mask_or(a: Mask4, b: Mask4) -> Mask4 {
        a.zip(b, |x, y| x | y)
    }
    #[inline(always)]
    fn mask_not(a: Mask4) -> Mask4 {
        Mask4(a.0.map(|x| !x))
    }
    #[inline(always)]
    fn mask_lane(mask: Mask4, j: usize) -> bool {
        mask.0[j] != 0
    }
    #[inline(always)]
    fn mask_splat(value: bool) -> Mask4 {
        Mask4([if value { u64::MAX } else { 0 }; BATCH])
    }
    #[inline(always)]
    fn mask_from_lanes(mut f: impl FnMut(usize) -> bool) -> Mask4 {
        Mask4(std::array::from_fn(|j| if f(j) { u64::MAX } else { 0 }))
    }
    #[inline(always)]
    fn all(mask: Mask4) -> bool {
        mask.0.iter().all(|x| *x != 0)
    }
    #[inline(always)]
    fn any(mask: Mask4) -> bool {
        mask.0.iter().any(|x| *x != 0)
    }
}

/// Run `work` with the widest vector instructions this CPU has: with AVX2 (one instruction
/// per [`F64x4`] operation instead of two) where available, else with the baseline SSE2.
///
/// The engine's batch loops run inside; the kernels they call are `#[inline(always)]` so that
/// they are compiled into both variants. Results are the same bit for bit: each lane performs
/// the same IEEE operations either way (no FMA contraction, correctly rounded `sqrt` and `/`).
#[inline(always)]
pub fn with_widest_lanes<R>(work: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn with_avx2<R>(work: impl FnOnce() -> R) -> R {
            work()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { with_avx2(work) };
        }
    }
    work()
}

/// `m v`, written out: nalgebra's generic product is not inlined into the AVX2 variant of
/// [`with_widest_lanes`]. Same operations in the same order as nalgebra's (column by column).
#[inline(always)]
pub fn mat_vec<S: Lane>(m: &Matrix3<S>, v: &Vector3<S>) -> Vector3<S> {
    let row = |r: usize| m[(r, 0)] * v.x + m[(r, 1)] * v.y + m[(r, 2)] * v.z;
    Vector3::new(row(0), row(1), row(2))
}

/// `a b`, column by column with [`mat_vec`].
#[inline(always)]
pub fn mat_mat<S: Lane>(a: &Matrix3<S>, b: &Matrix3<S>) -> Matrix3<S> {
    // Not `[0, 1, 2].map(..)` nor `from_columns`: neither is inlined (measured: 1.6 % of a cycle);
    // nor a closure, which was compiled apart from the AVX2 caller (3 % of a long cycle).
    let (c0, c1, c2) = (mat_column(a, b, 0), mat_column(a, b, 1), mat_column(a, b, 2));
    Matrix3::new(c0.x, c1.x, c2.x, c0.y, c1.y, c2.y, c0.z, c1.z, c2.z)
}

/// Column `c` of `a b`.
#[inline(always)]
fn mat_column<S: Lane>(a: &Matrix3<S>, b: &Matrix3<S>, c: usize) -> Vector3<S> {
    mat_vec(a, &Vector3::new(b[(0, c)], b[(1, c)], b[(2, c)]))
}

/// The zero 6-vector, entry by entry: nalgebra's `zeros()` and `Default` fill through an
/// iterator that is not flattened for [`F64x4`] (measured: 7 % of a cycle).
#[inline(always)]
pub fn zeros6<S: Lane>() -> Vector6<S> {
    let z = S::zero();
    Vector6::new(z, z, z, z, z, z)
}

/// The zero 3-vector, as [`zeros6`].
#[inline(always)]
pub fn zeros3<S: Lane>() -> Vector3<S> {
    let z = S::zero();
    Vector3::new(z, z, z)
}

/// A design constant, the same in every lane.
#[inline(always)]
pub fn splat3<S: Lane>(v: &Vector3<f64>) -> Vector3<S> {
    v.map(S::splat)
}

/// A 3×3 design constant, the same in every lane.
#[inline(always)]
pub fn splat33<S: Lane>(m: &Matrix3<f64>) -> Matrix3<S> {
    m.map(S::splat)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_compute_as_f64_does() {
        let a = F64x4([1.5, -2.0, 0.0, f64::INFINITY]);
        let b = F64x4([0.5, 3.0, -3.0, 1.0]);
        for j in 0..BATCH {
            let (x, y) = (a.0[j], b.0[j]);
            assert_eq!((a + b).0[j].to_bits(), (x + y).to_bits());
            assert_eq!((a / b).0[j].to_bits(), (x / y).to_bits());
            assert_eq!(Lane::signum(a).0[j].to_bits(), x.signum().to_bits());
            assert_eq!(F64x4::mask_lane(a.gt(b), j), x > y);
            assert_eq!(F64x4::mask_lane(Lane::is_finite(a), j), x.is_finite());
            assert_eq!(F64x4::select(a.lt(b), a, b).0[j], if x < y { x } else { y });
        }
        let nan = F64x4([f64::NAN, 1.0, 2.0, 3.0]);
        assert!(F64x4::mask_lane(Lane::is_nan(nan), 0) && !F64x4::mask_lane(Lane::is_nan(nan), 1));
        assert!(!F64x4::mask_lane(Lane::is_finite(nan), 0));
    }
}
