//! `crusher-cycle run`: one request file through the same analysis path as the HTTP API.

use std::io::{Read, Write};
use std::path::Path;
use std::time::Instant;

use crate::api::analysis;
use crate::api::dto::CycleRequest;
use crate::api::dto::SweepRequest;
use crate::api::error::ApiError;
use crate::api::extract::parse_json;
use crate::api::output::render;
use crate::api::sweep::{evaluator, ndjson_line};
use crate::config::{RunArgs, SweepArgs};
use crate::engine::progress::CancelFlag;
use crate::engine::sweep::{self, Shard, SweepEnd, SweepPoint, SweepReport};

/// Read the request, analyse it and return the JSON the HTTP endpoint would answer.
pub fn run_to_json(args: &RunArgs) -> Result<String, ApiError> {
    let bytes = read_input(&args.input, args.limits.max_body_bytes)?;
    if bytes.len() > args.limits.max_body_bytes {
        return Err(ApiError::PayloadTooLarge { limit: args.limits.max_body_bytes });
    }
    let body = parse_json::<CycleRequest>(&bytes)?;
    let response = analysis::cycle(&body.value, &body.ignored_fields, &args.limits)?;
    let bytes = render(&response, body.value.output.as_ref(), args.pretty)?;
    String::from_utf8(bytes).map_err(|e| ApiError::Internal(format!("serialising the response: {e}")))
}

fn read_input(input: &Path, max_body_bytes: usize) -> Result<Vec<u8>, ApiError> {
    let mut bytes = Vec::new();
    let result = if input.as_os_str() == "-" {
        std::io::stdin().take(max_body_bytes as u64 + 1).read_to_end(&mut bytes).map(|_| ())
    } else {
        std::fs::read(input).map(|b| bytes = b)
    };
    result.map_err(|e| ApiError::NotFound(format!("{}: {e}", input.display())))?;
    Ok(bytes)
}

/// `crusher-cycle sweep`: with `--merge`, the full JSON answer joined from shard outputs;
/// otherwise the NDJSON lines of the (shard's) points as they finish and a final line naming
/// the shard. Exit codes as `run`.
pub fn sweep(args: &SweepArgs) -> i32 {
    let result = match &args.input {
        _ if !args.merge.is_empty() => merge_shards(&args.merge).map(|json| println_ok(&json)),
        Some(input) => sweep_shard(input, args),
        None => Err(ApiError::Shape { field: "--input".into(), reason: "give --input FILE or --merge FILES".into() }),
    };
    match result {
        Ok(true) => 0,
        Ok(false) => 1,
        Err(e) => report(&e),
    }
}

fn println_ok(text: &str) -> bool {
    writeln!(std::io::stdout().lock(), "{text}").is_ok()
}

/// Run the points of the shard (all of them without `--shard`), printing each line as it comes.
fn sweep_shard(input: &Path, args: &SweepArgs) -> Result<bool, ApiError> {
    let limits = &args.limits;
    let bytes = read_input(input, limits.max_body_bytes)?;
    if bytes.len() > limits.max_body_bytes {
        return Err(ApiError::PayloadTooLarge { limit: limits.max_body_bytes });
    }
    let request = parse_json::<SweepRequest>(&bytes)?.value;
    let sweep = request.to_model(limits.sweep())?;
    let objective = serde_json::from_slice::<serde_json::Value>(&bytes).ok().and_then(|v| v.get("objective").cloned());
    let (index, of) = args.shard.unwrap_or((0, 1));
    let shard = Shard { index, of, total: sweep.count(), objective };
    let indices = shard.indices();
    let started = Instant::now();
    let mut out = std::io::stdout().lock();
    let (mut count, mut failed) = (0, 0);
    let flag = CancelFlag::new();
    let on_point = |point: &SweepPoint| {
        count += 1;
        failed += usize::from(point.failed());
        out.write_all(&ndjson_line(point)).is_ok()
    };
    let threads = limits.sweep_threads().min(indices.len());
    let Ok((points, _)) = sweep::run(&sweep, &indices, threads, &flag, evaluator(limits), on_point) else {
        return Ok(false);
    };
    let report = SweepReport::new(points, sweep.objective());
    let end = SweepEnd {
        done: true,
        count,
        failed,
        elapsed_s: started.elapsed().as_secs_f64(),
        best: report.best,
        pareto: report.pareto,
        problem: None,
        shard: Some(shard),
    };
    Ok(out.write_all(&ndjson_line(&end)).is_ok())
}

/// Join shard outputs: every file ends with its shard's final line, the shards agree on the
/// sweep, and together they hold every point once.
fn merge_shards(files: &[std::path::PathBuf]) -> Result<String, ApiError> {
    let bad = |file: &Path, reason: String| ApiError::Shape { field: file.display().to_string(), reason };
    let mut points = Vec::new();
    let mut sweep_shard: Option<Shard> = None;
    for file in files {
        let text = std::fs::read_to_string(file).map_err(|e| ApiError::NotFound(format!("{}: {e}", file.display())))?;
        let mut end: Option<SweepEnd> = None;
        for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let at = |e: serde_json::Error| bad(file, format!("line {}: {e}", n + 1));
            if end.is_some() {
                return Err(bad(file, format!("line {}: lines after the final line", n + 1)));
            }
            let value: serde_json::Value = serde_json::from_str(line).map_err(at)?;
            if value.get("done").is_some() {
                end = Some(serde_json::from_str(line).map_err(at)?);
            } else {
                points.push(serde_json::from_str::<SweepPoint>(line).map_err(at)?);
            }
        }
        let shard = match end {
            Some(SweepEnd { done: true, shard: Some(shard), .. }) => shard,
            _ => return Err(bad(file, "no final line of a finished shard: the shard did not complete".into())),
        };
        match &sweep_shard {
            Some(first) if (first.of, first.total, &first.objective) != (shard.of, shard.total, &shard.objective) => {
                return Err(bad(
                    file,
                    "this shard belongs to another sweep (shard count, points or objective differ)".into(),
                ))
            }
            _ => sweep_shard = Some(shard),
        }
    }
    let Some(shard) = sweep_shard else { return Err(ApiError::NotFound("no shard files given".into())) };
    let points =
        sweep::merge(points, shard.total).map_err(|reason| ApiError::Shape { field: "--merge".into(), reason })?;
    let objective = match &shard.objective {
        Some(value) => Some(
            serde_json::from_value::<crate::api::dto::ObjectiveDto>(value.clone())
                .map_err(|e| ApiError::Shape { field: "objective".into(), reason: e.to_string() })?
                .to_model()
                .map_err(|e| ApiError::Invalid(e.at("objective")))?,
        ),
        None => None,
    };
    let report = SweepReport::new(points, objective.as_ref());
    serde_json::to_string(&report).map_err(|e| ApiError::Internal(format!("serialising the sweep: {e}")))
}

/// Entry point of the subcommand: JSON on stdout and exit code 0, or the problem+json on
/// stderr and exit code 2 (bad input) or 1 (anything else).
pub fn run(args: &RunArgs) -> i32 {
    match run_to_json(args) {
        Ok(json) => {
            let mut out = std::io::stdout().lock();
            if writeln!(out, "{json}").is_err() {
                return 1;
            }
            0
        }
        Err(e) => report(&e),
    }
}

/// The problem+json on stderr; exit code 2 (bad input) or 1 (anything else).
fn report(e: &ApiError) -> i32 {
    let problem = serde_json::to_string_pretty(&e.problem()).unwrap_or_default();
    eprintln!("{problem}");
    if e.status().is_client_error() {
        2
    } else {
        1
    }
}
