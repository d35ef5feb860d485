//! The sample grid analysed block by block, and which series an analysis keeps.
//!
//! Each block's columns are reduced (extremes, occurrences, energies) in time order and only the
//! samples a response returns are kept, so a summary-only cycle holds one block whatever its
//! length (issue 13). Block boundaries depend on the sample count alone, never on load or cores.

use std::ops::Range;
use std::sync::{Condvar, Mutex, PoisonError};

use super::columns::ColumnPool;
use super::fields::{Field, FieldSet};
use super::progress;
use super::EngineError;

/// Samples per block. A grid of at most this many samples is one block; the lanes of a block
/// walk four contiguous runs of it (kinematics.rs `Batch`).
pub const BLOCK_SAMPLES: usize = 4096;

/// The blocks of a grid of `count` samples, in time order.
#[cfg(test)]
fn blocks(count: usize) -> impl Iterator<Item = Range<usize>> {
    (0..count.div_ceil(BLOCK_SAMPLES)).map(move |b| block(b, count))
}

/// Block `b` of a grid of `count` samples.
fn block(b: usize, count: usize) -> Range<usize> {
    b * BLOCK_SAMPLES..((b + 1) * BLOCK_SAMPLES).min(count)
}

/// Compute every block of a grid of `count` samples and `reduce` the results in time order.
///
/// Blocks are independent (each starts its own cond(J_x) tracker), so with more than one block
/// they are computed on up to [`MAX_THREADS`] threads, as many as [`progress::extra_threads`]
/// grants (its owner keeps to the cores: the server, and the CLI's default; issue 18): thread
/// `w` of `n` takes the blocks `b ≡ w (mod n)` and reduces each one itself when its turn comes, so the reduction of one block overlaps the
/// computation of the next and at most one finished block per thread waits.
/// The reduction runs in time order whatever the thread: the answer is the same bit for bit on
/// any number of threads, and an error is the first block's in time order, as on one thread.
/// Both take their columns from, and give them back to, one [`ColumnPool`].
pub(super) fn for_each_block<T: Send>(
    count: usize,
    compute: impl Fn(Range<usize>, &ColumnPool) -> Result<T, EngineError> + Sync,
    reduce: impl FnMut(T, &ColumnPool) + Send,
) -> Result<(), EngineError> {
    let pool = ColumnPool::default();
    let block_count = count.div_ceil(BLOCK_SAMPLES);
    let wanted = block_count.saturating_sub(1).min(MAX_THREADS - 1);
    let (extra, _grant) = progress::extra_threads(wanted);
    let threads = extra + 1;
    let turns =
        Turns { state: Mutex::new(Turn { next: 0, failed: None, abandoned: false, reduce }), changed: Condvar::new() };
    // Thread `w`'s blocks, each reduced at its turn, until the blocks stop (a failure).
    let run = |w: usize| {
        for b in (w..block_count).step_by(threads) {
            let result = compute(block(b, count), &pool);
            if !turns.reduce_at(b, result, &pool) {
                return;
            }
        }
    };
    if threads == 1 {
        run(0);
    } else {
        let flag = progress::current_flag();
        let counts = std::thread::scope(|scope| {
            let workers: Vec<_> = (1..threads)
                .map(|w| {
                    let (flag, run, turns) = (flag.clone(), &run, &turns);
                    scope.spawn(move || {
                        // A panicking worker releases the others waiting for its block's turn.
                        let _abandon = Abandon(turns);
                        progress::track(flag, || run(w)).1
                    })
                })
                .collect();
            // A panic here releases the workers waiting for this thread's blocks.
            let _abandon = Abandon(&turns);
            run(0);
            // A worker's panic passes on (the scope would re-raise it too).
            workers
                .into_iter()
                .map(|worker| worker.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect::<Vec<_>>()
        });
        counts.into_iter().for_each(progress::credit);
    }
    let state = turns.state.into_inner().unwrap_or_else(PoisonError::into_inner);
    state.failed.map_or(Ok(()), Err)
}

/// Whose turn it is to reduce, shared by the threads of [`for_each_block`].
struct Turns<R> {
    state: Mutex<Turn<R>>,
    changed: Condvar,
}

struct Turn<R> {
    /// The next block to reduce.
    next: usize,
    /// The first failure in time order: no later block is reduced.
    failed: Option<EngineError>,
    /// A thread panicked: its blocks never come.
    abandoned: bool,
    reduce: R,
}

impl<R> Turns<R> {
    /// Wait for block `b`'s turn and reduce its `result` (or record its failure); false when the
    /// blocks stop here or stopped before.
    fn reduce_at<T>(&self, b: usize, result: Result<T, EngineError>, pool: &ColumnPool) -> bool
    where
        R: FnMut(T, &ColumnPool),
    {
        let mut turn = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        while turn.next != b && turn.failed.is_none() && !turn.abandoned {
            turn = self.changed.wait(turn).unwrap_or_else(PoisonError::into_inner);
        }
        if turn.failed.is_some() || turn.abandoned {
            return false;
        }
        let going = match result {
            Ok(block) => {
                (turn.reduce)(block, pool);
                turn.next += 1;
                true
            }
            Err(e) => {
                turn.failed = Some(e);
                false
            }
        };
        drop(turn);
        self.changed.notify_all();
        going
    }
}

/// Marks the blocks abandoned if its thread unwinds, so that no thread waits for them.
struct Abandon<'t, R>(&'t Turns<R>);

