//! The HTTP layer: maps wire types to the physics core and errors to problem+json.
//! [`app`] builds the whole router; `main`, the tests and the benches all use it.

pub mod analysis;
pub mod dto;
pub mod error;
pub mod extract;
pub mod layers;
pub mod metrics;
pub mod openapi;
pub mod output;
pub mod routes;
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
    let state = AppState::new(config.limits);
    let body_limit = state.limits.max_body_bytes;
    let router = Router::new()
        .route("/healthz", get(routes::healthz))
        .route("/readyz", get(routes::readyz))
        .route("/metrics", get(metrics::metrics))
        .route("/v1/examples/paper", get(routes::paper_example))
        .route("/v1/examples/loaded", get(routes::loaded_example))
        .route("/v1/kinematics", post(routes::kinematics))
        .route("/v1/workspace", post(routes::workspace))
        .route("/v1/trajectory/fit", post(routes::trajectory_fit))
        .route("/v1/forward-kinematics", post(routes::forward_kinematics))
        .route("/v1/size-reduction", post(routes::size_reduction))
        .route("/v1/dynamics", post(routes::dynamics))
        .route("/v1/cycle", post(routes::cycle))
        .merge(ui::routes())
        .route("/v1/sweep", post(sweep::sweep))
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi::ApiDoc::openapi()))
        .fallback(routes::not_found)
        .method_not_allowed_fallback(routes::method_not_allowed)
        .layer(DefaultBodyLimit::max(body_limit));
    layers::operational(router, &state, &config.cors).with_state(state)
}
