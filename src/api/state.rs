//! Shared, immutable server state handed to every handler.

use std::sync::Arc;

use crate::config::Limits;

/// What handlers need besides the request: the limits.
#[derive(Debug, Clone)]
pub struct AppState {
    pub limits: Arc<Limits>,
}

impl AppState {
    pub fn new(limits: Limits) -> Self {
        Self { limits: Arc::new(limits) }
    }
}
