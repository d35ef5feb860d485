//! Optional API keys (`--api-keys-file`): the analysis routes and the examples require
//! `Authorization: Bearer <key>`; the probes, the docs and (unless `--metrics-require-key`) the
//! metrics stay open. Keys are compared in constant time (`subtle`) and never logged; the file is
//! re-read on SIGHUP and at an interval (`server::reload_keys`), keeping the old keys when the new
//! file cannot be read.

use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityRequirement, SecurityScheme};
use utoipa::Modify;

use super::error::ApiError;
use super::state::AppState;

/// Name of the security scheme in the OpenAPI document.
pub const SCHEME: &str = "bearer";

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
