//! The operational layers around every route, outermost first:
//! request id (accepted from `x-request-id` or generated, echoed on the response) → request
//! span and access log → metrics → CORS → panic guard → gzip → handler.

use std::time::Duration;

use axum::http::{header, HeaderName, HeaderValue, Method, Request};
use axum::middleware;
use axum::response::IntoResponse;
use axum::Router;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use tower_http::CompressionLevel;
use tower_http::LatencyUnit;
use tracing::Level;

use super::error::ApiError;
use super::metrics;
use super::state::AppState;
use crate::config::Cors;

/// Header carrying the request id (accepted, generated when absent, echoed).
pub const X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// How long a browser may cache a preflight answer.
const PREFLIGHT_MAX_AGE: Duration = Duration::from_secs(600);

/// Wrap `router` in the operational layers (see the module doc for the order).
pub fn operational(router: Router<AppState>, state: &AppState, cors: &Cors) -> Router<AppState> {
    router
        // Fastest level: on the ~1 MB columnar JSON of a 2001-sample cycle it gives 45 % of the
        // size (level 6: 42 %) for a quarter of the CPU; gzip costs more CPU than the analysis.
        .layer(CompressionLayer::new().quality(CompressionLevel::Fastest))
        .layer(CatchPanicLayer::custom(|_panic: Box<dyn std::any::Any + Send>| {
            ApiError::Internal("a handler panicked".to_string()).into_response()
        }))
        .layer(cors_layer(cors))
        .layer(middleware::from_fn_with_state(state.clone(), metrics::track))
        .layer(PropagateRequestIdLayer::new(X_REQUEST_ID))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|request: &Request<_>| {
                    let request_id = request.headers().get(&X_REQUEST_ID).and_then(|v| v.to_str().ok()).unwrap_or("");
                    tracing::info_span!("request", method = %request.method(), uri = %request.uri().path(), request_id)
                })
                .on_request(())
                .on_response(DefaultOnResponse::new().level(Level::INFO).latency_unit(LatencyUnit::Micros)),
        )
        .layer(SetRequestIdLayer::new(X_REQUEST_ID, MakeRequestUuid))
}

/// CORS for browser dashboards: the configured origins (none by default, or `*`), the methods
/// and headers the API uses; preflights are answered here, before routing.
pub fn cors_layer(cors: &Cors) -> CorsLayer {
    let origins = match cors {
        Cors::None => AllowOrigin::list(Vec::<HeaderValue>::new()),
        Cors::Any => AllowOrigin::any(),
        Cors::List(list) => AllowOrigin::list(list.clone()),
    };
    CorsLayer::new()
        .allow_origin(origins)
        .allow_methods([Method::GET, Method::POST])
        .allow_headers([header::CONTENT_TYPE, header::ACCEPT, X_REQUEST_ID])
        .expose_headers([X_REQUEST_ID, header::RETRY_AFTER])
        .max_age(PREFLIGHT_MAX_AGE)
}
