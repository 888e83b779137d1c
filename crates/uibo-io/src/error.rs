//! The error type of `uibo-io`: one enum whose variants say what an error concerns — a path, a
//! configuration key, a bag topic and message, a line of a results file — with the error
//! underneath kept as its [`source`](std::error::Error::source), never flattened into text.
//!
//! `Display` prints one layer (this error's own words); the causes follow through `source()`.
//! [`Error::chain`] joins them (`reading config a.toml: No such file or directory (os error 2)`),
//! as `anyhow`'s `{:#}` does for the `uibo` command. Callers choose what to do by matching the
//! variant: the Python package raises `OSError` (with the path as its `filename`) for
//! [`Error::Io`], `ConfigError` for [`Error::Config`], and so on.

use std::io;
use std::path::{Path, PathBuf};

/// Everything that can go wrong reading or writing uibo's files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be opened, read, written, synced, renamed or removed.
    #[error("{action} {}", path.display())]
    Io {
        /// What was being done, e.g. `cannot create`, `reading config`.
        action: String,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// A folder was given where a file was expected.
    #[error("{} is a directory, expected {expected}", path.display())]
    IsADirectory {
        /// The folder.
        path: PathBuf,
        /// What was expected, e.g. `a TOML file`.
        expected: &'static str,
    },
    /// A configuration does not parse, names an unknown key or holds a value of the wrong type
    /// or an unknown name (the message lists the accepted ones).
    #[error("{origin}: {message}")]
    Config {
        /// Where it came from: a file, `--set KEY=VALUE`, `embedded paper-sim.toml`.
        origin: String,
        /// The dotted key concerned, when known (e.g. `noise.localisation_std`).
        key: Option<String>,
        /// What is wrong (for a parse error, the TOML reader's report with line and column).
        message: String,
    },
    /// A configuration parsed but is not a runnable experiment (a value out of range); the
    /// source names the dotted key.
    #[error("{context}")]
    InvalidConfig {
        /// Where, e.g. `invalid configuration`.
        context: String,
        /// The check that failed.
        #[source]
        source: uibo_sim::Error,
    },
    /// The simulation failed; `context` names the run (e.g. `uibo-ducb trial 3`).
    #[error("{context}")]
    Sim {
        /// The run or step.
        context: String,
        /// What failed.
        #[source]
        source: uibo_sim::Error,
    },
    /// A model of the field pipeline could not be built, fitted or evaluated.
    #[error("{context}")]
    Core {
        /// The step, e.g. `fitting the uncertain GP`.
        context: String,
        /// What failed.
        #[source]
        source: uibo_core::Error,
    },
    /// A file's contents are not what uibo writes: a results CSV, a part, a shard record, a
    /// validation CSV or the structure of an MCAP file.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(" line {l}")).unwrap_or_default())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// The line (1-based, the header is line 1), when the problem is on one.
        line: Option<u64>,
        /// What is wrong.
        message: String,
    },
    /// A file is not a complete, valid MCAP file (truncated, bad magic, a length field that
    /// overruns its record, a chunk CRC mismatch, a message on an undeclared channel).
    #[error("{} is not a valid MCAP file: {message}", path.display())]
    InvalidMcap {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A message of a bag could not be decoded.
    #[error("{}: topic {topic} sequence {sequence} {message}", path.display())]
    Message {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's sequence number in the bag (its MCAP `sequence`).
        sequence: u32,
        /// What is wrong.
        message: String,
    },
    /// The MCAP library failed to write or read a record; `context` names the file or stream.
    #[error("{context}")]
    Mcap {
        /// What was being done and to which file.
        context: String,
        /// The MCAP library's error (an [`mcap::McapError::Io`] when the file system failed).
        #[source]
        source: mcap::McapError,
    },
    /// The Foxglove SDK failed to write an MCAP file or to serve a live view; `context` names
    /// the file or the address.
    #[error("{context}")]
    Foxglove {
        /// What was being done and to which file or address.
        context: String,
        /// The SDK's error (a [`foxglove::FoxgloveError::IoError`] when the file system failed,
        /// [`foxglove::FoxgloveError::Bind`] when the address is taken).
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// An argument or option is out of range or inconsistent with another (e.g. `--jobs 0`,
    /// two shards of different runs); `option` names it when there is one.
    #[error("{message}")]
    Invalid {
        /// The option concerned, e.g. `--jobs`.
        option: Option<&'static str>,
        /// What is wrong.
        message: String,
    },
    /// An error of the layer below, with what was being done when it happened.
    #[error("{context}")]
    Context {
        /// What was being done.
        context: String,
        /// The error.
        #[source]
        source: Box<Error>,
    },
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Io`].
    pub fn io(action: impl Into<String>, path: &Path, source: io::Error) -> Self {
        Error::Io {
            action: action.into(),
            path: path.to_path_buf(),
            source,
        }
    }

    /// An [`Error::Invalid`] without an option.
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid {
            option: None,
            message: message.into(),
        }
    }

    /// An [`Error::Invalid`] about `option`.
    pub fn option(option: &'static str, message: impl Into<String>) -> Self {
        Error::Invalid {
            option: Some(option),
            message: message.into(),
        }
    }

    /// An [`Error::Malformed`].
    pub fn malformed(path: &Path, line: Option<u64>, message: impl Into<String>) -> Self {
        Error::Malformed {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// Wraps `self` with what was being done ([`Error::Context`]).
    pub fn context(self, context: impl Into<String>) -> Self {
        Error::Context {
            context: context.into(),
            source: Box::new(self),
        }
    }

    /// The innermost error of this crate's type, looking through [`Error::Context`].
    pub fn root(&self) -> &Error {
        match self {
            Error::Context { source, .. } => source.root(),
            other => other,
        }
    }

    /// The operating-system error underneath, if the file system failed: the source of an
    /// [`Error::Io`], or the I/O error inside an [`Error::Mcap`] or an [`Error::Foxglove`].
    pub fn io_error(&self) -> Option<&io::Error> {
        match self.root() {
            Error::Io { source, .. } => Some(source),
            Error::Mcap {
                source: mcap::McapError::Io(e),
                ..
            } => Some(e),
            Error::Foxglove { source, .. } => match source {
                foxglove::FoxgloveError::IoError(e) | foxglove::FoxgloveError::Bind(e) => Some(e),
                foxglove::FoxgloveError::McapError(mcap::McapError::Io(e)) => Some(e),
                _ => None,
            },
            _ => None,
        }
    }

    /// The file or folder the error concerns, if any.
    pub fn path(&self) -> Option<&Path> {
        match self.root() {
            Error::Io { path, .. }
            | Error::IsADirectory { path, .. }
            | Error::Malformed { path, .. }
            | Error::InvalidMcap { path, .. }
            | Error::Message { path, .. } => Some(path),
            _ => None,
        }
    }

    /// This error and its causes, joined by `": "`.
    pub fn chain(&self) -> String {
        let mut text = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            text.push_str(": ");
            text.push_str(&c.to_string());
            cause = c.source();
        }
        text
    }
}

/// Adds [`Error`] context to results of the layers below.
pub trait Context<T> {
    /// On error, what was being done and to which file ([`Error::Io`] for I/O errors).
    fn io_context(self, action: &str, path: &Path) -> Result<T>;
}

impl<T> Context<T> for std::result::Result<T, io::Error> {
    fn io_context(self, action: &str, path: &Path) -> Result<T> {
        self.map_err(|e| Error::io(action, path, e))
    }
}

/// Adds what was being done to an error of this crate ([`Error::Context`]), of `uibo-sim`
/// ([`Error::Sim`]) or of `uibo-core` ([`Error::Core`]), like `anyhow`'s `context`.
pub trait ResultExt<T> {
    /// On error, wraps it with `context`.
    fn context(self, context: impl Into<String>) -> Result<T>;

    /// On error, wraps it with `context()`.
    fn with_context<S: Into<String>>(self, context: impl FnOnce() -> S) -> Result<T>;
}

macro_rules! result_ext {
    ($source:ty, $wrap:expr) => {
        impl<T> ResultExt<T> for std::result::Result<T, $source> {
            fn context(self, context: impl Into<String>) -> Result<T> {
                self.map_err(|e| $wrap(context.into(), e))
            }

            fn with_context<S: Into<String>>(self, context: impl FnOnce() -> S) -> Result<T> {
                self.map_err(|e| $wrap(context().into(), e))
            }
        }
    };
}

result_ext!(Error, |context, e: Error| e.context(context));
result_ext!(uibo_sim::Error, |context, source| Error::Sim {
    context,
    source
});
result_ext!(uibo_core::Error, |context, source| Error::Core {
    context,
    source
});

/// A CSV reader's or writer's error on `path`: [`Error::Io`] (with `action`) when the file
/// system failed, else [`Error::Malformed`] with the line.
pub fn csv_error(action: &str, path: &Path, error: csv::Error) -> Error {
    let line = error.position().map(|p| p.line());
    let message = error.to_string();
    match error.into_kind() {
        csv::ErrorKind::Io(e) => Error::io(action, path, e),
        _ => Error::malformed(path, line, message),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_chain_prints_every_layer_once_and_the_io_error_is_found_through_context() {
        let e = Error::io(
            "reading config",
            Path::new("a.toml"),
            io::Error::new(io::ErrorKind::NotFound, "gone"),
        )
        .context("loading the experiment");
        assert_eq!(e.to_string(), "loading the experiment");
        assert_eq!(
            e.chain(),
            "loading the experiment: reading config a.toml: gone"
        );
        assert_eq!(e.io_error().unwrap().kind(), io::ErrorKind::NotFound);
        assert_eq!(e.path(), Some(Path::new("a.toml")));
        let m = Error::malformed(Path::new("s.csv"), Some(3), "no method");
        assert_eq!(m.to_string(), "s.csv line 3: no method");
        assert!(m.io_error().is_none());
    }
}
