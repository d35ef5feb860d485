//! `crusher-cycle run`: one request file through the same analysis path as the HTTP API
//! (`wire` and the engine only, no HTTP layer), printing the same JSON as `POST /v1/cycle`.

use std::io::{Read, Write};
use std::path::PathBuf;

use crate::config::RunArgs;
use crate::wire::analysis;
use crate::wire::output::to_json;
use crate::wire::{parse_json, CalibrateRequest, CycleRequest, RequestError};

/// Exit code: the input is invalid or cannot be analysed (problem JSON on standard error).
pub const EXIT_INVALID: i32 = 2;
/// Exit code: the input file or standard input could not be read, or the output not written.
pub const EXIT_IO: i32 = 3;
/// Exit code: an internal error (a bug).
pub const EXIT_INTERNAL: i32 = 1;

/// Why `crusher-cycle run` failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The request is invalid or cannot be analysed; carries the problem the endpoint would answer.
    #[error("{0}")]
    Request(#[from] RequestError),
    /// Reading the input failed.
    #[error("cannot read {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
}

impl CliError {
    /// The process exit code of this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Request(RequestError::Internal(_)) => EXIT_INTERNAL,
            CliError::Request(_) => EXIT_INVALID,
            CliError::Io { .. } => EXIT_IO,
        }
    }
}

/// Read the request, analyse it and return the JSON the HTTP endpoint would answer.
pub fn run_to_json(args: &RunArgs) -> Result<String, CliError> {
    let bytes = read_input(args)?;
    if bytes.len() > args.limits.max_body_bytes {
        return Err(RequestError::PayloadTooLarge { limit: args.limits.max_body_bytes }.into());
    }
    let body = parse_json::<CycleRequest>(&bytes)?;
    let response = analysis::cycle(&body.value, &body.ignored_fields, &args.limits)?;
    let bytes = to_json(&response, args.pretty)?;
    String::from_utf8(bytes).map_err(|e| RequestError::Internal(format!("serialising the response: {e}")).into())
}

/// `crusher-cycle calibrate --input FILE`: the JSON `POST /v1/calibrate` would answer.
pub fn calibrate_to_json(args: &RunArgs) -> Result<String, CliError> {
    let bytes = read_input(args)?;
    if bytes.len() > args.limits.max_body_bytes {
        return Err(RequestError::PayloadTooLarge { limit: args.limits.max_body_bytes }.into());
    }
    let body = parse_json::<CalibrateRequest>(&bytes)?;
    let report = analysis::calibrate(&body.value, &body.ignored_fields, &args.limits)?;
    let bytes = to_json(&report, args.pretty)?;
    String::from_utf8(bytes).map_err(|e| RequestError::Internal(format!("serialising the response: {e}")).into())
}

/// Entry point of `calibrate`, with the exit codes of [`run`].
pub fn calibrate(args: &RunArgs) -> i32 {
    emit(calibrate_to_json(args))
}

fn read_input(args: &RunArgs) -> Result<Vec<u8>, CliError> {
    let mut bytes = Vec::new();
    let result = if args.input.as_os_str() == "-" {
        std::io::stdin().take(args.limits.max_body_bytes as u64 + 1).read_to_end(&mut bytes).map(|_| ())
    } else {
        std::fs::read(&args.input).map(|b| bytes = b)
    };
    result.map_err(|source| CliError::Io { path: args.input.clone(), source })?;
    Ok(bytes)
}

/// Entry point of the subcommand: JSON on stdout and exit code 0; else exit [`EXIT_INVALID`]
/// with the problem JSON on stderr, [`EXIT_IO`] with a message, or [`EXIT_INTERNAL`].
pub fn run(args: &RunArgs) -> i32 {
    emit(run_to_json(args))
}

/// The answer on stdout (exit 0), or the problem+json on stderr (exit 2 for bad input, 1 else).
fn emit(result: Result<String, CliError>) -> i32 {
    match result {
        Ok(json) => {
            let mut out = std::io::stdout().lock();
            if writeln!(out, "{json}").is_err() {
                return EXIT_IO;
            }
            0
        }
        Err(e) => {
            match &e {
                CliError::Request(r) => {
                    eprintln!("{}", serde_json::to_string_pretty(&r.problem()).unwrap_or_default())
                }
                CliError::Io { .. } => eprintln!("crusher-cycle: {e}"),
            }
            e.exit_code()
        }
    }
}
