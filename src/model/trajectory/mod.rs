//! Mantle trajectories (MODEL.md §2): each gives a [`PoseState`] at any time, with analytic
//! (or spline-exact) first and second derivatives.

mod harmonic;
mod time_grid;

pub use harmonic::{Harmonic, MAX_HARMONICS};
pub use time_grid::TimeGrid;

use super::pose::PoseState;

/// Every trajectory source the service understands; matched once, in [`Trajectory::state`].
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    Harmonic(Harmonic),
}

impl Trajectory {
    /// Pose, velocity and acceleration at time `t` (s).
    pub fn state(&self, t: f64) -> PoseState {
        match self {
            Trajectory::Harmonic(h) => h.state(t),
        }
    }

    /// Fundamental angular frequency ω (rad/s) when the motion is periodic.
    pub fn omega(&self) -> Option<f64> {
        match self {
            Trajectory::Harmonic(h) => (h.omega > 0.0).then_some(h.omega),
        }
    }
}
