//! The error type of `uibo-sim`.

/// Everything that can go wrong when configuring or running a simulation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration value is invalid; `key` is its dotted path (e.g. `noise.execution_std`).
    #[error("invalid config value {key} = {value}: {reason}")]
    InvalidConfig {
        /// Dotted path of the key.
        key: String,
        /// The value given, as text.
        value: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A method name is not known.
    #[error("unknown method {0:?}; expected <bo|ubo|uibo>-<ducb|es|ucb|ei>")]
    UnknownMethod(String),
    /// A name (of a terrain kind, localisation kind, observation mode, …) is not known.
    #[error("unknown {what} {name:?}; expected one of {}", expected.join(", "))]
    UnknownName {
        /// What was named, e.g. `ObservationMode`.
        what: &'static str,
        /// The name given.
        name: String,
        /// Every accepted name.
        expected: &'static [&'static str],
    },
    /// A gridded terrain is malformed.
    #[error("invalid terrain grid: {0}")]
    InvalidGrid(String),
    /// An iteration observer stopped the trial.
    #[error("iteration observer failed: {0}")]
    Observer(String),
    /// The core library reported an error.
    #[error(transparent)]
    Core(#[from] uibo_core::Error),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

pub(crate) fn invalid(key: &str, value: impl std::fmt::Display, reason: &str) -> Error {
    Error::InvalidConfig {
        key: key.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}
