//! The error type of `uibo-core`.

/// Everything that can go wrong in `uibo-core`. Each variant names the offending value and,
/// where there is one, its index.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Two things that must agree in size do not.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being checked (for example `"covariance rows"`).
        what: String,
        /// The size that was required.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what} is not finite (value {value}{})", index_suffix(*.index))]
    NotFinite {
        /// What the value is (for example `"observation"`).
        what: String,
        /// Position of the value, when it is one of many.
        index: Option<usize>,
        /// The value itself.
        value: f64,
    },
    /// A value that must be strictly positive is zero or negative.
    #[error("{what} must be > 0, got {value}{}", index_suffix(*.index))]
    NotPositive {
        /// What the value is (for example `"lengthscale"`).
        what: String,
        /// Position of the value, when it is one of many.
        index: Option<usize>,
        /// The value itself.
        value: f64,
    },
    /// A value lies outside the range it must lie in.
    #[error("{what} = {value} is outside [{lower}, {upper}]{}", index_suffix(*.index))]
    OutOfRange {
        /// What the value is.
        what: String,
        /// Position of the value, when it is one of many.
        index: Option<usize>,
        /// The value itself.
        value: f64,
        /// Smallest allowed value.
        lower: f64,
        /// Largest allowed value.
        upper: f64,
    },
    /// A covariance matrix is not symmetric.
    #[error(
        "covariance{} is not symmetric: entry ({row}, {col}) differs from its transpose by {difference:e}",
        index_suffix(*.index)
    )]
    NotSymmetric {
        /// Index of the input whose covariance it is, when there are many.
        index: Option<usize>,
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// Absolute difference between the entry and its transpose.
        difference: f64,
    },
    /// A covariance matrix has a negative eigenvalue beyond the tolerance.
    #[error(
        "covariance{} is not positive semi-definite: smallest eigenvalue {min_eigenvalue:e}",
        index_suffix(*.index)
    )]
    NotPositiveSemiDefinite {
        /// Index of the input whose covariance it is, when there are many.
        index: Option<usize>,
        /// The offending eigenvalue.
        min_eigenvalue: f64,
    },
    /// The Gram matrix could not be factorised even after adding the largest jitter allowed.
    #[error("Gram matrix is not positive definite even with jitter {jitter_tried:e} added")]
    NotPositiveDefinite {
        /// The largest jitter that was tried.
        jitter_tried: f64,
    },
    /// An operation needs data and none was given.
    #[error("{what} is empty")]
    Empty {
        /// What is empty.
        what: String,
    },
    /// A value is not one of the accepted names.
    #[error("unknown {what} {got:?}; expected one of {expected}")]
    UnknownName {
        /// The kind of name (for example `"method"`).
        what: String,
        /// The name given.
        got: String,
        /// The accepted names, comma separated.
        expected: String,
    },
    /// A numerical result is not finite although all inputs were valid.
    #[error("numerical failure in {what}")]
    Numerical {
        /// Where it happened.
        what: String,
    },
    /// An argument is invalid for a reason none of the other variants covers.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// What is invalid.
        what: String,
        /// Why.
        reason: String,
    },
}

fn index_suffix(index: Option<usize>) -> String {
    match index {
        Some(i) => format!(" at index {i}"),
        None => String::new(),
    }
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Checks that `value` is finite.
pub(crate) fn check_finite(what: &str, index: Option<usize>, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::NotFinite {
            what: what.to_owned(),
            index,
            value,
        })
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn check_positive(what: &str, index: Option<usize>, value: f64) -> Result<()> {
    check_finite(what, index, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(Error::NotPositive {
            what: what.to_owned(),
            index,
            value,
        })
    }
}

/// Checks that `value` is finite and `≥ 0`.
pub(crate) fn check_nonnegative(what: &str, value: f64) -> Result<()> {
    check_finite(what, None, value)?;
    if value < 0.0 {
        return Err(Error::OutOfRange {
            what: what.to_owned(),
            index: None,
            value,
            lower: 0.0,
            upper: f64::INFINITY,
        });
    }
    Ok(())
}

/// Checks that `got == expected`.
pub(crate) fn check_dim(what: &str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what: what.to_owned(),
            expected,
            got,
        })
    }
}
