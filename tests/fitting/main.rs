//! Fitting and optimisation: calibration (and its Monte Carlo coverage), the cycle's own
//! calibration, the motion optimiser and the live twin's estimator. One binary, a module per area.

#[path = "../common/mod.rs"]
mod common;

mod calibrate_cycle;
mod calibration;
mod calibration_coverage;
mod monitor;
mod optimize;
