//! `crusher-cycle run`: one request file through the same analysis path as the HTTP API.

use std::io::{Read, Write};

use crate::api::analysis;
use crate::api::dto::CycleRequest;
use crate::api::error::ApiError;
use crate::api::extract::parse_json;
use crate::api::output::render;
use crate::config::RunArgs;

/// Read the request, analyse it and return the JSON the HTTP endpoint would answer.
pub fn run_to_json(args: &RunArgs) -> Result<String, ApiError> {
    let bytes = read_input(args)?;
    if bytes.len() > args.limits.max_body_bytes {
        return Err(ApiError::PayloadTooLarge { limit: args.limits.max_body_bytes });
    }
    let body = parse_json::<CycleRequest>(&bytes)?;
    let response = analysis::cycle(&body.value, &body.ignored_fields, &args.limits)?;
    let bytes = render(&response, body.value.output.as_ref(), args.pretty)?;
    String::from_utf8(bytes).map_err(|e| ApiError::Internal(format!("serialising the response: {e}")))
}

/// `crusher-cycle calibrate --input FILE`: the JSON `POST /v1/calibrate` would answer.
pub fn calibrate_to_json(args: &RunArgs) -> Result<String, ApiError> {
    let bytes = read_input(args)?;
    if bytes.len() > args.limits.max_body_bytes {
        return Err(ApiError::PayloadTooLarge { limit: args.limits.max_body_bytes });
    }
    let body = parse_json::<crate::api::dto::CalibrateRequest>(&bytes)?;
    let report = analysis::calibrate(&body.value, &body.ignored_fields)?;
    let bytes = render(&report, None, args.pretty)?;
    String::from_utf8(bytes).map_err(|e| ApiError::Internal(format!("serialising the response: {e}")))
}

/// Entry point of `calibrate`, with the exit codes of [`run`].
pub fn calibrate(args: &RunArgs) -> i32 {
    emit(calibrate_to_json(args))
}

fn read_input(args: &RunArgs) -> Result<Vec<u8>, ApiError> {
    let mut bytes = Vec::new();
    let result = if args.input.as_os_str() == "-" {
        std::io::stdin().take(args.limits.max_body_bytes as u64 + 1).read_to_end(&mut bytes).map(|_| ())
    } else {
        std::fs::read(&args.input).map(|b| bytes = b)
    };
    result.map_err(|e| ApiError::NotFound(format!("{}: {e}", args.input.display())))?;
    Ok(bytes)
}

/// Entry point of the subcommand: JSON on stdout and exit code 0, or the problem+json on
/// stderr and exit code 2 (bad input) or 1 (anything else).
pub fn run(args: &RunArgs) -> i32 {
    emit(run_to_json(args))
}

/// The answer on stdout (exit 0), or the problem+json on stderr (exit 2 for bad input, 1 else).
fn emit(result: Result<String, ApiError>) -> i32 {
    match result {
        Ok(json) => {
            let mut out = std::io::stdout().lock();
            if writeln!(out, "{json}").is_err() {
                return 1;
            }
            0
        }
        Err(e) => {
            let problem = serde_json::to_string_pretty(&e.problem()).unwrap_or_default();
            eprintln!("{problem}");
            if e.status().is_client_error() {
                2
            } else {
                1
            }
        }
    }
}
