//! The top-level fields of the series answers (`/v1/kinematics`, `/v1/dynamics`, `/v1/cycle`):
//! one typed name each ([`Field`]), the set an answer returns ([`FieldSet`]), and what each
//! analysis has ([`Analysis`]: its fields in order, its series and their numbers per sample).
//! Parsing `output.fields`, the answer-size estimate (every route, the CLI and sweeps) and the
//! engine's choice of what to keep all read them from here (issue #27).

/// A top-level field of a series answer, by its JSON name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Field {
    T,
    Pose,
    Legs,
    JacobianCondition,
    ForceValid,
    Power,
    PowerNoLoad,
    CrushingWrench,
    Energy,
    Summary,
    SizeReduction,
    Chamber,
}

impl Field {
    /// Every field, in the order of the answers.
    pub const ALL: [Field; 12] = [
        Field::T,
        Field::Pose,
        Field::Legs,
        Field::JacobianCondition,
        Field::ForceValid,
        Field::Power,
        Field::PowerNoLoad,
        Field::CrushingWrench,
        Field::Energy,
        Field::Summary,
        Field::SizeReduction,
        Field::Chamber,
    ];

    /// The JSON name (the answers' serde names, snake_case).
    pub const fn name(self) -> &'static str {
        match self {
            Field::T => "t",
            Field::Pose => "pose",
            Field::Legs => "legs",
            Field::JacobianCondition => "jacobian_condition",
            Field::ForceValid => "force_valid",
            Field::Power => "power",
            Field::PowerNoLoad => "power_no_load",
            Field::CrushingWrench => "crushing_wrench",
            Field::Energy => "energy",
            Field::Summary => "summary",
            Field::SizeReduction => "size_reduction",
            Field::Chamber => "chamber",
        }
    }

    /// The field of a JSON name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    const fn bit(self) -> u16 {
        1 << self as u16
    }
}

/// A set of fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FieldSet(u16);

impl FieldSet {
    /// No field.
    pub const EMPTY: Self = Self(0);
    /// Every field.
    pub const ALL: Self = Self::of(&Field::ALL);

    /// The set of `fields`.
    pub const fn of(fields: &[Field]) -> Self {
        let mut bits = 0;
        let mut k = 0;
        while k < fields.len() {
            bits |= fields[k].bit();
            k += 1;
        }
        Self(bits)
    }

    /// This set with `field` in it.
    pub const fn with(self, field: Field) -> Self {
        Self(self.0 | field.bit())
    }

    pub const fn contains(self, field: Field) -> bool {
        self.0 & field.bit() != 0
    }
}

/// An analysis answered with series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Analysis {
    Kinematics,
    Dynamics,
    Cycle,
}

impl Analysis {
    /// The top-level fields of its answer, in order.
    pub const fn fields(self) -> &'static [Field] {
        use Field::*;
        match self {
            Analysis::Kinematics => &[T, Pose, Legs, JacobianCondition, Summary],
            Analysis::Dynamics => &[T, Pose, Legs, JacobianCondition, ForceValid, Power, Energy, Summary],
            // A cycle answer has every field.
            Analysis::Cycle => &Field::ALL,
        }
    }

    /// Its series, each with the numbers it holds per returned sample (`legs`: six legs × their
    /// columns: 3 of kinematics; + force and power; + the no-load force and power of a cycle).
    pub const fn series(self) -> &'static [(Field, u64)] {
        use Field::*;
        match self {
            Analysis::Kinematics => &[(T, 1), (Pose, 6), (Legs, 18), (JacobianCondition, 1)],
            Analysis::Dynamics => &[(T, 1), (Pose, 6), (Legs, 30), (JacobianCondition, 1), (ForceValid, 1), (Power, 1)],
            Analysis::Cycle => &[
                (T, 1),
                (Pose, 6),
                (Legs, 42),
                (JacobianCondition, 1),
                (ForceValid, 1),
                (Power, 1),
                (PowerNoLoad, 1),
                (CrushingWrench, 6),
            ],
        }
    }

    /// Whether `field` is one of its answer's fields.
    pub fn has(self, field: Field) -> bool {
        self.fields().contains(&field)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_sets_hold_what_was_put_in() {
        for f in Field::ALL {
            assert_eq!(Field::from_name(f.name()), Some(f));
            assert!(FieldSet::ALL.contains(f) && !FieldSet::EMPTY.contains(f));
            assert!(FieldSet::EMPTY.with(f).contains(f));
            assert!(Field::ALL.iter().filter(|&&g| g != f).all(|&g| !FieldSet::EMPTY.with(f).contains(g)));
        }
        assert_eq!(Field::from_name("tt"), None);
        for a in [Analysis::Kinematics, Analysis::Dynamics, Analysis::Cycle] {
            // Every series is a field of its answer, in the answer's order.
            let series: Vec<Field> = a.series().iter().map(|(f, _)| *f).collect();
            let in_order: Vec<Field> = a.fields().iter().copied().filter(|f| series.contains(f)).collect();
            assert_eq!(series, in_order, "{a:?}");
        }
    }
}
