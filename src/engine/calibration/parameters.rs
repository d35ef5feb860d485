//! The fittable parameters: one table row each (request name, bounds, validity, typical
//! scale, the slot in the laws), and the laws they belong to.

use crate::model::chamber::pressure::PressureLaw;
use crate::model::comminution::selection::{COMPRESSION_EXPONENT_RANGE, COMPRESSION_SCALE_RANGE};
use crate::model::comminution::{Breakage, SeedLaw, Selection, T10Law};
use crate::model::validation::ValidationError;

/// A parameter that can be fitted, by its request name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Parameter {
    Alpha1,
    Alpha2,
    K3,
    A1,
    A2,
    A3,
    A4,
    K1,
    K2,
    KSigma,
    CompressionScale,
    CompressionExponent,
    T10A,
    T10B,
}

/// Everything calibration knows about one parameter, in one row of [`TABLE`].
struct ParameterRow {
    /// The request name, also the field path of its start value.
    name: &'static str,
    /// Default bounds (see [`Parameter::default_bounds`]).
    bounds: (f64, f64),
    /// The smallest value the law admits and whether it is itself admissible.
    validity: Option<(f64, bool)>,
    /// The typical magnitude when the default is zero or absent (else the default's magnitude).
    typical_when_no_default: f64,
    /// Where the parameter lives in the laws (None: the t10 law is absent).
    slot: fn(&mut Laws) -> Option<&mut f64>,
}

const NONE: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);
const NON_NEGATIVE: (f64, f64) = (0.0, f64::INFINITY);

/// One row per parameter, in the order of [`Parameter::ALL`]. Default bounds: the literature
/// ranges of the King/Whiten ramp (α1 0.5–0.95, α2 1.7–3.5, K3 1–3; King 2001); none for
/// a1..a4 (their admissible region is m > 0 and κ ∈ [0, 1] at every zone of the surveys,
/// enforced on every step); ≥ 0 for the pressure law; MODEL.md §6's admissible ranges of φ's
/// constants and of A (a fraction). Validity (MODEL.md §6–7): α1 ≥ 0, α2 > 0, K3 > 0,
/// k1, k2, kσ ≥ 0; a1..a4 free. The typical magnitude of k1 (default 0) is the linear
/// coefficient that matches the default k2 ε² at ε = 0.2.
#[rustfmt::skip]
const TABLE: [ParameterRow; 14] = [
    ParameterRow { name: "selection.alpha1", bounds: (0.5, 0.95), validity: Some((0.0, true)), typical_when_no_default: 0.0, slot: |l| Some(&mut l.selection.alpha1) },
    ParameterRow { name: "selection.alpha2", bounds: (1.7, 3.5), validity: Some((0.0, false)), typical_when_no_default: 0.0, slot: |l| Some(&mut l.selection.alpha2) },
    ParameterRow { name: "selection.k3", bounds: (1.0, 3.0), validity: Some((0.0, false)), typical_when_no_default: 0.0, slot: |l| Some(&mut l.selection.k3) },
    ParameterRow { name: "breakage.a1", bounds: NONE, validity: None, typical_when_no_default: 0.0, slot: |l| seed(l).map(|s| &mut s.a1) },
    ParameterRow { name: "breakage.a2", bounds: NONE, validity: None, typical_when_no_default: 0.0, slot: |l| seed(l).map(|s| &mut s.a2) },
    ParameterRow { name: "breakage.a3", bounds: NONE, validity: None, typical_when_no_default: 0.0, slot: |l| seed(l).map(|s| &mut s.a3) },
    ParameterRow { name: "breakage.a4", bounds: NONE, validity: None, typical_when_no_default: 0.0, slot: |l| seed(l).map(|s| &mut s.a4) },
    ParameterRow { name: "pressure.k1", bounds: NON_NEGATIVE, validity: Some((0.0, true)), typical_when_no_default: 5e7, slot: |l| Some(&mut l.pressure.k1) },
    ParameterRow { name: "pressure.k2", bounds: NON_NEGATIVE, validity: Some((0.0, true)), typical_when_no_default: 0.0, slot: |l| Some(&mut l.pressure.k2) },
    ParameterRow { name: "pressure.k_sigma", bounds: NON_NEGATIVE, validity: Some((0.0, true)), typical_when_no_default: 1.0, slot: |l| Some(&mut l.pressure.k_sigma) },
    ParameterRow { name: "selection.compression_scale", bounds: COMPRESSION_SCALE_RANGE, validity: Some((COMPRESSION_SCALE_RANGE.0, true)), typical_when_no_default: 0.0, slot: |l| Some(&mut l.selection.compression_scale) },
    ParameterRow { name: "selection.compression_exponent", bounds: COMPRESSION_EXPONENT_RANGE, validity: Some((COMPRESSION_EXPONENT_RANGE.0, true)), typical_when_no_default: 0.0, slot: |l| Some(&mut l.selection.compression_exponent) },
    ParameterRow { name: "breakage.t10.a", bounds: (0.0, 1.0), validity: Some((0.0, false)), typical_when_no_default: 0.5, slot: |l| t10(l).map(|t| &mut t.a) },
    ParameterRow { name: "breakage.t10.b", bounds: NON_NEGATIVE, validity: Some((0.0, false)), typical_when_no_default: 1.0, slot: |l| t10(l).map(|t| &mut t.b) },
];

