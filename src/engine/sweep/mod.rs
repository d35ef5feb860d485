//! Design studies as a worker pool: the points of a grid (or zip) of axes, evaluated on a bounded
//! pool of threads, each handed to a callback as it finishes (the NDJSON stream) and returned in
//! index order (the JSON answer); [`objective::choose`] picks the best point and the Pareto
//! front over their scores; [`merge`] joins the points of shards run apart.
//!
//! The engine knows how many values each axis has, not what they are nor how a point's request
//! is built: `wire::sweep` sets the values in the request (JSON Pointers), evaluates it on the
//! `/v1/cycle` path and reads the scores from the result. Every worker runs its points inside
//! [`progress::track`] with the sweep's flag, so a timeout, a disconnect or the drain stops every
//! worker at its next check.

pub mod objective;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub use objective::{choose, Sense};

use super::progress::{self, CancelFlag};
use crate::model::validation::{FieldPath, ValidationError};

/// Bounds on one sweep (`config::Limits`: `--max-sweep-points`, `--max-sweep-samples`).
#[derive(Debug, Clone, Copy)]
pub struct SweepLimits {
    /// Most points in one sweep.
    pub max_points: usize,
    /// Most time samples over all the points of one sweep.
    pub max_samples: u64,
}

/// How the axes' values combine into points.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Combine {
    /// Every combination, row-major over the axes in the order given (the last axis fastest).
    #[default]
    Grid,
    /// The i-th values of every axis together (all axes have the same number of values).
    Zip,
}

/// The points of a sweep: how many values each axis has and how they combine.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    lengths: Vec<usize>,
    combine: Combine,
    count: usize,
}

