//! The HTTP service through `oneshot` and a real server: the contract of every route, bounds and
//! production behaviour, cancellation, formats, the WebSocket monitor, the /ui/ page and the
//! checked-in OpenAPI document. One binary, a module per area.

#[path = "../common/mod.rs"]
mod common;

mod api;
mod bounds;
mod calibrate_api;
mod cancellation;
mod engine_api;
mod formats;
mod monitor_ws;
mod openapi_descriptions;
mod openapi_sync;
mod output;
mod production;
mod server;
mod ui;
