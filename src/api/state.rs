//! Shared server state handed to every handler: the limits, the analysis permits, the metrics.

use std::sync::Arc;

use tokio::sync::Semaphore;

use super::metrics::Metrics;
use crate::config::Limits;
use crate::keys::ApiKeys;
use crate::model::progress::CancelFlag;

/// What handlers need besides the request.
#[derive(Debug, Clone)]
pub struct AppState {
    pub limits: Arc<Limits>,
    /// One permit per analysis computed at once (`Limits::max_concurrent`); see `runner`.
    pub heavy: Arc<Semaphore>,
    pub metrics: Arc<Metrics>,
    /// Raised when the drain ends: every analysis in flight is cancelled (`runner`).
    pub shutdown: CancelFlag,
    /// Raised when the drain starts: NDJSON streams end with their final line (`api::runner`).
    pub draining: CancelFlag,
    /// Accepted API keys (`--api-keys-file`); `None`: every route is open.
    pub api_keys: Option<Arc<ApiKeys>>,
    /// Request bytes being received now, against `Limits::max_inflight_body_bytes` (`api::extract`).
    pub body_bytes: Arc<Semaphore>,
}

impl AppState {
    pub fn new(limits: Limits, shutdown: CancelFlag, draining: CancelFlag) -> Self {
        let permits = limits.max_concurrent.min(Semaphore::MAX_PERMITS);
        let body_bytes = Arc::new(Semaphore::new(limits.max_inflight_body_bytes.min(Semaphore::MAX_PERMITS)));
        Self {
            heavy: Arc::new(Semaphore::new(permits)),
            limits: Arc::new(limits),
            metrics: Arc::default(),
            shutdown,
            draining,
            api_keys: None,
            body_bytes,
        }
    }

    /// Analyses computing now (permits taken).
    pub fn heavy_in_flight(&self) -> usize {
        self.limits.max_concurrent.min(Semaphore::MAX_PERMITS).saturating_sub(self.heavy.available_permits())
    }
}
