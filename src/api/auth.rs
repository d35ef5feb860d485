//! Optional API keys (`--api-keys-file`): the analysis routes and the examples require
//! `Authorization: Bearer <key>`; the probes, the docs and (unless `--metrics-require-key`) the
//! metrics stay open. Keys are compared in constant time (`subtle`) and never logged; the file is
//! re-read on SIGHUP and at an interval (`server::reload_keys`), keeping the old keys when the new
//! file cannot be read.

use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use subtle::ConstantTimeEq;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityRequirement, SecurityScheme};
use utoipa::Modify;

use super::error::ApiError;
use super::state::AppState;

/// Name of the security scheme in the OpenAPI document.
pub const SCHEME: &str = "bearer";

/// The accepted keys, shared by every request and replaced whole on reload.
#[derive(Debug)]
pub struct ApiKeys {
    path: Option<PathBuf>,
    keys: RwLock<Arc<Vec<Vec<u8>>>>,
}

impl ApiKeys {
    /// Read the keys from `path` (one a line; blank lines and `#` comments ignored).
    pub fn load(path: &Path) -> std::io::Result<Self> {
        let keys = read_keys(path)?;
        Ok(Self { path: Some(path.to_path_buf()), keys: RwLock::new(Arc::new(keys)) })
    }

    /// Keys given directly (tests, embedding).
    pub fn from_keys<S: AsRef<str>>(keys: impl IntoIterator<Item = S>) -> Self {
        let keys = keys.into_iter().map(|k| k.as_ref().as_bytes().to_vec()).collect();
        Self { path: None, keys: RwLock::new(Arc::new(keys)) }
    }

    /// Re-read the file; on error the previous keys stay in force. Returns the number of keys.
    pub fn reload(&self) -> std::io::Result<usize> {
        let Some(path) = &self.path else { return Ok(self.len()) };
        let keys = read_keys(path)?;
        let count = keys.len();
        *self.keys.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(keys);
        Ok(count)
    }

    pub fn len(&self) -> usize {
        self.current().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn current(&self) -> Arc<Vec<Vec<u8>>> {
        self.keys.read().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Whether `presented` is one of the keys: every key is compared, each in constant time
    /// (only a key's length can show in the timing).
    pub fn accepts(&self, presented: &[u8]) -> bool {
        let mut found = subtle::Choice::from(0u8);
        for key in self.current().iter() {
            found |= key.as_slice().ct_eq(presented);
        }
        found.into()
    }
}

/// The keys of a keys file.
pub fn parse_keys(text: &str) -> Vec<Vec<u8>> {
    text.lines()
        .map(str::trim)
        .filter(|line| !line.is_empty() && !line.starts_with('#'))
        .map(|line| line.as_bytes().to_vec())
        .collect()
}

fn read_keys(path: &Path) -> std::io::Result<Vec<Vec<u8>>> {
    std::fs::read_to_string(path).map(|text| parse_keys(&text))
}

/// Middleware on the keyed routes: passes when no keys are configured or the request carries
/// `Authorization: Bearer <one of the keys>`, else 401 problem+json with `WWW-Authenticate`.
pub async fn require_key(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let Some(keys) = &state.api_keys else { return next.run(request).await };
    let presented = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, token)| token.trim());
    match presented {
        Some(token) if keys.accepts(token.as_bytes()) => next.run(request).await,
        Some(_) => ApiError::Unauthorized { invalid_token: true }.into_response(),
        None => ApiError::Unauthorized { invalid_token: false }.into_response(),
    }
}

/// Declares the bearer scheme and puts it on every analysis operation and the examples.
pub struct BearerScheme;

impl Modify for BearerScheme {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        let mut http = Http::new(HttpAuthScheme::Bearer);
        http.description = Some(
            "API key (`--api-keys-file`), required only when the server is started with keys; probes, docs and \
             metrics stay open"
                .to_string(),
        );
        components.add_security_scheme(SCHEME, SecurityScheme::Http(http));
        for (path, item) in openapi.paths.paths.iter_mut() {
            if !path.starts_with("/v1/") {
                continue;
            }
            for operation in [&mut item.get, &mut item.post].into_iter().flatten() {
                operation.security = Some(vec![SecurityRequirement::new(SCHEME, Vec::<String>::new())]);
            }
        }
    }
}
