//! The sample grid analysed block by block, and which series an analysis keeps.
//!
//! Each block's columns are reduced (extremes, occurrences, energies) in time order and only the
//! samples a response returns are kept, so a summary-only cycle holds one block whatever its
//! length (issue 13). Block boundaries depend on the sample count alone, never on load or cores.

use std::ops::Range;
use std::sync::mpsc;

use super::progress;
use super::EngineError;

/// Samples per block. A grid of at most this many samples is one block; the lanes of a block
/// walk four contiguous runs of it (kinematics.rs `Batch`).
pub const BLOCK_SAMPLES: usize = 4096;

/// The blocks of a grid of `count` samples, in time order.
pub(super) fn blocks(count: usize) -> impl Iterator<Item = Range<usize>> {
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
/// grants (no more than the cores; issue 18): worker `w` of `n` takes the blocks `b ≡ w (mod n)`
/// and hands each one over when the reducer is ready for it, so at most one finished block per
/// thread waits.
/// The reduction runs on this thread in time order: the answer is the same bit for bit on any
/// number of threads, and an error is the first block's in time order, as on one thread.
pub(super) fn for_each_block<T: Send>(
    count: usize,
    compute: impl Fn(Range<usize>) -> Result<T, EngineError> + Sync,
    mut reduce: impl FnMut(T),
) -> Result<(), EngineError> {
    let block_count = count.div_ceil(BLOCK_SAMPLES);
    // More threads than cores would only take slots from other requests.
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let wanted = block_count.saturating_sub(1).min(MAX_THREADS - 1).min(cores.saturating_sub(1));
    let (extra, _grant) = progress::extra_threads(wanted);
    if extra == 0 {
        for samples in blocks(count) {
            reduce(compute(samples)?);
        }
        return Ok(());
    }
    let threads = extra + 1;
    let flag = progress::current_flag();
    std::thread::scope(|scope| {
        let workers: Vec<mpsc::Receiver<_>> = (1..threads)
            .map(|w| {
                // Rendezvous: a worker's finished block waits until the reducer takes it.
                let (sender, receiver) = mpsc::sync_channel(0);
                let (flag, compute) = (flag.clone(), &compute);
                scope.spawn(move || {
                    for b in (w..block_count).step_by(threads) {
                        let (result, counts) = progress::track(flag.clone(), || compute(block(b, count)));
                        let failed = result.is_err();
                        // The reducer stopped (an earlier block failed): nothing more is wanted.
                        if sender.send((result, counts)).is_err() || failed {
                            return;
                        }
                    }
                });
                receiver
            })
            .collect();
        for b in 0..block_count {
            let result = match b % threads {
                0 => compute(block(b, count)),
                w => match workers[w - 1].recv() {
                    Ok((result, counts)) => {
                        progress::credit(counts);
                        result
                    }
                    // A worker ends early only after sending a failure, so this is its panic,
                    // which the scope passes on.
                    Err(_) => panic!("a block worker thread panicked"),
                },
            };
            reduce(result?);
        }
        Ok(())
    })
}

/// Most threads one analysis uses: beyond 4 the blocks' reduction on one thread binds.
pub const MAX_THREADS: usize = 4;

/// What an analysis returns of its time series: every `every`-th sample (the first, then every
/// k-th) of the columns selected. Summaries and energies always cover every sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeriesSpec {
    /// Keep every `every`-th sample (≥ 1).
    pub every: usize,
    /// Sample times `t`.
    pub t: bool,
    /// The six pose columns.
    pub pose: bool,
    /// The legs' columns (kinematics, and forces and power where computed).
    pub legs: bool,
    /// cond(J_x) per sample.
    pub jacobian_condition: bool,
    /// Where forces were computed.
    pub force_valid: bool,
    /// Total power of the forces reported as `force`.
    pub power: bool,
    /// Total power of the no-load forces (a loaded cycle).
    pub power_no_load: bool,
}

impl SeriesSpec {
    /// Every column, every sample.
    pub const ALL: Self = Self {
        every: 1,
        t: true,
        pose: true,
        legs: true,
        jacobian_condition: true,
        force_valid: true,
        power: true,
        power_no_load: true,
    };

    /// No series at all: summaries and energies only.
    pub const NONE: Self = Self {
        every: 1,
        t: false,
        pose: false,
        legs: false,
        jacobian_condition: false,
        force_valid: false,
        power: false,
        power_no_load: false,
    };

    /// Samples kept of a grid of `count` samples.
    pub fn kept_samples(&self, count: usize) -> usize {
        count.div_ceil(self.every.max(1))
    }

    /// Append to `kept` the samples of `column` (the block starting at grid sample `start`) that
    /// this spec returns. The first block of an undecimated series is moved, not copied.
    pub(super) fn keep<T: Copy>(&self, kept: &mut Vec<T>, column: Vec<T>, start: usize) {
        let every = self.every.max(1);
        if every == 1 {
            if kept.is_empty() {
                *kept = column;
            } else {
                kept.extend_from_slice(&column);
            }
            return;
        }
        // The first sample of the block that is a multiple of `every` in grid numbering.
        let first = (every - start % every) % every;
        kept.extend(column.into_iter().skip(first).step_by(every));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On up to four threads (as many as the cores) every block is computed once, reduced in time order, under the flag of
    /// the computation (the workers see it raised) and with its work counted here.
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
            let compute = |samples: Range<usize>| {
                threads.lock().unwrap().insert(std::thread::current().id());
                let _ = progress::work(1);
                Ok((samples, progress::current_flag().is_cancelled()))
            };
            for_each_block(count, compute, |block| reduced.push(block))?;
            Ok::<_, EngineError>(reduced)
        });
        let reduced = result.unwrap();
        assert_eq!(reduced.iter().map(|(r, _)| r.clone()).collect::<Vec<_>>(), blocks(count).collect::<Vec<_>>());
        assert!(reduced.iter().all(|(_, raised)| *raised), "a worker ran without the caller's flag");
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        assert_eq!(threads.lock().unwrap().len(), cores.clamp(1, MAX_THREADS));
        assert_eq!(counts.work, 10, "every block's work is credited to the caller");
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
            let spec = SeriesSpec { every, ..SeriesSpec::ALL };
            let mut kept = Vec::new();
            for range in blocks(count) {
                let start = range.start;
                spec.keep(&mut kept, range.collect(), start);
            }
            let whole: Vec<usize> = (0..count).step_by(every).collect();
            assert_eq!(kept, whole, "every {every}");
            assert_eq!(kept.len(), spec.kept_samples(count));
        }
    }
}
