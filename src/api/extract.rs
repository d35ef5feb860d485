//! Request body extractors: JSON with problem+json errors — 400 for malformed JSON, 422 with the
//! field path for shape errors (serde_path_to_error), and the ignored (unknown) fields counted
//! with the first few paths kept for a warning.
//!
//! Bodies are read here chunk by chunk, under three bounds (docs/OPERATIONS.md): the size
//! (`--max-body-bytes`, 413), the upload time (`--body-read-timeout-ms` plus the size at
//! `--body-min-rate`, 408) and the bytes all bodies being read may hold together
//! (`--max-inflight-body-bytes`, 503 with `Retry-After`).

use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::header;
use http_body_util::BodyExt;
use serde::de::DeserializeOwned;

use super::error::{clip, ApiError};
use super::state::AppState;
use crate::config::RETRY_AFTER_S;

/// Most unrecognised field paths listed (each clipped to ~100 characters); the rest are counted.
pub const MAX_LISTED_FIELDS: usize = 20;

/// The request fields that were not recognised: the total and the first [`MAX_LISTED_FIELDS`] paths.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IgnoredFields {
    pub paths: Vec<String>,
    pub total: usize,
}

impl IgnoredFields {
    fn record(&mut self, path: String) {
        if self.paths.len() < MAX_LISTED_FIELDS {
            self.paths.push(clip(&path));
        }
        self.total += 1;
    }
}

/// A JSON request body of type `T`, with the fields that were not recognised.
pub struct ApiJson<T> {
    pub value: T,
    pub ignored_fields: IgnoredFields,
}

impl<T> FromRequest<AppState> for ApiJson<T>
where
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        if let Some(ct) = req.headers().get(header::CONTENT_TYPE) {
            let ct = ct.to_str().unwrap_or("").to_ascii_lowercase();
            // Lenient on purpose: `curl -d` sends form-urlencoded by default; only media types
            // that are clearly something else are refused.
            if ct.starts_with("text/csv") || ct.starts_with("multipart/") || ct.starts_with("application/xml") {
                return Err(ApiError::UnsupportedMediaType(format!(
                    "this endpoint takes application/json, got {}",
                    clip(&ct)
                )));
            }
        }
        let body = read_body(req, state).await?;
        parse_json(&body.bytes)
    }
}

/// A body that is JSON (`T`) or, with `Content-Type: text/csv`, CSV text: for the endpoints that
/// accept a seed Table 2 CSV directly (`POST /v1/trajectory/fit`).
pub enum JsonOrCsv<T> {
    Json(ApiJson<T>),
    Csv(String),
}

impl<T> FromRequest<AppState> for JsonOrCsv<T>
where
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let is_csv = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|ct| ct.to_str().ok())
            .is_some_and(|ct| ct.trim_start().to_ascii_lowercase().starts_with("text/csv"));
        if !is_csv {
            return ApiJson::from_request(req, state).await.map(JsonOrCsv::Json);
        }
        let body = read_body(req, state).await?;
        String::from_utf8(body.bytes.to_vec()).map(JsonOrCsv::Csv).map_err(|e| ApiError::Shape {
            field: String::new(),
            reason: format!("the text/csv body is not valid UTF-8 (byte {})", e.utf8_error().valid_up_to()),
        })
    }
}

/// A request body read whole, holding its share of the in-flight byte budget until dropped.
pub struct Body {
    pub bytes: Bytes,
    _budget: Option<tokio::sync::OwnedSemaphorePermit>,
}

/// Read the body of `req` under the size, time and in-flight byte bounds (module docs).
pub async fn read_body(req: Request, state: &AppState) -> Result<Body, ApiError> {
    let limits = &state.limits;
    let limit = limits.max_body_bytes;
    let declared =
        req.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(ApiError::PayloadTooLarge { limit });
    }
    let start = Instant::now();
    let grace = Duration::from_millis(limits.body_read_timeout_ms);
    let rate = limits.body_min_rate.max(1) as f64;
    let mut body = req.into_body();
    let mut data: Vec<u8> = Vec::with_capacity(declared.map_or(0, |n| n as usize));
    let mut budget: Option<tokio::sync::OwnedSemaphorePermit> = None;
    loop {
        // The deadline moves with what has arrived: a grace period plus the bytes at the minimum rate.
        let deadline = start + grace + Duration::from_secs_f64(data.len() as f64 / rate);
        let frame = match tokio::time::timeout_at(deadline.into(), body.frame()).await {
            Err(_) => return Err(ApiError::BodyTimeout { limit_ms: limits.body_read_timeout_ms }),
            Ok(None) => break,
            Ok(Some(Err(e))) => return Err(ApiError::MalformedJson(format!("the body could not be read: {e}"))),
            Ok(Some(Ok(frame))) => frame,
        };
        let Ok(chunk) = frame.into_data() else { continue };
        if data.len() + chunk.len() > limit {
            return Err(ApiError::PayloadTooLarge { limit });
        }
        let Ok(share) = state.body_bytes.clone().try_acquire_many_owned(chunk.len().min(u32::MAX as usize) as u32)
        else {
            state.metrics.heavy_rejected();
            return Err(ApiError::BodyBudget { retry_after_s: RETRY_AFTER_S });
        };
        match budget.as_mut() {
            Some(held) => held.merge(share),
            None => budget = Some(share),
        }
        data.extend_from_slice(&chunk);
    }
    Ok(Body { bytes: Bytes::from(data), _budget: budget })
}

/// Parse JSON bytes into `T`: syntax errors are 400, shape errors 422 with the field path.
/// Shared by the HTTP extractor and the CLI so both report the same errors.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<ApiJson<T>, ApiError> {
    let mut ignored_fields = IgnoredFields::default();
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: Result<T, _> = {
        let mut record = |path: serde_ignored::Path<'_>| ignored_fields.record(path.to_string());
        let ignoring = serde_ignored::Deserializer::new(&mut de, &mut record);
        serde_path_to_error::deserialize(ignoring)
    };
    let value = value.map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { String::new() } else { field };
        let inner = e.into_inner();
        let message = inner.to_string();
        // A number too large for f64 (1e999) is a syntax error to serde_json, but to the user it
        // is a non-finite value at a known field.
        let out_of_range = message.starts_with("number out of range");
        // A fixed-size array given too many items: serde_json reports the unread rest as
        // "trailing characters" at the array's path; too few is a data error already.
        let too_many = message.starts_with("trailing characters") && !field.is_empty();
        match inner.classify() {
            serde_json::error::Category::Data => ApiError::Shape { field, reason: strip_position(&message) },
            serde_json::error::Category::Syntax if out_of_range => {
                ApiError::Shape { field, reason: "must be a finite number (it overflows a 64-bit float)".to_string() }
            }
            serde_json::error::Category::Syntax if too_many => {
                ApiError::Shape { field, reason: "has too many items for its fixed length".to_string() }
            }
            _ => ApiError::MalformedJson(message),
        }
    })?;
    de.end().map_err(|e| ApiError::MalformedJson(e.to_string()))?;
    Ok(ApiJson { value, ignored_fields })
}

/// serde_json appends " at line L column C" to data errors; the field path says more.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}
