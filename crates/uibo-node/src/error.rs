//! The node's errors.

use thiserror::Error;

/// Why the node could not start, or stopped.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum NodeError {
    /// A DDS entity could not be created.
    #[error("{context}: {message}")]
    Dds {
        /// What was being created.
        context: String,
        /// rustdds's error.
        message: String,
    },
    /// The configuration is invalid.
    #[error("{path}: {message}")]
    Config {
        /// The configuration file (or `<embedded>`).
        path: String,
        /// What is wrong, naming the key.
        message: String,
    },
    /// The planner thread could not be started.
    #[error("cannot start the planner thread: {0}")]
    Thread(String),
    /// Reading or writing the session failed.
    #[error(transparent)]
    Io(#[from] uibo_io::Error),
    /// The GP or the planner refused its input.
    #[error(transparent)]
    Core(#[from] uibo_core::Error),
    /// The field pipeline refused its settings.
    #[error(transparent)]
    Sim(#[from] uibo_sim::Error),
}

/// The node's result type.
pub type Result<T, E = NodeError> = std::result::Result<T, E>;
