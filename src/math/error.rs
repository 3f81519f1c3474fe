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
