//! Command line and environment configuration. Every option is a flag and an env var with a
//! default; limits live here, in one documented place.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// crusher-cycle: cycle analysis of a 6-DOF robotic crusher (kinematics, dynamics, size
/// reduction, energy) as an HTTP service or a command-line tool.
#[derive(Debug, Parser)]
#[command(name = "crusher-cycle", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Server options when no subcommand is given (same as `serve`).
    #[command(flatten)]
    pub serve: ServeArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Start the HTTP server (the default).
    Serve(ServeArgs),
    /// Analyse one request file without a server and print the same JSON as `POST /v1/cycle`.
    Run(RunArgs),
}

/// Options of the HTTP server.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "CRUSHER_ADDR", default_value = "0.0.0.0:8080")]
    pub addr: SocketAddr,
    #[command(flatten)]
    pub limits: Limits,
}

/// Options of `run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Request file (JSON, the body of `POST /v1/cycle`); `-` reads standard input.
    #[arg(long, short)]
    pub input: PathBuf,
    /// Pretty-print the JSON output.
    #[arg(long)]
    pub pretty: bool,
    #[command(flatten)]
    pub limits: Limits,
}

/// Bounds on the work of one request (bad or huge input must never hang the service).
#[derive(Debug, Clone, Args)]
pub struct Limits {
    /// Largest accepted request body (bytes).
    #[arg(long, env = "CRUSHER_MAX_BODY_BYTES", default_value_t = DEFAULT_MAX_BODY_BYTES)]
    pub max_body_bytes: usize,
    /// Most time samples one request may ask for.
    #[arg(long, env = "CRUSHER_MAX_SAMPLES", default_value_t = DEFAULT_MAX_SAMPLES)]
    pub max_samples: usize,
}

/// 16 MiB: room for a sampled trajectory of ~100 000 poses.
pub const DEFAULT_MAX_BODY_BYTES: usize = 16 * 1024 * 1024;
/// One million samples (about 1 GB of response JSON if every series is returned).
pub const DEFAULT_MAX_SAMPLES: usize = 1_000_000;

impl Default for Limits {
    fn default() -> Self {
        Self { max_body_bytes: DEFAULT_MAX_BODY_BYTES, max_samples: DEFAULT_MAX_SAMPLES }
    }
}
