//! The HTTP layer: maps wire types to the physics core and errors to problem+json.
//! [`app`] builds the whole router; `main`, the tests and the benches all use it.

pub mod auth;
pub mod error;
pub mod extract;
pub mod layers;
pub mod metrics;
pub mod monitor;
pub mod openapi;
pub mod optimize;
pub mod routes;
pub mod runner;
pub mod state;
pub mod sweep;
pub mod ui;

use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};
use axum::Router;
use utoipa::OpenApi;
use utoipa_swagger_ui::SwaggerUi;

use crate::config::AppConfig;
pub use state::AppState;

/// The application: every route, the docs, the body limit, the problem+json fallbacks and the
/// operational layers (request id, logs, metrics, CORS, gzip; see [`layers`]).
/// Takes an [`AppConfig`] or just the [`crate::config::Limits`] (no CORS).
pub fn app(config: impl Into<AppConfig>) -> Router {
    let config = config.into();
    let mut state = AppState::new(config.limits, config.shutdown, config.draining);
    state.api_keys = config.api_keys;
    let body_limit = state.limits.max_body_bytes;
    // The keyed routes (auth::require_key lets everything through when no keys are configured).
    let mut keyed = Router::new()
        .route("/v1/examples/paper", get(routes::paper_example))
        .route("/v1/examples/loaded", get(routes::loaded_example))
        .route("/v1/kinematics", post(routes::kinematics))
        .route("/v1/workspace", post(routes::workspace))
        .route("/v1/trajectory/fit", post(routes::trajectory_fit))
        .route("/v1/forward-kinematics", post(routes::forward_kinematics))
        .route("/v1/size-reduction", post(routes::size_reduction))
        .route("/v1/calibrate", post(routes::calibrate))
        .route("/v1/dynamics", post(routes::dynamics))
        .route("/v1/cycle", post(routes::cycle))
        .route("/v1/sweep", post(sweep::sweep))
        .route("/v1/optimize", post(optimize::optimize))
        .route("/v1/examples/monitor", get(monitor::monitor_example))
        .route("/v1/monitor", post(monitor::monitor));
    // The stream checks its key itself: browsers cannot set headers on a WebSocket (api/monitor.rs).
    let mut open = Router::new()
        .route("/healthz", get(routes::healthz))
        .route("/readyz", get(routes::readyz))
        .route("/v1/monitor/ws", get(monitor::monitor_ws));
    if config.metrics_require_key {
        keyed = keyed.route("/metrics", get(routes::metrics));
    } else {
        open = open.route("/metrics", get(routes::metrics));
    }
    let keyed = keyed.route_layer(axum::middleware::from_fn_with_state(state.clone(), auth::require_key));
    let router = open
        .merge(keyed)
        .merge(ui::routes())
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi::ApiDoc::openapi()))
        .fallback(routes::not_found)
        .method_not_allowed_fallback(routes::method_not_allowed)
        .layer(DefaultBodyLimit::max(body_limit));
    layers::operational(router, &state, &config.cors).with_state(state)
}
