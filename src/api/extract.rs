//! The JSON body extractor: our problem+json for every bad body, the field path of shape
//! errors (serde_path_to_error), and the list of ignored (unknown) fields as warnings.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::header;
use serde::de::DeserializeOwned;

use super::error::ApiError;
use super::state::AppState;

/// A JSON request body of type `T`, with the paths of any fields that were not recognised.
pub type ApiJson<T> = crate::wire::Parsed<T>;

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

/// Parse JSON bytes into `T` ([`crate::wire::parse_json`]): syntax errors are 400, shape errors
/// 422 with the field path.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<ApiJson<T>, ApiError> {
    Ok(crate::wire::parse_json(bytes)?)
}
