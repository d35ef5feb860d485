//! Cooperative cancellation and sample accounting for the engine's sample loops.
//!
//! The server runs an analysis on a blocking thread inside [`track`] with a [`CancelFlag`];
//! every sample loop calls [`samples`] for the samples it computes. That counts the samples (for the
//! `/metrics` counter) and, every [`CHECK_EVERY`] samples, stops the loop with
//! [`EngineError::Cancelled`] once the flag is raised (request timed out or client gone).
//! Outside [`track`] (the CLI, unit tests) [`samples`] only counts into a thread-local and never
//! cancels, so the engine keeps plain, argument-free signatures.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::EngineError;

/// The flag is read once per this many samples: an atomic load per 256 samples is free next
/// to 256 inverse kinematics, and cancellation still lands within about a millisecond.
pub const CHECK_EVERY: u64 = 256;

/// Raised by the owner of a computation to stop it at the next check.
#[derive(Debug, Clone, Default)]
pub struct CancelFlag(Arc<AtomicBool>);

impl CancelFlag {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

thread_local! {
    static SAMPLES: Cell<u64> = const { Cell::new(0) };
    static FLAG: std::cell::RefCell<Option<CancelFlag>> = const { std::cell::RefCell::new(None) };
}

/// Run `work` on this thread under `flag`; returns its result and the samples it computed.
pub fn track<R>(flag: CancelFlag, work: impl FnOnce() -> R) -> (R, u64) {
    /// Restores the thread's previous state even if `work` panics (blocking threads are reused).
    struct Restore(Option<CancelFlag>, u64);
    impl Drop for Restore {
        fn drop(&mut self) {
            FLAG.with(|f| *f.borrow_mut() = self.0.take());
            SAMPLES.with(|s| s.set(self.1));
        }
    }
    let previous = FLAG.with(|f| f.borrow_mut().replace(flag));
    let _restore = Restore(previous, SAMPLES.with(|s| s.replace(0)));
    let result = work();
    (result, SAMPLES.with(|s| s.get()))
}

/// Account `count` samples, the first at time `t` (s); `Err(Cancelled)` once the computation
/// is cancelled (checked whenever the count passes a multiple of [`CHECK_EVERY`]). Call it at
/// the top of every sample loop of the engine.
pub fn samples(count: u64, t: f64) -> Result<(), EngineError> {
    let (before, after) = SAMPLES.with(|s| {
        let before = s.get();
        let after = before.wrapping_add(count);
        s.set(after);
        (before, after)
    });
    let checkpoint = before / CHECK_EVERY != after / CHECK_EVERY;
    if checkpoint && FLAG.with(|f| f.borrow().as_ref().is_some_and(CancelFlag::is_cancelled)) {
        return Err(EngineError::Cancelled { t });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_samples_and_stops_once_cancelled() {
        let flag = CancelFlag::new();
        let (result, samples) = track(flag.clone(), || {
            for k in 0..1000u64 {
                if k == 300 {
                    flag.cancel();
                }
                samples(1, k as f64)?;
            }
            Ok::<(), EngineError>(())
        });
        // Cancelled at sample 300: the next check is at the 512th sample (index 511).
        assert_eq!(result, Err(EngineError::Cancelled { t: 511.0 }));
        assert_eq!(samples, 2 * CHECK_EVERY);
    }

    #[test]
    fn never_cancels_outside_track_and_restores_the_thread() {
        let flag = CancelFlag::new();
        flag.cancel();
        let (_, inner) = track(flag, || samples(1, 0.0));
        assert_eq!(inner, 1);
        for k in 0..(4 * CHECK_EVERY) {
            assert!(samples(1, k as f64).is_ok());
        }
    }
}
