//! The sample grid analysed block by block, and which series an analysis keeps.
//!
//! Each block's columns are reduced (extremes, occurrences, energies) in time order and only the
//! samples a response returns are kept, so a summary-only cycle holds one block whatever its
//! length (issue 13). Block boundaries depend on the sample count alone, never on load or cores.

use std::ops::Range;

/// Samples per block. A grid of at most this many samples is one block; the lanes of a block
/// walk four contiguous runs of it (kinematics.rs `Batch`).
pub const BLOCK_SAMPLES: usize = 8192;

/// The blocks of a grid of `count` samples, in time order.
pub(super) fn blocks(count: usize) -> impl Iterator<Item = Range<usize>> {
    (0..count.div_ceil(BLOCK_SAMPLES)).map(move |b| b * BLOCK_SAMPLES..((b + 1) * BLOCK_SAMPLES).min(count))
}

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
