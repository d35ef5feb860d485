//! Shared server state handed to every handler: the limits, the analysis permits, the metrics.

use std::sync::Arc;

use tokio::sync::Semaphore;

use super::metrics::Metrics;
use crate::config::Limits;

/// What handlers need besides the request.
#[derive(Debug, Clone)]
pub struct AppState {
    pub limits: Arc<Limits>,
    /// One permit per analysis computed at once (`Limits::max_concurrent`); see `routes::run_blocking`.
    pub heavy: Arc<Semaphore>,
    pub metrics: Arc<Metrics>,
}

impl AppState {
    pub fn new(limits: Limits) -> Self {
        let permits = limits.max_concurrent.min(Semaphore::MAX_PERMITS);
        Self { heavy: Arc::new(Semaphore::new(permits)), limits: Arc::new(limits), metrics: Arc::default() }
    }

    /// Analyses computing now (permits taken).
    pub fn heavy_in_flight(&self) -> usize {
        self.limits.max_concurrent.min(Semaphore::MAX_PERMITS).saturating_sub(self.heavy.available_permits())
    }
}
