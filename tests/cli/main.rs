//! The command line as a user runs it (the built binary in a child process): `run`, `sweep`
//! with shards and their merge, and the S3 round trip. One binary, a module per area.

#[path = "../common/mod.rs"]
mod common;

mod run;
mod sweep;
mod sweep_store;
