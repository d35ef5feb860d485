//! Wire types (serde + utoipa) and their conversion to and from the physics core.
//!
//! Request types convert into model types with `to_model`-style functions that return
//! `ValidationError`s carrying the JSON field path; response types are built `From` engine
//! output. Every numeric field documents its SI unit in the schema.

mod cycle;
mod dynamics;
mod kinematics;
mod request;
mod size_reduction;
mod sweep;
mod trajectory;

pub use cycle::*;
pub use dynamics::*;
pub use kinematics::*;
pub use request::*;
pub use size_reduction::*;
pub use sweep::*;
pub use trajectory::*;
