//! RFC 9457 problem details: every failure of the service answers `application/problem+json`.
//!
//! One enum, [`ApiError`], one status mapping ([`ApiError::status`]) and one `IntoResponse`.
//! Internal errors are logged and answered with a generic message.

use crate::engine::EngineError;
use crate::model::validation::ValidationError;
pub use crate::wire::Problem;
use crate::wire::{ProblemKind, RequestError};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// Media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Every way a request can fail: a failure of the request itself (the one type the CLI shares,
/// [`RequestError`]) or of its transport.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// Malformed or invalid, unanalysable, too large, or a bug: what the CLI reports too.
    Request(RequestError),
    UnsupportedMediaType(String),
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
    /// No API key, or not one of the keys (`--api-keys-file`).
    Unauthorized {
        invalid_token: bool,
    },
    /// The request body did not arrive within `--body-total-timeout-ms`.
    BodyTimeout {
        limit_ms: u64,
    },
    /// The request body arrived slower than `--body-min-rate` over a `--body-rate-window-ms`.
    BodyTooSlow {
        min_rate: u64,
        window_ms: u64,
    },
    /// No byte of the request body arrived for `--body-stall-ms`.
    BodyStalled {
        stall_ms: u64,
    },
    /// The server is shutting down (SIGTERM): a stream ends early; retry on another replica.
    ShuttingDown,
    /// A WebSocket route asked without a valid upgrade (why, from the handshake check).
    UpgradeRequired(String),
    /// Too many request bodies in flight (`--max-inflight-body-bytes`); retry after the given seconds.
    BodyBudget {
        retry_after_s: u64,
    },
    /// Too many answer bytes being computed or written (`--max-inflight-answer-bytes`); retry
    /// after the given seconds.
    AnswerBudget {
        retry_after_s: u64,
    },
}

/// The HTTP status of a problem of `kind` (its body's `status`, [`ProblemKind::status`]): the
/// one place a kind becomes a [`StatusCode`].
pub fn status_code(kind: ProblemKind) -> StatusCode {
    match kind {
        ProblemKind::MalformedJson => StatusCode::BAD_REQUEST,
        ProblemKind::Unauthorized => StatusCode::UNAUTHORIZED,
        ProblemKind::NotFound => StatusCode::NOT_FOUND,
        ProblemKind::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
        ProblemKind::NotAcceptable => StatusCode::NOT_ACCEPTABLE,
        ProblemKind::BodyTimeout => StatusCode::REQUEST_TIMEOUT,
        ProblemKind::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
        ProblemKind::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
        ProblemKind::InvalidShape | ProblemKind::Validation | ProblemKind::Unanalysable => {
            StatusCode::UNPROCESSABLE_ENTITY
        }
        ProblemKind::UpgradeRequired => StatusCode::UPGRADE_REQUIRED,
        ProblemKind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        ProblemKind::ShuttingDown | ProblemKind::Overloaded => StatusCode::SERVICE_UNAVAILABLE,
        ProblemKind::Timeout => StatusCode::GATEWAY_TIMEOUT,
    }
}

impl ApiError {
    /// What kind of problem this error is (its slug and status).
    pub fn kind(&self) -> ProblemKind {
        match self {
            ApiError::Request(e) => e.kind(),
            ApiError::UnsupportedMediaType(_) => ProblemKind::UnsupportedMediaType,
            ApiError::NotFound(_) => ProblemKind::NotFound,
            ApiError::MethodNotAllowed(_) => ProblemKind::MethodNotAllowed,
            ApiError::Unauthorized { .. } => ProblemKind::Unauthorized,
            ApiError::BodyTimeout { .. } | ApiError::BodyTooSlow { .. } | ApiError::BodyStalled { .. } => {
                ProblemKind::BodyTimeout
            }
            ApiError::UpgradeRequired(_) => ProblemKind::UpgradeRequired,
            ApiError::ShuttingDown => ProblemKind::ShuttingDown,
            ApiError::Overloaded { .. } | ApiError::BodyBudget { .. } | ApiError::AnswerBudget { .. } => {
                ProblemKind::Overloaded
            }
            ApiError::Timeout { .. } => ProblemKind::Timeout,
        }
    }

    pub fn status(&self) -> StatusCode {
        status_code(self.kind())
    }

    /// A bug: logged, answered with a generic message.
    pub fn internal(message: impl Into<String>) -> Self {
        ApiError::Request(RequestError::Internal(message.into()))
    }

    /// The body is JSON (or text) of the wrong shape at `field`.
    pub fn shape(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ApiError::Request(RequestError::Shape { field: field.into(), reason: reason.into() })
    }

