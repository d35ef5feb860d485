//! Size reduction over n crushing zones and the crushing energy (MODEL.md §6–7, seed eq. 46–50, 53).
//!
//! | module | what |
//! |---|---|
//! | [`classes`] | sieve series, size classes, distributions, P80/F80, spread σ |
//! | [`laws`] | Rosin–Rammler, Gates–Gaudin–Schuhmann, √2 sieve series |
//! | [`selection`] | King/Whiten selection ramp `S_k` |
//! | [`breakage`] | breakage law of seed eq. 49 and the matrix `B_k` |
//! | [`zones`] | zone transfer `P = A_n ⋯ A_1 F` and `E1_k` |
//!
//! Class vectors are nalgebra `DVector`/`DMatrix` of length N+1 (N sieves and the pan), the only
//! dynamically sized values of the core; N ≤ [`classes::MAX_SIEVES`], zones ≤ [`zones::MAX_ZONES`].
//! The bed pressure law is [`crate::model::chamber::pressure::PressureLaw`].

pub mod breakage;
pub mod classes;
pub mod laws;
pub mod selection;
pub mod zones;

pub use breakage::{Breakage, BreakageShape, SeedLaw, T10Law};
pub use classes::{Distribution, FractionUnit, Quantile, SizeClasses, MAX_SIEVES, SUM_TOLERANCE};
pub use laws::{sqrt2_series, SizeLaw};
pub use selection::Selection;
pub use zones::{SizeReduction, SizeReductionResult, Zone, ZoneOutcome, ZoneTransfer, MAX_ZONES};
