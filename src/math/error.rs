//! Errors of the cluster-space math, each carrying the offending value.

use thiserror::Error;

/// What went wrong in a cluster-space computation; every variant names the value at fault.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MathError {
    /// An input was NaN or infinite.
    #[error("{quantity} is {value}, but must be a finite number")]
    NonFinite {
        /// Which input, for example `cluster-space pose field d`.
        quantity: &'static str,
        /// The value found.
        value: f64,
    },
    /// The forward Jacobian is singular: the robots (nearly) coincide.
    #[error(
        "forward Jacobian is singular at half-separation d = {d_m} m: theta_c is undefined when the \
         robots coincide (|d| must exceed {min_m} m)"
    )]
    SingularSeparation {
        /// The half-separation found, m.
        d_m: f64,
        /// The smallest half-separation accepted, m.
        min_m: f64,
    },
    /// A cluster is at (or near) a singular configuration of its kind.
    #[error("{kind} cluster is singular: {why}")]
    SingularCluster {
        /// The cluster kind (`pair`, `triangle`, `rigid`).
        kind: &'static str,
        /// Which configuration, with the values found.
        why: String,
    },
    /// A state has the wrong number of robots or variables for its cluster kind.
    #[error("{quantity} of a {kind} cluster has {found} entries, but must have {expected}")]
    WrongSize {
        /// What was given.
        quantity: &'static str,
        /// The cluster kind.
        kind: &'static str,
        /// How many were given.
        found: usize,
        /// How many the kind has.
        expected: usize,
    },
    /// A chassis' wheels and the values given for them differ in number.
    #[error("{quantity} has {found} entries, but the chassis has {expected} wheels")]
    WrongWheelCount {
        /// What was given.
        quantity: &'static str,
        /// How many were given.
        found: usize,
        /// How many wheels the chassis has.
        expected: usize,
    },
    /// The avoidance exponent r of eq. (3) is below one.
    #[error("avoidance exponent r = {r} must be >= 1 (paper eq. 3: closer obstacles repel more)")]
    ExponentBelowOne {
        /// The exponent found.
        r: f64,
    },
    /// A parameter that must be positive (or non-negative) is not.
    #[error("{quantity} is {value}, but must be {allowed}")]
    OutOfRange {
        /// Which parameter.
        quantity: &'static str,
        /// The value found.
        value: f64,
        /// What is allowed, for example `> 0`.
        allowed: &'static str,
    },
}

/// Result of a cluster-space computation.
pub type MathResult<T> = Result<T, MathError>;

/// Returns `value` if it is finite, otherwise a [`MathError::NonFinite`] naming `quantity`.
pub(crate) fn finite(quantity: &'static str, value: f64) -> MathResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(MathError::NonFinite { quantity, value })
    }
}

/// Checks `value` is finite and `> 0` (or `>= 0` when `allow_zero`).
pub(crate) fn positive(quantity: &'static str, value: f64, allow_zero: bool) -> MathResult<f64> {
    finite(quantity, value)?;
    if value > 0.0 || (allow_zero && value == 0.0) {
        Ok(value)
    } else {
        Err(MathError::OutOfRange {
            quantity,
            value,
            allowed: if allow_zero { ">= 0" } else { "> 0" },
        })
    }
}

/// Checks that `value` is a probability, in [0, 1].
pub(crate) fn probability(quantity: &'static str, value: f64) -> MathResult<f64> {
    if (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(MathError::OutOfRange {
            quantity,
            value,
            allowed: "a probability in [0, 1]",
        })
    }
}

/// One parameter of a parameter set out of range: where it is in the set (its field path,
/// outermost first, as a scene file names it: `["angular", "gain"]`), what is wrong, and
/// how to fix it. A set's `check` returns every one; its `validate` the first.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// The field's path inside the parameter set, outermost first.
    pub field: Vec<&'static str>,
    /// What is wrong, naming the quantity and the value.
    pub error: MathError,
    /// How to fix it.
    pub fix: String,
}

/// The problems of a parameter set, collected field by field ([`ParamError`]).
#[derive(Debug, Default)]
pub(crate) struct ParamCheck(pub(crate) Vec<ParamError>);

impl ParamCheck {
    /// Records `error` at `field`, with `fix`.
    pub(crate) fn fail(&mut self, field: &'static str, error: MathError, fix: impl Into<String>) {
        self.0.push(ParamError {
            field: vec![field],
            error,
            fix: fix.into(),
        });
    }

    /// Fails at `field` unless `value` is finite and `> 0` (or `>= 0` when `allow_zero`).
    pub(crate) fn positive(
        &mut self,
        field: &'static str,
        quantity: &'static str,
        value: f64,
        allow_zero: bool,
    ) {
        if let Err(error) = positive(quantity, value, allow_zero) {
            let allowed = if allow_zero { ">= 0" } else { "> 0" };
            self.fail(field, error, format!("use a number {allowed}"));
        }
    }

    /// Fails at `field` unless `value` is in [0, 1], with `fix`.
    pub(crate) fn probability(
        &mut self,
        field: &'static str,
        quantity: &'static str,
        value: f64,
        fix: &str,
    ) {
        if let Err(error) = probability(quantity, value) {
            self.fail(field, error, fix);
        }
    }

    /// Adds the problems of a nested set held at `field`.
    pub(crate) fn nested(&mut self, field: &'static str, inner: Vec<ParamError>) {
        self.0.extend(inner.into_iter().map(|mut e| {
            e.field.insert(0, field);
            e
        }));
    }

    /// Every problem found.
    pub(crate) fn done(self) -> Vec<ParamError> {
        self.0
    }
}

/// The first of `errors`, as a [`MathResult`].
pub(crate) fn first_error(errors: Vec<ParamError>) -> MathResult<()> {
    errors.into_iter().next().map_or(Ok(()), |e| Err(e.error))
}
