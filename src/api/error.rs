//! RFC 9457 problem details: every failure of the service answers `application/problem+json`.
//!
//! One enum, [`ApiError`], one status mapping ([`ApiError::status`]) and one `IntoResponse`.
//! Internal errors are logged and answered with a generic message.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::engine::EngineError;
use crate::model::validation::ValidationError;

/// Media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// RFC 9457 problem details.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Problem {
    /// URI reference identifying the problem type, e.g. `urn:crusher-cycle:problem:validation`.
    #[serde(rename = "type")]
    pub problem_type: String,
    /// Short summary of the problem type.
    pub title: String,
    /// HTTP status code.
    pub status: u16,
    /// What went wrong in this request, naming the field and the reason.
    pub detail: String,
    /// JSON path of the offending request field, e.g. `design.mantle.mass`, when one is to blame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The reason alone, without the field path.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// Every way a request can fail.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// The body is not JSON at all (syntax error, truncated).
    MalformedJson(String),
    /// The body is JSON but of the wrong shape (missing field, wrong type or array length).
    Shape {
        field: String,
        reason: String,
    },
    /// A value violates a physical or documented bound.
    Invalid(ValidationError),
    /// Valid input the physics cannot analyse (degenerate or singular pose …).
    Unanalysable(EngineError),
    UnsupportedMediaType(String),
    PayloadTooLarge {
        limit: usize,
    },
    NotFound(String),
    MethodNotAllowed(String),
    /// Too many heavy requests in flight; retry after the given seconds.
    Overloaded {
        retry_after_s: u64,
    },
    /// The computation took longer than the configured bound.
    Timeout {
        limit_ms: u64,
    },
    /// A bug: logged, not detailed to the client.
    Internal(String),
    /// No API key, or not one of the keys (`--api-keys-file`).
    Unauthorized {
        invalid_token: bool,
    },
    /// The request body arrived slower than `--body-min-rate`.
    BodyTimeout {
        limit_ms: u64,
    },
    /// Too many request bodies in flight (`--max-inflight-body-bytes`); retry after the given seconds.
    BodyBudget {
        retry_after_s: u64,
    },
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) => StatusCode::BAD_REQUEST,
            ApiError::Shape { .. } | ApiError::Invalid(_) | ApiError::Unanalysable(_) => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Overloaded { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Timeout { .. } => StatusCode::GATEWAY_TIMEOUT,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
            ApiError::Unauthorized { .. } => StatusCode::UNAUTHORIZED,
            ApiError::BodyTimeout { .. } => StatusCode::REQUEST_TIMEOUT,
            ApiError::BodyBudget { .. } => StatusCode::SERVICE_UNAVAILABLE,
        }
    }

    fn kind(&self) -> (&'static str, &'static str) {
        match self {
            ApiError::MalformedJson(_) => ("malformed-json", "Malformed JSON"),
            ApiError::Shape { .. } => ("invalid-shape", "Request does not match the schema"),
            ApiError::Invalid(_) => ("validation", "Invalid request value"),
            ApiError::Unanalysable(_) => ("unanalysable", "The request cannot be analysed"),
            ApiError::UnsupportedMediaType(_) => ("unsupported-media-type", "Unsupported media type"),
            ApiError::PayloadTooLarge { .. } => ("payload-too-large", "Request body too large"),
            ApiError::NotFound(_) => ("not-found", "Not found"),
            ApiError::MethodNotAllowed(_) => ("method-not-allowed", "Method not allowed"),
            ApiError::Overloaded { .. } => ("overloaded", "Service overloaded"),
            ApiError::Timeout { .. } => ("timeout", "Computation timed out"),
            ApiError::Internal(_) => ("internal", "Internal server error"),
            ApiError::Unauthorized { .. } => ("unauthorized", "API key required"),
            ApiError::BodyTimeout { .. } => ("body-timeout", "Request body too slow"),
            ApiError::BodyBudget { .. } => ("overloaded", "Service overloaded"),
        }
    }

    /// The problem-details body of this error.
    pub fn problem(&self) -> Problem {
        let (slug, title) = self.kind();
        let (field, reason) = match self {
            ApiError::Shape { field, reason } => (Some(field.clone()), Some(reason.clone())),
            ApiError::Invalid(e) | ApiError::Unanalysable(EngineError::Invalid(e)) => {
                (Some(e.field.clone()), Some(e.reason.clone()))
            }
            _ => (None, None),
        };
        let detail = match self {
            ApiError::MalformedJson(m) => format!("the body is not valid JSON: {m}"),
            ApiError::Shape { field, reason } if field.is_empty() => reason.clone(),
            ApiError::Shape { field, reason } => format!("{field}: {reason}"),
            ApiError::Invalid(e) => e.to_string(),
            ApiError::Unanalysable(e) => e.to_string(),
            ApiError::UnsupportedMediaType(m) => m.clone(),
            ApiError::PayloadTooLarge { limit } => {
                format!("the request body exceeds the limit of {limit} bytes")
            }
            ApiError::NotFound(path) => format!("no route for {path}; see /openapi.json or /docs/"),
            ApiError::MethodNotAllowed(m) => m.clone(),
            ApiError::Overloaded { retry_after_s } => {
                format!("too many analyses in progress; retry after {retry_after_s} s")
            }
            ApiError::Timeout { limit_ms } => {
                format!("the analysis did not finish within {limit_ms} ms; ask for fewer samples")
            }
            ApiError::Internal(_) => "an internal error occurred; it has been logged".to_string(),
            ApiError::Unauthorized { invalid_token: false } => {
                "this route requires an API key: send `Authorization: Bearer <key>`".to_string()
            }
            ApiError::Unauthorized { invalid_token: true } => "the API key is not valid".to_string(),
            ApiError::BodyTimeout { limit_ms } => format!(
                "the request body did not arrive in time ({limit_ms} ms plus its size at the minimum upload rate)"
            ),
            ApiError::BodyBudget { retry_after_s } => {
                format!("too many request bodies are being received; retry after {retry_after_s} s")
            }
        };
        Problem {
            problem_type: format!("urn:crusher-cycle:problem:{slug}"),
            title: title.to_string(),
            status: self.status().as_u16(),
            detail: clip_message(&detail),
            field: field.filter(|f| !f.is_empty()).map(|f| clip(&f)),
            reason: reason.map(|r| clip_message(&r)),
        }
    }
}

