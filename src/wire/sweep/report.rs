//! What a sweep answers: each point (a JSON answer's element and an NDJSON line), the whole
//! answer with `best` and `pareto`, the stream's last line, and a shard's identity.

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::value::RawValue;
use serde_json::Value;
use utoipa::ToSchema;

use super::objective::Objective;
use crate::engine::sweep;

/// The swept values of one point, serialised as an object `{pointer: value}` in axis order.
#[derive(Debug, Clone, PartialEq, Default, ToSchema)]
#[schema(value_type = Object)]
pub struct AxisValues(pub Vec<(String, Value)>);

impl Serialize for AxisValues {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for AxisValues {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct InOrder;
        impl<'de> Visitor<'de> for InOrder {
            type Value = AxisValues;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object of pointer → value")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<AxisValues, A::Error> {
                let mut entries = Vec::new();
                while let Some(entry) = map.next_entry::<String, Value>()? {
                    entries.push(entry);
                }
                Ok(AxisValues(entries))
            }
        }
        deserializer.deserialize_map(InOrder)
    }
}

/// The best feasible point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Best {
    /// Its index.
    pub index: usize,
    /// Its swept values: JSON Pointer → value.
    pub values: AxisValues,
}

/// `best` (lowest first goal, the lower index on a tie) and, with two goals, the Pareto front.
pub fn choose(points: &[SweepPoint], objective: Option<&Objective>) -> (Option<Best>, Option<Vec<usize>>) {
    let Some(objective) = objective else { return (None, None) };
    let scored: Vec<(usize, Vec<f64>)> =
        points.iter().filter_map(|p| objective.score(p.result.as_deref()).map(|s| (p.index, s))).collect();
    let (best, pareto) = sweep::choose(&scored, objective.goals.len());
    let best = best
        .and_then(|i| points.iter().find(|p| p.index == i))
        .map(|p| Best { index: p.index, values: p.values.clone() });
    (best, pareto)
}

/// One point of the answer (and one NDJSON line).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SweepPoint {
    /// Index of the point (grid: row-major over the axes, the last axis fastest).
    pub index: usize,
    /// The swept values of this point: JSON Pointer → value.
    pub values: AxisValues,
    /// The HTTP status this point's own `POST /v1/cycle` call would get (200, 422 …).
    pub status: u16,
    /// With status 200: exactly the `/v1/cycle` answer for this point's request, shaped by its `output`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub result: Option<Box<RawValue>>,
    /// Otherwise: that call's RFC 9457 problem, fields named as in the point's request.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub problem: Option<Box<RawValue>>,
}

impl SweepPoint {
    pub fn failed(&self) -> bool {
        self.status != 200
    }
}

/// The whole answer of a sweep (`POST /v1/sweep` as JSON, `crusher-cycle sweep --merge`).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SweepReport {
    /// Number of points.
    pub count: usize,
    /// Points whose status is not 200.
    pub failed: usize,
    /// The best feasible point for the first objective (absent without an objective or when no
    /// point is feasible).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best: Option<Best>,
    /// With two objectives: the indices of the non-dominated feasible points, ascending.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pareto: Option<Vec<usize>>,
    /// Every point in index order.
    pub points: Vec<SweepPoint>,
}

impl SweepReport {
    /// The answer for `points` (in index order) under `objective`.
    pub fn new(points: Vec<SweepPoint>, objective: Option<&Objective>) -> Self {
        let (best, pareto) = choose(&points, objective);
        Self { count: points.len(), failed: points.iter().filter(|p| p.failed()).count(), best, pareto, points }
    }
}

/// The last NDJSON line of a sweep's stream (or of one shard's output).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SweepEnd {
    /// `true` when every point ran; `false` when the sweep was cut short (see `problem`).
    pub done: bool,
    /// Points in this stream.
    pub count: usize,
    /// Of which failed (status not 200).
    pub failed: usize,
    /// Wall time of the sweep (s).
    pub elapsed_s: f64,
    /// As in the JSON answer (over this stream's points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best: Option<Best>,
    /// As in the JSON answer (over this stream's points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pareto: Option<Vec<usize>>,
    /// Why the sweep was cut short (RFC 9457), with `done: false`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub problem: Option<Box<RawValue>>,
    /// CLI shards only: which shard this is, for `--merge`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

impl SweepEnd {
    /// The final line of a stream whose every point ran (`best` and `pareto` over `report`).
    pub fn finished(elapsed_s: f64, report: SweepReport) -> Self {
        Self {
            done: true,
            count: report.count,
            failed: report.failed,
            elapsed_s,
            best: report.best,
            pareto: report.pareto,
            problem: None,
            shard: None,
        }
    }

    /// The final line of a stream cut short after `count` points (`failed` of them failed).
    pub fn cut_short(count: usize, failed: usize, elapsed_s: f64, problem: Box<RawValue>) -> Self {
        Self { done: false, count, failed, elapsed_s, best: None, pareto: None, problem: Some(problem), shard: None }
    }
}

/// Shard `index` of `of` of a sweep of `total` points: the points with `point % of == index`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Shard {
    /// This shard, 0 ≤ index < of.
    pub index: usize,
    /// Number of shards.
    pub of: usize,
    /// Points in the whole sweep.
    pub total: usize,
    /// The sweep's objective as given (so `--merge` can choose the best point and the front).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub objective: Option<Value>,
    /// The sweep's identity (hex digest of the request and the program version, no unit):
    /// `--merge` refuses a shard of another sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<String>,
}

impl Shard {
    /// The indices of this shard, ascending.
    pub fn indices(&self) -> Vec<usize> {
        sweep::shard_indices(self.index, self.of, self.total)
    }
}

/// Join the points of every shard (any order) into the full set, in index order
/// ([`sweep::merge`]).
pub fn merge(points: Vec<SweepPoint>, total: usize) -> Result<Vec<SweepPoint>, String> {
    sweep::merge(points, |p| p.index, total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::sweep::Sense;
    use crate::wire::{Constraint, Goal};
    use serde_json::json;

    fn point(index: usize, result: Value) -> SweepPoint {
        SweepPoint {
            index,
            values: AxisValues(vec![("/a".into(), json!(index))]),
            status: 200,
            result: Some(RawValue::from_string(result.to_string()).unwrap()),
            problem: None,
        }
    }

    #[test]
    fn constraints_and_missing_numbers_make_points_infeasible() {
        let points =
            vec![point(0, json!({"f": 5.0, "m": 1.0})), point(1, json!({"f": 2.0, "m": 3.0})), point(2, json!({}))];
        let goal = |sense| Goal { pointer: "/f".into(), sense };
        let limit = Constraint { pointer: "/m".into(), min: None, max: Some(2.0), equals: None };
        let objective = Objective { goals: vec![goal(Sense::Minimize)], subject_to: vec![limit] };
        assert_eq!(choose(&points, Some(&objective)).0.unwrap().index, 0);
        let objective = Objective { goals: vec![goal(Sense::Maximize)], subject_to: vec![] };
        let (best, pareto) = choose(&points, Some(&objective));
        assert_eq!((best.unwrap().index, pareto), (0, None));
        let mut failed = point(0, json!({"f": 1.0}));
        failed.status = 422;
        (failed.result, failed.problem) = (None, failed.result);
        assert_eq!(choose(&[failed], Some(&objective)).0, None);
    }
}
