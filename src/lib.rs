//! crusher-cycle: cycle analysis of a 6-DOF robotic crusher (a cone-crusher mantle on a
//! Stewart platform). See `docs/MODEL.md` for the physics and the README for the service.
//!
//! - [`model`]: the physics core (no HTTP);
//! - [`engine`]: runs the core over a cycle and collects columnar results;
//! - [`api`]: the HTTP layer (axum), DTOs, errors and the OpenAPI document;
//! - [`config`], [`cli`]: command-line entry points.

pub mod api;
pub mod cli;
pub mod config;
pub mod engine;
pub mod model;
pub mod server;
pub mod telemetry;
