//! The live twin's estimator (MODEL.md §9): the mantle's state from the machine's own sensors,
//! sample by sample. Leg lengths → pose by forward kinematics warm-started from the previous
//! sample (§3); pose → velocity and acceleration by a causal Savitzky–Golay differentiator; the
//! estimated motion → the no-load forces by inverse dynamics (§4); measured minus no-load forces →
//! the crushing wrench through `J_xᵀ`; the pose → the live CSS/OSS from the liner geometry (§7);
//! each leg's force against its causal prediction → spike events (median absolute deviation).
//!
//! Everything is causal and kept in [`Monitor`]: a stream fed in chunks gives exactly (bit for
//! bit) the answer of the whole series at once.
//!
//! Files: `options` (the settings and their bounds), `chunk` (a chunk and its checks),
//! `estimator` ([`Monitor`]), `differentiator`, `spikes` (the spike detector), `settings` (the
//! live CSS/OSS), `summary`, `columns` and `report` (the answer), `filters`, `moments`, `warnings`.

mod chunk;
mod columns;
mod differentiator;
mod estimator;
mod filters;
mod moments;
mod options;
mod report;
mod settings;
mod spikes;
mod summary;
pub mod trend;
mod warnings;

pub use chunk::MeasuredChunk;
pub use estimator::{Monitor, MonitorSetup, MAX_FOLLOWING_STEPS};
pub use options::*;
pub use report::{EventKind, LegResidualStats, MonitorEvent, MonitorLeg, MonitorReport, MonitorSummary, SettingStats};

use super::EngineError;

/// The whole series at once: one [`Monitor`] fed one chunk.
pub fn monitor(setup: MonitorSetup, chunk: &MeasuredChunk) -> Result<MonitorReport, EngineError> {
    Monitor::new(setup).push(chunk)
}