impl Parameter {
    /// Every parameter, in the order of the names.
    pub const ALL: [Parameter; 14] = [
        Parameter::Alpha1,
        Parameter::Alpha2,
        Parameter::K3,
        Parameter::A1,
        Parameter::A2,
        Parameter::A3,
        Parameter::A4,
        Parameter::K1,
        Parameter::K2,
        Parameter::KSigma,
        Parameter::CompressionScale,
        Parameter::CompressionExponent,
        Parameter::T10A,
        Parameter::T10B,
    ];

    fn row(self) -> &'static ParameterRow {
        &TABLE[self as usize]
    }

    /// The request name, also the field path of the start value (`selection.alpha1`, …).
    pub fn name(self) -> &'static str {
        self.row().name
    }

    /// The parameter of a request name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Default bounds (the table's literature ranges; none for a1..a4, whose admissible region
    /// is enforced on every step).
    pub fn default_bounds(self) -> (f64, f64) {
        self.row().bounds
    }

    /// The smallest value the law admits and whether it is itself admissible.
    pub(super) fn validity(self) -> Option<(f64, bool)> {
        self.row().validity
    }

    /// Typical magnitude, the floor of the finite-difference step scale (a parameter at 0 still
    /// gets a step of its own size): the default's magnitude, or the table's where the default
    /// is zero or absent.
    pub(super) fn typical(self) -> f64 {
        let default = self.get(&Laws::default()).abs();
        if default > 0.0 && default.is_finite() {
            default
        } else {
            self.row().typical_when_no_default
        }
    }

    /// The parameter's value in `laws` (NaN when `laws` has the other breakage law:
    /// `Calibration::new` rejects fitting it then).
    pub fn get(self, laws: &Laws) -> f64 {
        let mut copy = *laws;
        (self.row().slot)(&mut copy).map_or(f64::NAN, |v| *v)
    }

    pub(super) fn set(self, laws: &mut Laws, value: f64) {
        if let Some(slot) = (self.row().slot)(laws) {
            *slot = value;
        }
    }
}

/// The seed law's parameters in `laws` (the slots of a1..a4), `None` with the t10 law.
fn seed(laws: &mut Laws) -> Option<&mut SeedLaw> {
    match &mut laws.breakage {
        Breakage::Seed(s) => Some(s),
        Breakage::T10(_) => None,
    }
}

/// The t10 law's parameters in `laws` (the slots of A, b), `None` with the seed law.
fn t10(laws: &mut Laws) -> Option<&mut T10Law> {
    match &mut laws.breakage {
        Breakage::T10(t) => Some(t),
        Breakage::Seed(_) => None,
    }
}

/// The three laws of the size-reduction model: what calibration fits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Laws {
    pub selection: Selection,
    pub breakage: Breakage,
    pub pressure: PressureLaw,
}

impl Laws {
    /// The laws' own invariants (α1 < α2, K3 > 0, finite a's, non-negative pressure law).
    pub(super) fn validated(self) -> Result<Self, ValidationError> {
        self.selection.validated().map_err(|e| e.at("selection"))?;
        self.breakage.validated().map_err(|e| e.at("breakage"))?;
        let p = self.pressure;
        PressureLaw::new(p.k1, p.k2, p.k_sigma).map_err(|e| e.at("pressure"))?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `row` indexes the table by the enum's order: each parameter's row is its own (its name
    /// gives it back, and its slot is where `set` writes and `get` reads), in the laws with the
    /// seed breakage law and in those with the t10 law.
    #[test]
    fn every_parameter_has_its_own_row() {
        let t10_law = Laws { breakage: Breakage::t10(0.5, 1.0).unwrap(), ..Laws::default() };
        for mut laws in [Laws::default(), t10_law] {
            let has = |p: Parameter, laws: &Laws| !p.get(laws).is_nan();
            let held: Vec<Parameter> = Parameter::ALL.into_iter().filter(|&p| has(p, &laws)).collect();
            for (i, p) in Parameter::ALL.into_iter().enumerate() {
                assert_eq!(p as usize, i);
                assert_eq!(Parameter::from_name(p.name()), Some(p));
                p.set(&mut laws, 0.125 + i as f64);
            }
            // Every slot is distinct: the last values written are all still there.
            for &p in &held {
                assert_eq!(p.get(&laws), 0.125 + p as usize as f64, "{}", p.name());
            }
            // The other breakage law's parameters are absent; all the rest are held.
            let seed = matches!(laws.breakage, Breakage::Seed(_));
            let absent = if seed { 2 } else { 4 }; // t10.a, t10.b or a1..a4
            assert_eq!(held.len(), Parameter::ALL.len() - absent);
        }
    }
}