impl<R> Drop for Abandon<'_, R> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.state.lock().unwrap_or_else(PoisonError::into_inner).abandoned = true;
            self.0.changed.notify_all();
        }
    }
}

/// Most threads one analysis uses: beyond 4 the blocks' reduction on one thread binds.
pub const MAX_THREADS: usize = 4;

/// What an analysis returns: every `every`-th sample (the first, then every k-th) of the series
/// selected, and the summaries and reports selected (these always cover every sample).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputSpec {
    /// Keep every `every`-th sample (≥ 1).
    pub every: usize,
    /// The fields returned.
    pub fields: FieldSet,
}

impl OutputSpec {
    /// Every column, every sample.
    pub const ALL: Self = Self { every: 1, fields: FieldSet::ALL };

    /// No series at all: the summaries, energies and reports only.
    pub const NONE: Self =
        Self { every: 1, fields: FieldSet::of(&[Field::Summary, Field::Energy, Field::SizeReduction, Field::Chamber]) };

    /// Whether the answer returns `field`.
    pub const fn wants(&self, field: Field) -> bool {
        self.fields.contains(field)
    }

    /// Samples kept of a grid of `count` samples.
    pub fn kept_samples(&self, count: usize) -> usize {
        count.div_ceil(self.every.max(1))
    }

    /// Append to `kept` the samples of `column` (the block starting at grid sample `start`) that
    /// this spec returns. The first block of an undecimated series is moved, not copied;
    /// otherwise the column is handed back, for reuse.
    #[must_use]
    pub(super) fn keep<T: Copy>(&self, kept: &mut Vec<T>, column: Vec<T>, start: usize) -> Option<Vec<T>> {
        let every = self.every.max(1);
        if every == 1 {
            if kept.is_empty() {
                *kept = column;
                return None;
            }
            kept.extend_from_slice(&column);
            return Some(column);
        }
        // The first sample of the block that is a multiple of `every` in grid numbering.
        let first = (every - start % every) % every;
        kept.extend(column.iter().skip(first).step_by(every));
        Some(column)
    }