    /// The problem-details body of this error.
    pub fn problem(&self) -> Problem {
        let (title, detail) = match self {
            ApiError::Request(e) => return e.problem(),
            ApiError::UnsupportedMediaType(m) => ("Unsupported media type", m.clone()),
            ApiError::NotFound(path) => ("Not found", format!("no route for {path}; see /openapi.json or /docs/")),
            ApiError::MethodNotAllowed(m) => ("Method not allowed", m.clone()),
            ApiError::Unauthorized { invalid_token: false } => {
                ("API key required", "this route requires an API key: send `Authorization: Bearer <key>`".to_string())
            }
            ApiError::Unauthorized { invalid_token: true } => {
                ("API key required", "the API key is not valid".to_string())
            }
            ApiError::BodyTimeout { limit_ms } => (
                "Request body too slow",
                format!("the request body did not arrive within {limit_ms} ms (--body-total-timeout-ms)"),
            ),
            ApiError::BodyTooSlow { min_rate, window_ms } => (
                "Request body too slow",
                format!(
                    "the request body arrived slower than {min_rate} bytes/s over the last {window_ms} ms \
                     (--body-min-rate, --body-rate-window-ms)"
                ),
            ),
            ApiError::BodyStalled { stall_ms } => (
                "Request body stalled",
                format!("no byte of the request body arrived for {stall_ms} ms (--body-stall-ms)"),
            ),
            ApiError::UpgradeRequired(why) => {
                ("WebSocket upgrade required", format!("this route is a WebSocket (RFC 6455): {why}"))
            }
            ApiError::ShuttingDown => (
                "Service shutting down",
                "the server is shutting down; run the remaining work again (another replica takes it)".to_string(),
            ),
            ApiError::BodyBudget { retry_after_s } => (
                "Service overloaded",
                format!("too many request bodies are being received; retry after {retry_after_s} s"),
            ),
            ApiError::AnswerBudget { retry_after_s } => (
                "Service overloaded",
                format!("too many answer bytes are being computed or sent; retry after {retry_after_s} s"),
            ),
            ApiError::Overloaded { retry_after_s } => {
                ("Service overloaded", format!("too many analyses in progress; retry after {retry_after_s} s"))
            }
            ApiError::Timeout { limit_ms } => (
                "Computation timed out",
                format!("the analysis did not finish within {limit_ms} ms; ask for fewer samples"),
            ),
        };
        Problem::new(self.kind(), title, detail, None, None)
    }
}

impl From<RequestError> for ApiError {
    fn from(e: RequestError) -> Self {
        ApiError::Request(e)
    }
}

impl From<ValidationError> for ApiError {
    fn from(e: ValidationError) -> Self {
        RequestError::from(e).into()
    }
}

/// A problem+json answer for a bare `status` (an error answer that came without a body, such as
/// the 404s of Swagger UI's routes under `/docs/`).
pub fn status_problem(status: StatusCode) -> Response {
    let title = status.canonical_reason().unwrap_or("Error");
    let problem = Problem {
        problem_type: "about:blank".to_string(),
        title: title.to_string(),
        status: status.as_u16(),
        detail: format!("{} {title}", status.as_u16()),
        field: None,
        reason: None,
    };
    let body = serde_json::to_vec(&problem).unwrap_or_default();
    let mut response = (status, body).into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    response
}

impl From<EngineError> for ApiError {
    fn from(e: EngineError) -> Self {
        RequestError::from(e).into()
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Request(RequestError::Internal(msg)) = &self {
            tracing::error!(error = %msg, "internal error");
        }
        let problem = self.problem();
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut response = (self.status(), body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        match self {
            ApiError::Overloaded { retry_after_s }
            | ApiError::BodyBudget { retry_after_s }
            | ApiError::AnswerBudget { retry_after_s } => {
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
            ApiError::UpgradeRequired(_) => {
                headers.insert(header::UPGRADE, HeaderValue::from_static("websocket"));
                headers.insert(header::CONNECTION, HeaderValue::from_static("Upgrade"));
            }
            ApiError::BodyTimeout { .. } | ApiError::BodyTooSlow { .. } | ApiError::BodyStalled { .. } => {
                headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            _ => {}
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A kind's body says the status it is answered with.
    #[test]
    fn every_kind_is_answered_with_the_status_its_body_says() {
        for kind in ProblemKind::all() {
            assert_eq!(status_code(kind).as_u16(), kind.status(), "{kind:?}");
        }
    }
}
