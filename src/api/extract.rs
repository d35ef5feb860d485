//! The JSON body extractor: our problem+json for every bad body, the field path of shape
//! errors (serde_path_to_error), and the list of ignored (unknown) fields as warnings.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::header;
use serde::de::DeserializeOwned;

use super::error::ApiError;
use super::state::AppState;

/// A JSON request body of type `T`, with the paths of any fields that were not recognised.
pub struct ApiJson<T> {
    pub value: T,
    pub ignored_fields: Vec<String>,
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
                return Err(ApiError::UnsupportedMediaType(format!("this endpoint takes application/json, got {ct}")));
            }
        }
        let limit = state.limits.max_body_bytes;
        let bytes = Bytes::from_request(req, state).await.map_err(|r| body_error(r, limit))?;
        parse_json(&bytes)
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
        let limit = state.limits.max_body_bytes;
        let bytes = Bytes::from_request(req, state).await.map_err(|r| body_error(r, limit))?;
        String::from_utf8(bytes.to_vec()).map(JsonOrCsv::Csv).map_err(|e| ApiError::Shape {
            field: String::new(),
            reason: format!("the text/csv body is not valid UTF-8 (byte {})", e.utf8_error().valid_up_to()),
        })
    }
}

/// Map a body-read failure: an exceeded body limit is 413, anything else 400.
fn body_error(rejection: axum::extract::rejection::BytesRejection, limit: usize) -> ApiError {
    if rejection.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::PayloadTooLarge { limit }
    } else {
        ApiError::MalformedJson(rejection.body_text())
    }
}

/// Parse JSON bytes into `T`: syntax errors are 400, shape errors 422 with the field path.
/// Shared by the HTTP extractor and the CLI so both report the same errors.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<ApiJson<T>, ApiError> {
    let mut ignored_fields = Vec::new();
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: Result<T, _> = {
        let mut record = |path: serde_ignored::Path<'_>| ignored_fields.push(path.to_string());
        let ignoring = serde_ignored::Deserializer::new(&mut de, &mut record);
        serde_path_to_error::deserialize(ignoring)
    };
    let value = value.map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        // A number too large for f64 (1e999) is a syntax error to serde_json, but to the user it
        // is a non-finite value at a known field.
        let out_of_range = inner.to_string().starts_with("number out of range");
        match inner.classify() {
            serde_json::error::Category::Data => ApiError::Shape {
                field: if field == "." { String::new() } else { field },
                reason: strip_position(&inner.to_string()),
            },
            serde_json::error::Category::Syntax if out_of_range => ApiError::Shape {
                field: if field == "." { String::new() } else { field },
                reason: "must be a finite number (it overflows a 64-bit float)".to_string(),
            },
            _ => ApiError::MalformedJson(inner.to_string()),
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
