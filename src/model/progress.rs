//! Cooperative cancellation and work accounting: the one mechanism every long loop checks.
//!
//! The server runs an analysis on a blocking thread inside [`track`] with a [`CancelFlag`].
//! Loops over time samples call [`samples`] for the samples they compute (counted for the
//! `/metrics` samples counter); loops over anything else (Newton iterations, least-squares rows,
//! chamber cells, size-reduction zones) call [`work`] with the units they do, counted separately.
//! Every [`CHECK_EVERY`] samples or [`WORK_CHECK_EVERY`] work units the flag is read and, once it is
//! raised (request timed out, client gone, drain over), the loop stops with [`Cancelled`], which
//! maps to `EngineError::Cancelled` (and, through [`ValidationError`], from loops that only return
//! validation errors). Outside [`track`] (the CLI, unit tests) nothing ever cancels, so the model
//! keeps plain, argument-free signatures. Plain std: the model imports no engine or runtime.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::validation::ValidationError;

/// The flag is read once per this many samples: an atomic load per 256 samples is free next
/// to 256 inverse kinematics, and cancellation still lands within about a millisecond.
pub const CHECK_EVERY: u64 = 256;

/// The flag is read once per this many work units. A unit is at most a few microseconds (one
/// Newton iteration of forward kinematics, one least-squares row, one chamber cell at one sample,
/// one zone of the size reduction), so a cancelled loop stops within a few milliseconds.
pub const WORK_CHECK_EVERY: u64 = 1024;

/// A computation stopped because its flag was raised; `t` (s) is the sample time when known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cancelled {
    pub t: Option<f64>,
}

impl std::fmt::Display for Cancelled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.t {
            Some(t) => write!(f, "the computation was cancelled at t = {t} s"),
            None => write!(f, "the computation was cancelled"),
        }
    }
}

impl std::error::Error for Cancelled {}

impl From<Cancelled> for ValidationError {
    fn from(_: Cancelled) -> Self {
        ValidationError::cancelled()
    }
}

/// Raised by the owner of a computation to stop it at the next check. A flag made with
/// [`CancelFlag::child`] also counts as raised when its parent is (the server's drain flag).
#[derive(Debug, Clone, Default)]
pub struct CancelFlag {
    own: Arc<AtomicBool>,
    parent: Option<Arc<AtomicBool>>,
}

impl CancelFlag {
    pub fn new() -> Self {
        Self::default()
    }

    /// A new flag that is also raised when `self` is (raising it does not raise `self`).
    pub fn child(&self) -> Self {
        Self { own: Arc::default(), parent: Some(self.own.clone()) }
    }

    pub fn cancel(&self) {
        self.own.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.own.load(Ordering::Relaxed) || self.parent.as_ref().is_some_and(|p| p.load(Ordering::Relaxed))
    }
}

/// Raises its flag when dropped: the future or the stream that owns a computation ended for
/// any reason (done, timed out, its client gone), so the computation stops at its next check.
#[derive(Debug)]
pub struct CancelOnDrop(pub CancelFlag);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

/// What [`track`] counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub samples: u64,
    pub work: u64,
}

/// Extra threads granted to a tracked computation; they are given back when this is dropped.
pub type ThreadGrant = Box<dyn Send>;

/// Grants up to the asked number of extra threads (the count granted and its guard): the owner
/// of a computation shares them with its own concurrency limit (the server's analysis slots).
pub type ThreadBudget = Arc<dyn Fn(usize) -> (usize, ThreadGrant) + Send + Sync>;

thread_local! {
    static SAMPLES: Cell<u64> = const { Cell::new(0) };
    static WORK: Cell<u64> = const { Cell::new(0) };
    static FLAG: RefCell<Option<CancelFlag>> = const { RefCell::new(None) };
    static BUDGET: RefCell<Option<ThreadBudget>> = const { RefCell::new(None) };
}

/// Run `work` as [`track`] does, its extra threads granted by `budget` ([`extra_threads`]).
pub fn track_with_budget<R>(flag: CancelFlag, budget: ThreadBudget, work: impl FnOnce() -> R) -> (R, Counts) {
    struct Restore(Option<ThreadBudget>);
    impl Drop for Restore {
        fn drop(&mut self) {
            BUDGET.with(|b| *b.borrow_mut() = self.0.take());
        }
    }
    let _restore = Restore(BUDGET.with(|b| b.borrow_mut().replace(budget)));
    track_here(flag, work)
}

/// Up to `wanted` extra threads for the current computation, and the guard that holds them.
/// Under [`track_with_budget`] the budget decides, under [`track`] there are none (its owner
/// grants none: a sweep's points already use every thread it has); outside both (the CLI,
/// library use) the machine's other cores are free to take.
pub fn extra_threads(wanted: usize) -> (usize, ThreadGrant) {
    match BUDGET.with(|b| b.borrow().clone()) {
        Some(budget) => {
            let (granted, grant) = budget(wanted);
            (granted.min(wanted), grant)
        }
        None => (wanted.min(cores().saturating_sub(1)), Box::new(())),
    }
}

/// The cores this process may use, read once: `available_parallelism` reads the cgroup files
/// on every call (≈ 70 µs, a tenth of a 2001-sample cycle).
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The flag of the computation running on this thread (a never-raised one outside [`track`]),
/// for the worker threads it starts: each runs its part under [`track`] with it.
pub fn current_flag() -> CancelFlag {
    FLAG.with(|f| f.borrow().clone()).unwrap_or_default()
}

