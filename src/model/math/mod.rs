//! Fixed-size linear algebra: the aliases, and one file per concern: rotations and Euler
//! rates (MODEL.md §1, §3), the 6×6 solves, condition numbers and the tracker.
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

/// `body` six times, with `$k` the constant 0, 1, …, 5.
macro_rules! unroll_six {
    ($k:ident => $body:block) => {
        unroll_six!(@each $k => $body; 0 1 2 3 4 5)
    };
    (@each $k:ident => $body:block; $($n:literal)*) => {{
        $({
            let $k: usize = $n;
            $body
        })*
    }};
}

mod condition;
mod rotation;
mod solve;
#[cfg(test)]
mod tests;

pub use condition::*;
pub use rotation::*;
pub use solve::*;

/// Skew-symmetric cross-product matrix: `skew(a) b = a × b`.
pub fn skew(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}
