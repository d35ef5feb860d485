//! RFC 9457 problem details and the failures of a request that do not depend on the transport
//! (the body, its values, the analysis). `api::error::ApiError` adds the HTTP-only ones; the CLI
//! prints the same problem body on standard error.

use serde::Serialize;
use utoipa::ToSchema;

use crate::engine::EngineError;
use crate::model::validation::ValidationError;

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

impl Problem {
    /// A problem of type `urn:crusher-cycle:problem:<slug>`; an empty field is left out.
    pub fn new(
        slug: &str,
        title: &str,
        status: u16,
        detail: String,
        field: Option<String>,
        reason: Option<String>,
    ) -> Self {
        Problem {
            problem_type: format!("urn:crusher-cycle:problem:{slug}"),
            title: title.to_string(),
            status,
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

/// A request that fails whatever carried it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// The body is not JSON at all (syntax error, truncated).
    #[error("the body is not valid JSON: {0}")]
    MalformedJson(String),
    /// The body is JSON but of the wrong shape (missing field, wrong type or array length).
    #[error("{}", shape_detail(field, reason))]
    Shape { field: String, reason: String },
    /// A value violates a physical or documented bound.
    #[error(transparent)]
    Invalid(ValidationError),
    /// Valid input the physics cannot analyse (degenerate or singular pose …).
    #[error(transparent)]
    Unanalysable(EngineError),
    /// The body is over the size limit (bytes).
    #[error("the request body exceeds the limit of {limit} bytes")]
    PayloadTooLarge { limit: usize },
    /// The answer cannot be given in the format asked for (406).
    #[error("{0}")]
    NotAcceptable(String),
    /// A bug (e.g. a response that does not serialise): logged, not detailed to the client.
    #[error("an internal error occurred; it has been logged")]
    Internal(String),
}

fn shape_detail(field: &str, reason: &str) -> String {
    if field.is_empty() {
        reason.to_string()
    } else {
        format!("{field}: {reason}")
    }
}

impl RequestError {
    /// The HTTP status of this failure.
    pub fn status(&self) -> u16 {
        match self {
            RequestError::MalformedJson(_) => 400,
            RequestError::Shape { .. } | RequestError::Invalid(_) | RequestError::Unanalysable(_) => 422,
            RequestError::PayloadTooLarge { .. } => 413,
            RequestError::NotAcceptable(_) => 406,
            RequestError::Internal(_) => 500,
        }
    }

    /// The problem-details body of this failure.
    pub fn problem(&self) -> Problem {
        let (slug, title) = match self {
            RequestError::MalformedJson(_) => ("malformed-json", "Malformed JSON"),
            RequestError::Shape { .. } => ("invalid-shape", "Request does not match the schema"),
            RequestError::Invalid(_) => ("validation", "Invalid request value"),
            RequestError::Unanalysable(_) => ("unanalysable", "The request cannot be analysed"),
            RequestError::PayloadTooLarge { .. } => ("payload-too-large", "Request body too large"),
            RequestError::NotAcceptable(_) => ("not-acceptable", "Not acceptable"),
            RequestError::Internal(_) => ("internal", "Internal server error"),
        };
        let (field, reason) = match self {
            RequestError::Shape { field, reason } => (Some(field.clone()), Some(reason.clone())),
            RequestError::Invalid(e) | RequestError::Unanalysable(EngineError::Invalid(e)) => {
                (Some(e.field.to_string()), Some(e.reason.clone()))
            }
            _ => (None, None),
        };
        Problem::new(slug, title, self.status(), self.to_string(), field, reason)
    }
}

impl From<ValidationError> for RequestError {
    fn from(e: ValidationError) -> Self {
        EngineError::from(e).into()
    }
}

impl From<EngineError> for RequestError {
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Invalid(v) => RequestError::Invalid(v),
            other => RequestError::Unanalysable(other),
        }
    }
}