/// Add what a worker thread counted (under its own [`track`]) to this thread's counts.
pub fn credit(counts: Counts) {
    SAMPLES.with(|s| s.set(s.get().wrapping_add(counts.samples)));
    WORK.with(|s| s.set(s.get().wrapping_add(counts.work)));
}

/// Run `work` on this thread under `flag`, on this thread alone; returns its result and what
/// it counted.
pub fn track<R>(flag: CancelFlag, work: impl FnOnce() -> R) -> (R, Counts) {
    track_with_budget(flag, Arc::new(|_| (0, Box::new(()))), work)
}

fn track_here<R>(flag: CancelFlag, work: impl FnOnce() -> R) -> (R, Counts) {
    /// Restores the thread's previous state even if `work` panics (blocking threads are reused).
    struct Restore(Option<CancelFlag>, Counts);
    impl Drop for Restore {
        fn drop(&mut self) {
            FLAG.with(|f| *f.borrow_mut() = self.0.take());
            SAMPLES.with(|s| s.set(self.1.samples));
            WORK.with(|s| s.set(self.1.work));
        }
    }
    let previous = FLAG.with(|f| f.borrow_mut().replace(flag));
    let counts = Counts { samples: SAMPLES.with(|s| s.replace(0)), work: WORK.with(|s| s.replace(0)) };
    let _restore = Restore(previous, counts);
    let result = work();
    (result, Counts { samples: SAMPLES.with(|s| s.get()), work: WORK.with(|s| s.get()) })
}

/// Add `count` to `counter`; true when the total passed a multiple of `every`.
fn advance(counter: &'static std::thread::LocalKey<Cell<u64>>, count: u64, every: u64) -> bool {
    counter.with(|s| {
        let before = s.get();
        let after = before.wrapping_add(count);
        s.set(after);
        before / every != after / every
    })
}

fn raised() -> bool {
    FLAG.with(|f| f.borrow().as_ref().is_some_and(CancelFlag::is_cancelled))
}

/// Account `count` samples, the first at time `t` (s); `Err(Cancelled)` once the computation
/// is cancelled (checked whenever the count passes a multiple of [`CHECK_EVERY`]). Call it at
/// the top of every sample loop.
pub fn samples(count: u64, t: f64) -> Result<(), Cancelled> {
    if advance(&SAMPLES, count, CHECK_EVERY) && raised() {
        return Err(Cancelled { t: Some(t) });
    }
    Ok(())
}

/// Account `units` of non-sample work; `Err(Cancelled)` once the computation is cancelled
/// (checked whenever the count passes a multiple of [`WORK_CHECK_EVERY`]). Call it in every loop
/// whose trip count the request controls.
pub fn work(units: u64) -> Result<(), Cancelled> {
    if advance(&WORK, units, WORK_CHECK_EVERY) && raised() {
        return Err(Cancelled { t: None });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_samples_and_stops_once_cancelled() {
        let flag = CancelFlag::new();
        let (result, counts) = track(flag.clone(), || {
            for k in 0..1000u64 {
                if k == 300 {
                    flag.cancel();
                }
                samples(1, k as f64)?;
            }
            Ok::<(), Cancelled>(())
        });
        // Cancelled at sample 300: the next check is at the 512th sample (index 511).
        assert_eq!(result, Err(Cancelled { t: Some(511.0) }));
        assert_eq!(counts, Counts { samples: 2 * CHECK_EVERY, work: 0 });
    }

    #[test]
    fn work_is_counted_apart_from_samples_and_stops_within_one_interval() {
        let parent = CancelFlag::new();
        let flag = parent.child();
        let (result, counts) = track(flag, || {
            for k in 0..100_000u64 {
                if k == 5000 {
                    parent.cancel();
                }
                work(1)?;
            }
            Ok::<(), Cancelled>(())
        });
        assert_eq!(result, Err(Cancelled { t: None }));
        assert_eq!(counts.samples, 0);
        assert!(counts.work > 5000 && counts.work <= 5000 + WORK_CHECK_EVERY, "{counts:?}");
    }

    #[test]
    fn extra_threads_come_from_the_budget_and_none_under_plain_track() {
        let budget: ThreadBudget = Arc::new(|wanted: usize| (wanted.min(2), Box::new(())));
        assert_eq!(track_with_budget(CancelFlag::new(), budget, || extra_threads(5).0).0, 2);
        assert_eq!(track(CancelFlag::new(), || extra_threads(5).0).0, 0);
        // Nested: the inner plain track grants none, and the outer budget is back afterwards.
        let budget: ThreadBudget = Arc::new(|wanted: usize| (wanted, Box::new(())));
        let (outer, _) = track_with_budget(CancelFlag::new(), budget, || {
            assert_eq!(track(CancelFlag::new(), || extra_threads(3).0).0, 0);
            extra_threads(3).0
        });
        assert_eq!(outer, 3);
    }

    #[test]
    fn a_child_does_not_raise_its_parent() {
        let parent = CancelFlag::new();
        let child = parent.child();
        child.cancel();
        assert!(child.is_cancelled() && !parent.is_cancelled());
    }

    #[test]
    fn never_cancels_outside_track_and_restores_the_thread() {
        let flag = CancelFlag::new();
        flag.cancel();
        let (_, inner) = track(flag, || samples(1, 0.0));
        assert_eq!(inner.samples, 1);
        for k in 0..(4 * CHECK_EVERY) {
            assert!(samples(1, k as f64).is_ok());
            assert!(work(1).is_ok());
        }
    }
}
