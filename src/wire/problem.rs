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

/// The kinds of problem the service answers, each with its type's slug and its HTTP status (the
/// body's `status`; `api::error::status_code` is the one place a kind becomes an HTTP status).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemKind {
    MalformedJson,
    InvalidShape,
    Validation,
    Unanalysable,
    PayloadTooLarge,
    NotAcceptable,
    Internal,
    UnsupportedMediaType,
    NotFound,
    MethodNotAllowed,
    Unauthorized,
    BodyTimeout,
    UpgradeRequired,
    ShuttingDown,
    Overloaded,
    /// The last kind (the `KINDS` check counts on it).
    Timeout,
}

impl ProblemKind {
    /// The problem type is `urn:crusher-cycle:problem:<slug>`.
    pub const fn slug(self) -> &'static str {
        KINDS[self as usize].1
    }

    /// The HTTP status a problem of this kind is answered with.
    pub const fn status(self) -> u16 {
        KINDS[self as usize].2
    }

    /// Every kind, in the order of the enum.
    pub fn all() -> impl Iterator<Item = ProblemKind> {
        KINDS.iter().map(|k| k.0)
    }
}

/// Each kind's slug and status, in the order of the enum (checked when compiling).
const KINDS: [(ProblemKind, &str, u16); 16] = {
    use ProblemKind::*;
    [
        (MalformedJson, "malformed-json", 400),
        (InvalidShape, "invalid-shape", 422),
        (Validation, "validation", 422),
        (Unanalysable, "unanalysable", 422),
        (PayloadTooLarge, "payload-too-large", 413),
        (NotAcceptable, "not-acceptable", 406),
        (Internal, "internal", 500),
        (UnsupportedMediaType, "unsupported-media-type", 415),
        (NotFound, "not-found", 404),
        (MethodNotAllowed, "method-not-allowed", 405),
        (Unauthorized, "unauthorized", 401),
        (BodyTimeout, "body-timeout", 408),
        (UpgradeRequired, "upgrade-required", 426),
        (ShuttingDown, "shutting-down", 503),
        (Overloaded, "overloaded", 503),
        (Timeout, "timeout", 504),
    ]
};

// Row i is kind i and `Timeout`, the last kind, has the last row: rows out of order, or a kind
// inserted without its row, do not compile (a new kind goes before `Timeout`).
const _: () = {
    let mut i = 0;
    while i < KINDS.len() {
        assert!(KINDS[i].0 as usize == i, "KINDS is in the order of ProblemKind");
        i += 1;
    }
    assert!(ProblemKind::Timeout as usize + 1 == KINDS.len(), "every ProblemKind has its row in KINDS");
};

impl Problem {
    /// A problem of `kind` (type `urn:crusher-cycle:problem:<slug>`, its status); an empty field
    /// is left out.
    pub fn new(kind: ProblemKind, title: &str, detail: String, field: Option<String>, reason: Option<String>) -> Self {
        Problem {
            problem_type: format!("urn:crusher-cycle:problem:{}", kind.slug()),
            title: title.to_string(),
            status: kind.status(),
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
    /// What kind of problem this failure is (its slug and status).
    pub fn kind(&self) -> ProblemKind {
        match self {
            RequestError::MalformedJson(_) => ProblemKind::MalformedJson,
            RequestError::Shape { .. } => ProblemKind::InvalidShape,
            RequestError::Invalid(_) => ProblemKind::Validation,
            RequestError::Unanalysable(_) => ProblemKind::Unanalysable,
            RequestError::PayloadTooLarge { .. } => ProblemKind::PayloadTooLarge,
            RequestError::NotAcceptable(_) => ProblemKind::NotAcceptable,
            RequestError::Internal(_) => ProblemKind::Internal,
        }
    }

    /// The HTTP status of this failure.
    pub fn status(&self) -> u16 {
        self.kind().status()
    }

    /// The problem-details body of this failure.
    pub fn problem(&self) -> Problem {
        let title = match self {
            RequestError::MalformedJson(_) => "Malformed JSON",
            RequestError::Shape { .. } => "Request does not match the schema",
            RequestError::Invalid(_) => "Invalid request value",
            RequestError::Unanalysable(_) => "The request cannot be analysed",
            RequestError::PayloadTooLarge { .. } => "Request body too large",
            RequestError::NotAcceptable(_) => "Not acceptable",
            RequestError::Internal(_) => "Internal server error",
        };
        let (field, reason) = match self {
            RequestError::Shape { field, reason } => (Some(field.clone()), Some(reason.clone())),
            RequestError::Invalid(e) | RequestError::Unanalysable(EngineError::Invalid(e)) => {
                (Some(e.field.to_string()), Some(e.reason.clone()))
            }
            _ => (None, None),
        };
        Problem::new(self.kind(), title, self.to_string(), field, reason)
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
