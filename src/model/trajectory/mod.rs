//! Mantle trajectories (MODEL.md §2): each gives a [`PoseState`] at any time, with analytic
//! (or spline-exact) first and second derivatives.

mod fit;
mod gyration;
mod harmonic;
mod sampled;
mod spline;
mod time_grid;

pub use fit::{fit_harmonic, HarmonicFit, OmegaChoice, MAX_FIT_WORK, MAX_OMEGA_CANDIDATES, MAX_SEARCH_WORK};
pub use gyration::{euler_rates, Gyration, MAX_ECCENTRIC_ANGLE};
pub use harmonic::{Harmonic, MAX_HARMONICS};
pub use sampled::{Periodicity, SampleConversion, Sampled, PERIODIC_CLOSURE_ABS, PERIODIC_CLOSURE_REL};
pub use spline::{CubicSpline6, SplineEnds, MIN_KNOTS};
pub use time_grid::TimeGrid;

use nalgebra::Vector6;

use super::lane::{F64x4, BATCH};
use super::pose::PoseState;
use super::validation::ValidationError;

/// Every trajectory source the service understands; matched once, in [`Trajectory::state`].
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    Harmonic(Harmonic),
    /// A table of poses, C² cubic spline (MODEL.md §2 "Sampled").
    Sampled(Sampled),
    /// Precession of the mantle axis about a pivot (MODEL.md §2 "Gyration").
    Gyration(Gyration),
}

/// Times analysed may exceed a sampled span by this share of the span (rounding of the grid).
const SPAN_SLACK: f64 = 1e-9;

impl Trajectory {
    /// Pose, velocity and acceleration at time `t` (s).
    pub fn state(&self, t: f64) -> PoseState {
        match self {
            Trajectory::Harmonic(h) => h.state(t),
            Trajectory::Sampled(s) => s.state(t),
            Trajectory::Gyration(g) => g.state(t),
        }
    }

    /// [`Trajectory::state`] of a batch of times: a harmonic in lockstep, the others time by time.
    #[inline(always)]
    pub fn state_batch(&self, t: F64x4) -> PoseState<F64x4> {
        if let Trajectory::Harmonic(h) = self {
            return h.state_lanes(t);
        }
        // A plain loop, not `array::map`: that one is not inlined and copies the states through memmove.
        let mut states = [PoseState::at_rest(Vector6::zeros()); BATCH];
        for (state, &t) in states.iter_mut().zip(&t.0) {
            *state = self.state(t);
        }
        PoseState::gather(&states)
    }

    /// Fundamental angular frequency ω (rad/s) when the motion is periodic: the harmonic's ω,
    /// the gyration's |ω|, a periodic table's `2π·periods/span`.
    pub fn omega(&self) -> Option<f64> {
        match self {
            Trajectory::Harmonic(h) => (h.omega > 0.0).then_some(h.omega),
            Trajectory::Sampled(s) => s.omega(),
            Trajectory::Gyration(g) => (g.omega != 0.0).then_some(g.omega.abs()),
        }
    }

    /// The time interval over which the trajectory is defined (s), `None` when unbounded.
    pub fn span(&self) -> Option<(f64, f64)> {
        match self {
            Trajectory::Sampled(s) => Some(s.span()),
            Trajectory::Harmonic(_) | Trajectory::Gyration(_) => None,
        }
    }

    /// Refuse analysis times outside [`Trajectory::span`]: a spline does not extrapolate.
    /// Errors name `start` or `end` of the time grid.
    pub fn check_covers(&self, grid: &TimeGrid) -> Result<(), ValidationError> {
        let Some((t0, t1)) = self.span() else { return Ok(()) };
        let slack = SPAN_SLACK * (t1 - t0);
        let last = grid.time(grid.count.saturating_sub(1));
        if grid.start < t0 - slack {
            return Err(ValidationError::new(
                "start",
                format!("{} s is before the first sample ({t0} s): analysis times must lie inside the sampled span [{t0}, {t1}] s", grid.start),
            ));
        }
        if last > t1 + slack {
            return Err(ValidationError::new(
                "end",
                format!("{last} s is after the last sample ({t1} s): analysis times must lie inside the sampled span [{t0}, {t1}] s"),
            ));
        }
        Ok(())
    }
}
