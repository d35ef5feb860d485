//! The one validation error of the physics core: a field path and a reason.
//!
//! Constructors of model types return `Result<_, ValidationError>`; once a value exists its
//! invariants hold and are not re-checked (parse, don't validate).

/// An input that violates a model invariant. `field` is a path such as `design.mantle.mass`
/// or `trajectory.harmonic.cos[1][3]`, relative to the request root once the API has prefixed it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ValidationError {
    pub field: String,
    pub reason: String,
    /// Not a bad value: a loop that only returns validation errors was cancelled
    /// ([`crate::model::progress`]); the engine and the API map it to `Cancelled`.
    cancelled: bool,
}

impl ValidationError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into(), cancelled: false }
    }

    /// The error of a cancelled computation (see [`crate::model::progress::Cancelled`]).
    pub fn cancelled() -> Self {
        Self { field: String::new(), reason: "the computation was cancelled".to_string(), cancelled: true }
    }

    pub fn is_cancelled(&self) -> bool {
        self.cancelled
    }

    /// Prefix the field path with its parent: `mass` at `design.mantle` → `design.mantle.mass`.
    pub fn at(mut self, parent: &str) -> Self {
        self.field = join_path(parent, &self.field);
        self
    }
}

/// Join a parent path and a child path (`a` + `b` → `a.b`, `a` + `[2]` → `a[2]`).
pub fn join_path(parent: &str, child: &str) -> String {
    match (parent.is_empty(), child.is_empty()) {
        (true, _) => child.to_string(),
        (_, true) => parent.to_string(),
        _ if child.starts_with('[') => format!("{parent}{child}"),
        _ => format!("{parent}.{child}"),
    }
}

/// `Ok(x)` when `x` is finite, else a validation error naming `field`.
pub fn finite(field: &str, x: f64) -> Result<f64, ValidationError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(ValidationError::new(field, "must be a finite number"))
    }
}

/// `Ok(x)` when `x` is finite and strictly positive.
pub fn positive(field: &str, x: f64) -> Result<f64, ValidationError> {
    finite(field, x)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(ValidationError::new(field, format!("must be > 0, got {x}")))
    }
}

/// `Ok(x)` when `x` is finite and not negative.
pub fn non_negative(field: &str, x: f64) -> Result<f64, ValidationError> {
    finite(field, x)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        Err(ValidationError::new(field, format!("must be ≥ 0, got {x}")))
    }
}

/// Every component finite; the error names the first bad index.
pub fn finite_slice(field: &str, xs: &[f64]) -> Result<(), ValidationError> {
    match xs.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(ValidationError::new(format!("{field}[{i}]"), "must be a finite number")),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_join_with_dots_and_brackets() {
        let e = ValidationError::new("mass", "must be > 0").at("mantle").at("design");
        assert_eq!(e.field, "design.mantle.mass");
        assert_eq!(ValidationError::new("[2]", "x").at("design.base_joints").field, "design.base_joints[2]");
    }

    #[test]
    fn scalar_checks() {
        assert!(positive("m", 0.0).is_err());
        assert!(positive("m", f64::NAN).is_err());
        assert!(non_negative("m", 0.0).is_ok());
        assert_eq!(finite_slice("v", &[1.0, f64::INFINITY]).unwrap_err().field, "v[1]");
    }
}