    /// [`Self::keep`] for a column of the pool when `selected`; the rest goes back to the pool.
    pub(super) fn keep_column(
        &self,
        selected: bool,
        kept: &mut Vec<f64>,
        column: Vec<f64>,
        start: usize,
        pool: &ColumnPool,
    ) {
        let unused = if selected { self.keep(kept, column, start) } else { Some(column) };
        if let Some(column) = unused {
            pool.recycle(column);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On four threads (whatever the cores) every block is computed once, reduced in time order,
    /// under the flag of the computation (the workers see it raised) and with its work counted here.
    #[test]
    fn threaded_blocks_are_reduced_in_order_under_the_callers_flag() {
        use crate::model::progress::{self, CancelFlag};
        let count = 9 * BLOCK_SAMPLES + 5;
        let flag = CancelFlag::new();
        flag.cancel();
        let budget: progress::ThreadBudget = std::sync::Arc::new(|wanted: usize| (wanted.min(3), Box::new(())));
        let threads = std::sync::Mutex::new(std::collections::HashSet::new());
        let (result, counts) = progress::track_with_budget(flag, budget, || {
            let mut reduced = Vec::new();
            let compute = |samples: Range<usize>, _: &ColumnPool| {
                threads.lock().unwrap().insert(std::thread::current().id());
                let _ = progress::work(1);
                Ok((samples, progress::current_flag().is_cancelled()))
            };
            for_each_block(count, compute, |block, _| reduced.push(block))?;
            Ok::<_, EngineError>(reduced)
        });
        let reduced = result.unwrap();
        assert_eq!(reduced.iter().map(|(r, _)| r.clone()).collect::<Vec<_>>(), blocks(count).collect::<Vec<_>>());
        assert!(reduced.iter().all(|(_, raised)| *raised), "a worker ran without the caller's flag");
        assert_eq!(threads.lock().unwrap().len(), MAX_THREADS);
        assert_eq!(counts.work, 10, "every block's work is credited to the caller");
    }

    /// Run `compute` over a grid of 9 blocks with every thread the engine asks for.
    fn on_every_core<T: Send>(
        compute: impl Fn(Range<usize>, &ColumnPool) -> Result<T, EngineError> + Sync,
    ) -> (Result<(), EngineError>, Vec<T>) {
        use crate::model::progress::{self, CancelFlag};
        let budget: progress::ThreadBudget = std::sync::Arc::new(|wanted: usize| (wanted, Box::new(())));
        let mut reduced = Vec::new();
        let (result, _) = progress::track_with_budget(CancelFlag::new(), budget, || {
            for_each_block(9 * BLOCK_SAMPLES, compute, |block, _| reduced.push(block))
        });
        (result, reduced)
    }

    /// Blocks 3 and 6 fail (on whichever threads): the answer is block 3's failure, and only
    /// the blocks before it are reduced.
    #[test]
    fn the_first_failure_in_time_order_is_the_answer() {
        let (result, reduced) = on_every_core(|samples: Range<usize>, _: &ColumnPool| {
            let b = samples.start / BLOCK_SAMPLES;
            if b == 3 || b == 6 {
                return Err(EngineError::Singular { max_condition: b as f64 });
            }
            Ok(b)
        });
        assert!(matches!(result, Err(EngineError::Singular { max_condition }) if max_condition == 3.0), "{result:?}");
        assert_eq!(reduced, vec![0, 1, 2]);
    }

    /// A block that panics does not leave the other threads waiting for its turn: the panic
    /// reaches the caller.
    #[test]
    fn a_panicking_block_reaches_the_caller() {
        for panicking in [0, 1, 4] {
            let outcome = std::panic::catch_unwind(|| {
                on_every_core(|samples: Range<usize>, _: &ColumnPool| {
                    assert_ne!(samples.start / BLOCK_SAMPLES, panicking, "block {panicking} panics");
                    Ok(())
                })
            });
            assert!(outcome.is_err(), "block {panicking}'s panic was lost");
        }
    }

    #[test]
    fn blocks_cover_the_grid_once_in_order() {
        for count in [1, 2, BLOCK_SAMPLES - 1, BLOCK_SAMPLES, BLOCK_SAMPLES + 1, 3 * BLOCK_SAMPLES + 7] {
            let flat: Vec<usize> = blocks(count).flatten().collect();
            assert_eq!(flat, (0..count).collect::<Vec<_>>(), "{count}");
        }
    }

    #[test]
    fn keeping_block_by_block_equals_decimating_the_whole() {
        let count = 2 * BLOCK_SAMPLES + 123;
        for every in [1, 2, 3, 7, 1000, count + 5] {
            let spec = OutputSpec { every, ..OutputSpec::ALL };
            let mut kept = Vec::new();
            for range in blocks(count) {
                let start = range.start;
                let _ = spec.keep(&mut kept, range.collect(), start);
            }
            let whole: Vec<usize> = (0..count).step_by(every).collect();
            assert_eq!(kept, whole, "every {every}");
            assert_eq!(kept.len(), spec.kept_samples(count));
        }
    }
}