impl Layout {
    /// The layout of axes with `lengths` values each, at most `max_points` points. Field paths:
    /// `axes` (none, or too many points), `axes[k].values` (none, or a zip of unequal lengths).
    pub fn new(lengths: Vec<usize>, combine: Combine, max_points: usize) -> Result<Self, ValidationError> {
        if lengths.is_empty() {
            return Err(ValidationError::new("axes", "give at least one axis"));
        }
        let values_of = |k: usize| FieldPath::name("axes").item(k).then("values");
        if let Some(k) = lengths.iter().position(|&n| n == 0) {
            return Err(ValidationError::new(values_of(k), "give at least one value"));
        }
        let too_many = |what: String| {
            ValidationError::new("axes", format!("{what} exceeds the limit of {max_points} points per sweep"))
        };
        let count = match combine {
            Combine::Grid => lengths.iter().try_fold(1usize, |n, &len| n.checked_mul(len)),
            Combine::Zip => {
                let n = lengths[0];
                if let Some(k) = lengths.iter().position(|&len| len != n) {
                    return Err(ValidationError::new(
                        values_of(k),
                        format!("`zip` takes the i-th values together: {} values here, {n} on axes[0]", lengths[k]),
                    ));
                }
                Some(n)
            }
        };
        match count {
            Some(count) if count <= max_points => Ok(Self { lengths, combine, count }),
            Some(n) => Err(too_many(format!("the sweep has {n} points, which"))),
            None => Err(too_many("the number of points".to_string())),
        }
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Which value of each axis point `index` takes (grid: row-major, last axis fastest).
    pub fn positions(&self, index: usize) -> Vec<usize> {
        match self.combine {
            Combine::Zip => vec![index; self.lengths.len()],
            Combine::Grid => {
                let mut rest = index;
                let mut at = vec![0; self.lengths.len()];
                for (k, &len) in self.lengths.iter().enumerate().rev() {
                    at[k] = rest % len;
                    rest /= len;
                }
                at
            }
        }
    }

    /// How many points take each value of axis `k` (a grid repeats it `count / n` times, a zip once).
    pub fn repeats(&self, k: usize) -> u64 {
        match self.combine {
            Combine::Grid => (self.count / self.lengths[k].max(1)) as u64,
            Combine::Zip => 1,
        }
    }
}

/// `count` evenly spaced floats from `start` to `end` inclusive (`count` ≥ 1; one value is
/// `start`). `count` is checked against `max_values` before anything of its size is built, and
/// every value must be finite (`±1e308` would overflow in the middle). Field paths: `range…`.
pub fn range(start: f64, end: f64, count: u64, max_values: usize) -> Result<Vec<f64>, ValidationError> {
    if !start.is_finite() {
        return Err(ValidationError::new("range.start", "must be a finite number"));
    }
    if !end.is_finite() {
        return Err(ValidationError::new("range.end", "must be a finite number"));
    }
    if count == 0 {
        return Err(ValidationError::new("range.count", "must be ≥ 1"));
    }
    let count = match usize::try_from(count) {
        Ok(n) if n <= max_values => n,
        _ => {
            return Err(ValidationError::new(
                "range.count",
                format!("{count} values exceed the limit of {max_values} points per sweep (--max-sweep-points)"),
            ))
        }
    };
    let value = |i: usize| match (i, count) {
        (0, _) => start,
        (i, n) if i + 1 == n => end,
        (i, n) => start + (end - start) * i as f64 / (n - 1) as f64,
    };
    if let Some(i) = (0..count).find(|&i| !value(i).is_finite()) {
        return Err(ValidationError::new(
            "range",
            format!("value {i} of the range from {start} to {end} is not a finite number (the span overflows)"),
        ));
    }
    Ok((0..count).map(value).collect())
}

/// The sweep was stopped (cancelled, timed out, or the consumer went away) before every point ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped;

/// Evaluate the points `indices` on `threads` threads (at least one), calling `on_point` on
/// this thread for each as it finishes (returning `false` stops the sweep). Returns the points
/// in the order of `indices` and the time samples computed, or [`Stopped`] once `cancel` is
/// raised (the remaining points are not started; running ones stop at their next `progress`
/// check: each worker evaluates under [`progress::track`] with `cancel`). `evaluate` returns
/// `None` when it was cancelled.
pub fn run<T, E, F>(
    indices: &[usize],
    threads: usize,
    cancel: &CancelFlag,
    evaluate: E,
    mut on_point: F,
) -> Result<(Vec<T>, u64), Stopped>
where
    T: Send,
    E: Fn(usize) -> Option<T> + Sync,
    F: FnMut(&T) -> bool,
{
    let next = AtomicUsize::new(0);
    let mut points = Vec::with_capacity(indices.len());
    let mut samples = 0u64;
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, T, u64)>();
        let (next, evaluate) = (&next, &evaluate);
        for _ in 0..threads.clamp(1, indices.len().max(1)) {
            let tx = tx.clone();
            scope.spawn(move || {
                // Bounded: each thread takes indices until none remain or the sweep is stopped.
                while !cancel.is_cancelled() {
                    let slot = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&index) = indices.get(slot) else { break };
                    // The cancel flag and the sample accounting are per thread: track them here.
                    let (point, counts) = progress::track(cancel.clone(), || evaluate(index));
                    // A point that ended while the flag was up may be an artefact of the stop.
                    let Some(point) = point.filter(|_| !cancel.is_cancelled()) else { break };
                    if tx.send((slot, point, counts.samples)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        // Points already queued when the consumer goes away are drained unseen.
        let mut listening = true;
        for (slot, point, computed) in rx {
            samples += computed;
            if listening && !cancel.is_cancelled() && !on_point(&point) {
                listening = false;
                cancel.cancel();
            }
            points.push((slot, point));
        }
    });
    if cancel.is_cancelled() || points.len() < indices.len() {
        return Err(Stopped);
    }
    points.sort_by_key(|(slot, _)| *slot);
    Ok((points.into_iter().map(|(_, point)| point).collect(), samples))
}

/// The indices of shard `index` of `of` of a sweep of `total` points (`point % of == index`),
/// ascending.
pub fn shard_indices(index: usize, of: usize, total: usize) -> Vec<usize> {
    (index..total).step_by(of.max(1)).collect()
}

/// Join the points of every shard (any order) into the full set, in index order: each index of
/// `0..total` exactly once, else an error saying which is missing or repeated.
pub fn merge<T>(mut points: Vec<T>, index: impl Fn(&T) -> usize, total: usize) -> Result<Vec<T>, String> {
    points.sort_by_key(&index);
    if let Some(pair) = points.windows(2).find(|pair| index(&pair[0]) == index(&pair[1])) {
        return Err(format!("point {} appears more than once", index(&pair[0])));
    }
    // Distinct and ascending: the first index out of step is a gap.
    if let Some(expected) = points.iter().enumerate().find(|(i, p)| index(p) != *i).map(|(i, _)| i) {
        return Err(format!("point {expected} is missing"));
    }
    if points.len() < total {
        return Err(format!("point {} is missing ({} of {total} points)", points.len(), points.len()));
    }
    if points.len() > total {
        return Err(format!("point {total} is not in the sweep ({total} points)"));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_is_row_major_with_the_last_axis_fastest() {
        let layout = Layout::new(vec![2, 3], Combine::Grid, 1000).unwrap();
        assert_eq!(layout.count(), 6);
        let got: Vec<Vec<usize>> = (0..6).map(|i| layout.positions(i)).collect();
        let want: Vec<Vec<usize>> = (0..2).flat_map(|a| (0..3).map(move |b| vec![a, b])).collect();
        assert_eq!(got, want);
        assert_eq!((layout.repeats(0), layout.repeats(1)), (3, 2));
    }

    #[test]
    fn zip_takes_the_ith_values_and_needs_equal_lengths() {
        let layout = Layout::new(vec![2, 2], Combine::Zip, 1000).unwrap();
        assert_eq!((layout.count(), layout.positions(1), layout.repeats(0)), (2, vec![1, 1], 1));
        assert_eq!(Layout::new(vec![2, 1], Combine::Zip, 1000).unwrap_err().field, "axes[1].values");
        assert_eq!(Layout::new(vec![2, 0], Combine::Grid, 1000).unwrap_err().field, "axes[1].values");
        assert_eq!(Layout::new(vec![], Combine::Grid, 1000).unwrap_err().field, "axes");
    }

    #[test]
    fn the_point_limit_holds_and_overflow_is_refused() {
        let e = Layout::new(vec![40, 40], Combine::Grid, 1000).unwrap_err();
        assert!(e.field == "axes" && e.reason.contains("1600 points") && e.reason.contains("1000"), "{e:?}");
        let e = Layout::new(vec![usize::MAX, 2], Combine::Grid, 1000).unwrap_err();
        assert!(e.reason.contains("the number of points"), "{}", e.reason);
    }

    #[test]
    fn range_has_both_ends_and_even_steps() {
        assert_eq!(range(1.0, 2.0, 5, 10).unwrap(), vec![1.0, 1.25, 1.5, 1.75, 2.0]);
        assert_eq!(range(3.0, 4.0, 1, 10).unwrap(), vec![3.0]);
        assert_eq!(range(0.0, 1.0, 0, 10).unwrap_err().field, "range.count");
    }

    /// A count is checked before its values are built (2e10 values would be 160 GB), up to the
    /// largest u64; an overflowing span is refused, never echoed as `null`.
    #[test]
    fn range_counts_and_spans_are_checked_before_building() {
        for count in [11, 20_000_000_000, u64::MAX] {
            let e = range(0.0, 1.0, count, 10).unwrap_err();
            assert_eq!(e.field, "range.count");
            assert!(e.reason.contains("limit of 10"), "{}", e.reason);
        }
        assert_eq!(range(-1e308, 1e308, 3, 10).unwrap_err().field, "range");
        assert!(range(-1e308, 1e308, 2, 10).is_ok(), "both ends are finite");
    }

    #[test]
    fn shards_cover_every_index_once_and_merge_checks_it() {
        for of in 1..=7 {
            let mut all: Vec<usize> = (0..of).flat_map(|index| shard_indices(index, of, 23)).collect();
            all.sort();
            assert_eq!(all, (0..23).collect::<Vec<_>>());
        }
        let merged = |points: Vec<usize>, total| merge(points, |&p| p, total);
        assert_eq!(merged(vec![1, 0], 2).unwrap(), vec![0, 1]);
        assert!(merged(vec![1, 1], 2).unwrap_err().contains("more than once"));
        assert!(merged(vec![0, 2], 3).unwrap_err().contains("point 1 is missing"));
        assert!(merged(vec![0], 2).unwrap_err().contains("point 1 is missing"));
        assert!(merged(vec![0, 1], 1).unwrap_err().contains("point 1 is not in the sweep"));
    }

    #[test]
    fn run_returns_index_order_and_stops_when_cancelled() {
        let indices: Vec<usize> = (0..20).collect();
        let echo = |index: usize| {
            progress::samples(1, 0.0).ok()?;
            Some(index)
        };
        let mut seen = 0;
        let (points, samples) = run(&indices, 3, &CancelFlag::new(), echo, |_| {
            seen += 1;
            true
        })
        .unwrap();
        assert_eq!((seen, samples), (20, 20));
        assert_eq!(points, indices);
        // A shard's indices come back in their own order.
        let odd: Vec<usize> = (1..20).step_by(2).collect();
        assert_eq!(run(&odd, 4, &CancelFlag::new(), echo, |_| true).unwrap().0, odd);
        // The consumer stops after three points (point 3 waits for the flag, as a long point
        // would): the rest never start.
        let waits = |index: usize| {
            for k in 0..if index >= 3 { 50_000_000 } else { 0 } {
                progress::samples(1, k as f64).ok()?;
            }
            echo(index)
        };
        let mut seen = 0;
        let stopped = run(&indices, 1, &CancelFlag::new(), waits, |_| {
            seen += 1;
            seen < 3
        });
        assert_eq!(stopped.unwrap_err(), Stopped);
        assert_eq!(seen, 3);
    }

    /// The flag reaches the workers' own sample loops (thread-local accounting): a point that
    /// would run 50 million samples stops at its next check once the consumer stops the sweep.
    #[test]
    fn stopping_the_sweep_stops_points_that_are_running() {
        const LONG: u64 = 50_000_000;
        let indices: Vec<usize> = (0..4).collect();
        let long_finished = AtomicUsize::new(0);
        let evaluate = |index: usize| {
            let n = if index == 0 { 1 } else { LONG };
            for k in 0..n {
                progress::samples(1, k as f64).ok()?;
            }
            if n == LONG {
                long_finished.fetch_add(1, Ordering::Relaxed);
            }
            Some(index)
        };
        let stopped = run(&indices, 3, &CancelFlag::new(), evaluate, |_| false);
        assert_eq!(stopped.unwrap_err(), Stopped);
        assert_eq!(long_finished.load(Ordering::Relaxed), 0);
    }
}