/// Most characters of the request quoted back in an error (a field path, a `quoted` value).
pub const MAX_QUOTE_CHARS: usize = 100;
/// Most characters of a whole error message.
pub const MAX_MESSAGE_CHARS: usize = 1000;

/// `s` cut to [`MAX_QUOTE_CHARS`] characters (with `…` when cut).
pub fn clip(s: &str) -> String {
    clip_to(s, MAX_QUOTE_CHARS)
}

fn clip_to(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// An error message with every `quoted` part (serde and our own messages quote input between
/// backticks) cut to [`MAX_QUOTE_CHARS`] and the whole to [`MAX_MESSAGE_CHARS`]: a 1 MB string in
/// a request never comes back in its error.
pub fn clip_message(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(MAX_MESSAGE_CHARS + 8));
    for (k, part) in message.split('`').enumerate() {
        if k > 0 {
            out.push('`');
        }
        // Odd parts are between backticks.
        out.push_str(&if k % 2 == 1 { clip(part) } else { clip_to(part, MAX_MESSAGE_CHARS) });
        if out.len() > 4 * MAX_MESSAGE_CHARS {
            break;
        }
    }
    clip_to(&out, MAX_MESSAGE_CHARS)
}

/// A problem+json answer for a bare `status` (an error answer that came without a body).
pub fn status_problem(status: StatusCode) -> Response {
    let title = status.canonical_reason().unwrap_or("Error").to_string();
    let problem = Problem {
        problem_type: "about:blank".to_string(),
        detail: format!("{} {title}", status.as_u16()),
        title,
        status: status.as_u16(),
        field: None,
        reason: None,
    };
    let body = serde_json::to_vec(&problem).unwrap_or_default();
    let mut response = (status, body).into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    response
}

impl From<ValidationError> for ApiError {
    fn from(e: ValidationError) -> Self {
        if e.is_cancelled() {
            return ApiError::Unanalysable(EngineError::Cancelled { t: None });
        }
        ApiError::Invalid(e)
    }
}

impl From<EngineError> for ApiError {
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Invalid(v) => ApiError::Invalid(v),
            other => ApiError::Unanalysable(other),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(msg) = &self {
            tracing::error!(error = %msg, "internal error");
        }
        let problem = self.problem();
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut response = (self.status(), body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        match self {
            ApiError::Overloaded { retry_after_s } | ApiError::BodyBudget { retry_after_s } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(retry_after_s));
            }
            ApiError::Unauthorized { invalid_token } => {
                let challenge = if invalid_token {
                    r#"Bearer realm="crusher-cycle", error="invalid_token""#
                } else {
                    r#"Bearer realm="crusher-cycle""#
                };
                headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static(challenge));
            }
            ApiError::BodyTimeout { .. } => {
                headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            _ => {}
        }
        response
    }
}
