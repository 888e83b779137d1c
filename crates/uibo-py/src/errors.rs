//! The Python exception hierarchy and the one place Rust errors become Python exceptions.
//!
//! ```text
//! UiboError(Exception)
//! ├── InvalidInputError(UiboError, ValueError)   bad values passed by the user
//! │   ├── ShapeError                              wrong shapes, sizes or dimensions
//! │   └── ConfigError                             invalid experiment configurations
//! ├── NumericalError(UiboError, ValueError)      a factorisation or result failed (like
//! │                                               numpy's LinAlgError, a ValueError)
//! └── NotFittedError(UiboError, ValueError, AttributeError)
//! ```
//!
//! The classes are created once per interpreter with `type(name, bases, namespace)`, because
//! each derives from both `UiboError` and a builtin exception, which `create_exception!` cannot
//! express.

use pyo3::exceptions::PyOverflowError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created on first use.
pub(crate) struct Exceptions {
    /// `UiboError`.
    pub base: Py<PyType>,
    /// `InvalidInputError`.
    pub invalid_input: Py<PyType>,
    /// `ShapeError`.
    pub shape: Py<PyType>,
    /// `ConfigError`.
    pub config: Py<PyType>,
    /// `NumericalError`.
    pub numerical: Py<PyType>,
    /// `NotFittedError`.
    pub not_fitted: Py<PyType>,
}

static EXCEPTIONS: PyOnceLock<Exceptions> = PyOnceLock::new();

// The docstrings of the exception classes (numpydoc, as the rest of the package; the stubs in
// python/uibo/_uibo.pyi repeat them).

const UIBO_ERROR_DOC: &str = "Base class of every error raised by uibo.

Catch it to handle any failure of uibo's own. Each subclass also derives from the builtin
exception a caller would expect (:class:`ValueError`, and :class:`AttributeError` for
:class:`NotFittedError`). A failing file-system operation raises the :class:`OSError` subclass
of its errno (``FileNotFoundError``, ``PermissionError``, ...) with the path as ``filename``.

See Also
--------
InvalidInputError : A value passed to uibo is invalid.
NumericalError : A numerical step failed.
NotFittedError : A model was used before it had data.

Examples
--------
>>> import uibo
>>> try:
...     uibo.GaussianProcess(lengthscale=-1.0)
... except uibo.UiboError as err:
...     print(type(err).__name__)
InvalidInputError
";

const INVALID_INPUT_DOC: &str = "A value passed to uibo is invalid.

Not finite, negative, out of range, not positive semi-definite, an unknown name... The message
names the argument (and the index) at fault. It is also a :class:`ValueError`.

See Also
--------
ShapeError : An array has the wrong shape.
ConfigError : An experiment configuration is invalid.

Examples
--------
>>> import uibo
>>> try:
...     uibo.GaussianProcess(lengthscale=0.1, diagonal=\"diag\")
... except ValueError as err:
...     print(err)
unknown diagonal convention \"diag\"; expected one of same-input, embedding
";

const SHAPE_DOC: &str = "An array has the wrong shape, size or dimension.

A subclass of :class:`InvalidInputError` (so also a :class:`ValueError`).

See Also
--------
InvalidInputError : The parent class.

Examples
--------
>>> import uibo
>>> try:
...     uibo.GaussianProcess(lengthscale=0.1).fit([[0.1, 0.2], [0.3, 0.4]], [1.0])
... except uibo.ShapeError as err:
...     print(err)
dimension mismatch in number of targets: expected 2, got 1
";

const CONFIG_DOC: &str = "An experiment configuration is invalid.

An unknown key, a value of the wrong type or out of range, an unknown method; the message names
the dotted key. A subclass of :class:`InvalidInputError` (so also a :class:`ValueError`).

See Also
--------
run_experiment : Reads configurations.
InvalidInputError : The parent class.

Examples
--------
>>> import uibo
>>> try:
...     uibo.run_experiment({\"trails\": 3})
... except uibo.ConfigError as err:
...     print(type(err).__name__)
ConfigError
";

const NUMERICAL_DOC: &str = "A numerical step failed although the inputs were valid.

For example a Gram matrix that stays indefinite with the largest jitter. Like numpy's
``LinAlgError`` it is a :class:`ValueError`.

See Also
--------
UiboError : The base class.

Examples
--------
>>> import uibo
>>> issubclass(uibo.NumericalError, ValueError)
True
";

const NOT_FITTED_DOC: &str = "The model has no data yet: call fit (or observe) first.

Raised by :meth:`GaussianProcess.predict` and the other methods that need data, and by
:meth:`Planner.posterior` before any observation. Like scikit-learn's ``NotFittedError`` it is
a :class:`ValueError` and an :class:`AttributeError`.

See Also
--------
GaussianProcess.fit : Gives a model its data.

Examples
--------
>>> import uibo
>>> try:
...     uibo.GaussianProcess(lengthscale=0.1).predict([[0.5, 0.5]])
... except uibo.NotFittedError as err:
...     print(err)
this GaussianProcess has no data yet: call fit first
";

fn make_type(
    py: Python<'_>,
    name: &str,
    bases: Vec<Bound<'_, PyAny>>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let namespace = PyDict::new(py);
    namespace.set_item("__module__", "uibo")?;
    namespace.set_item("__doc__", doc)?;
    let bases = PyTuple::new(py, bases)?;
    let ty = py
        .get_type::<PyType>()
        .call1((name, bases, namespace))?
        .cast_into::<PyType>()?;
    Ok(ty.unbind())
}

/// The exception classes of this interpreter.
pub(crate) fn exceptions(py: Python<'_>) -> PyResult<&Exceptions> {
    EXCEPTIONS.get_or_try_init(py, || {
        let builtin =
            |name: &str| -> PyResult<Bound<'_, PyAny>> { py.import("builtins")?.getattr(name) };
        let base = make_type(py, "UiboError", vec![builtin("Exception")?], UIBO_ERROR_DOC)?;
        let invalid_input = make_type(
            py,
            "InvalidInputError",
            vec![base.bind(py).clone().into_any(), builtin("ValueError")?],
            INVALID_INPUT_DOC,
        )?;
        let shape = make_type(
            py,
            "ShapeError",
            vec![invalid_input.bind(py).clone().into_any()],
            SHAPE_DOC,
        )?;
        let config = make_type(
            py,
            "ConfigError",
            vec![invalid_input.bind(py).clone().into_any()],
            CONFIG_DOC,
        )?;
        let numerical = make_type(
            py,
            "NumericalError",
            vec![base.bind(py).clone().into_any(), builtin("ValueError")?],
            NUMERICAL_DOC,
        )?;
        let not_fitted = make_type(
            py,
            "NotFittedError",
            vec![
                base.bind(py).clone().into_any(),
                builtin("ValueError")?,
                builtin("AttributeError")?,
            ],
            NOT_FITTED_DOC,
        )?;
        Ok(Exceptions {
            base,
            invalid_input,
            shape,
            config,
            numerical,
            not_fitted,
        })
    })
}

/// Every error the binding raises, before it becomes a Python exception.
#[derive(Debug)]
pub(crate) enum Error {
    /// From `uibo-core`.
    Core(uibo_core::Error),
    /// From `uibo-sim`.
    Sim(uibo_sim::Error),
    /// A wrong shape noticed while converting an argument.
    Shape(String),
    /// A bad value noticed while converting an argument.
    Value(String),
    /// An invalid experiment configuration (parse errors included).
    Config(String),
    /// The model has no data yet.
    NotFitted(String),
    /// A Python exception raised while converting (passed through unchanged).
    Python(PyErr),
    /// From `uibo-io` (configuration files, results folders, MCAP): an `OSError` subclass with
    /// the path as `filename` when the file system failed, else the class its variant maps to.
    Io(uibo_io::Error),
}

/// `Result` with [`Error`].
pub(crate) type Result<T, E = Error> = std::result::Result<T, E>;

impl From<uibo_core::Error> for Error {
    fn from(e: uibo_core::Error) -> Self {
        Error::Core(e)
    }
}

impl From<uibo_sim::Error> for Error {
    fn from(e: uibo_sim::Error) -> Self {
        Error::Sim(e)
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error::Python(e)
    }
}

/// Which class a core error becomes.
enum Kind {
    Base,
    InvalidInput,
    Shape,
    Config,
    Numerical,
    NotFitted,
}

fn core_kind(e: &uibo_core::Error) -> Kind {
    use uibo_core::Error as E;
    match e {
        E::DimensionMismatch { .. } | E::Empty { .. } => Kind::Shape,
        E::NotFinite { .. }
        | E::NotPositive { .. }
        | E::OutOfRange { .. }
        | E::NotSymmetric { .. }
        | E::NotPositiveSemiDefinite { .. }
        | E::UnknownName { .. }
        | E::Invalid { .. } => Kind::InvalidInput,
        E::NotPositiveDefinite { .. } | E::Numerical { .. } => Kind::Numerical,
        // `uibo_core::Error` is non-exhaustive: a variant added later is still a UiboError.
        _ => Kind::Base,
    }
}

fn sim_kind(e: &uibo_sim::Error) -> Kind {
    use uibo_sim::Error as E;
    match e {
        E::InvalidConfig { .. } | E::UnknownMethod(_) | E::InvalidGrid(_) => Kind::Config,
        E::Core(core) => core_kind(core),
        E::Observer(_) => Kind::Base,
        _ => Kind::Base,
    }
}

impl From<uibo_io::Error> for Error {
    fn from(e: uibo_io::Error) -> Self {
        Error::Io(e)
    }
}

/// The class of a `uibo-io` error, chosen by its variant; `None` for an `OSError`.
fn io_kind(e: &uibo_io::Error) -> Option<Kind> {
    use uibo_io::Error as E;
    if e.io_error().is_some() || matches!(e.root(), E::IsADirectory { .. }) {
        return None;
    }
    Some(match e.root() {
        E::Config { .. } => Kind::Config,
        E::InvalidConfig { source, .. } => match sim_kind(source) {
            Kind::Base => Kind::Config,
            kind => kind,
        },
        E::Sim { source, .. } => sim_kind(source),
        E::Core { source, .. } => core_kind(source),
        E::Malformed { .. } | E::InvalidMcap { .. } | E::Message { .. } | E::Invalid { .. } => {
            Kind::InvalidInput
        }
        // `uibo_io::Error` is non-exhaustive: a variant added later is still a UiboError.
        _ => Kind::Base,
    })
}

/// The `OSError` of a failed file-system operation: `OSError(errno, message, filename)`, which
/// Python turns into the subclass of the errno (`FileNotFoundError`, `PermissionError`, …).
fn os_error(e: &uibo_io::Error) -> PyErr {
    let message = e.chain();
    let filename = e.path().map(|p| p.to_string_lossy().into_owned());
    if let uibo_io::Error::IsADirectory { .. } = e.root() {
        // EISDIR (21 on Linux, macOS and the BSDs)
        return pyo3::exceptions::PyIsADirectoryError::new_err((21, message, filename));
    }
    match e.io_error().and_then(|io| io.raw_os_error()) {
        Some(errno) => pyo3::exceptions::PyOSError::new_err((errno, message, filename)),
        None => pyo3::exceptions::PyOSError::new_err(message),
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        let (kind, message) = match e {
            Error::Python(err) => return err,
            Error::Core(err) => (core_kind(&err), err.to_string()),
            Error::Sim(err) => (sim_kind(&err), err.to_string()),
            Error::Shape(m) => (Kind::Shape, m),
            Error::Value(m) => (Kind::InvalidInput, m),
            Error::Config(m) => (Kind::Config, m),
            Error::NotFitted(m) => (Kind::NotFitted, m),
            Error::Io(err) => match io_kind(&err) {
                Some(kind) => (kind, err.chain()),
                None => return os_error(&err),
            },
        };
        Python::attach(|py| match exceptions(py) {
            Ok(x) => {
                let ty = match kind {
                    Kind::Base => &x.base,
                    Kind::InvalidInput => &x.invalid_input,
                    Kind::Shape => &x.shape,
                    Kind::Config => &x.config,
                    Kind::Numerical => &x.numerical,
                    Kind::NotFitted => &x.not_fitted,
                };
                PyErr::from_type(ty.bind(py).clone(), message)
            }
            Err(err) => err,
        })
    }
}

/// Extracts a non-negative integer, turning a negative or too large value into an
/// `InvalidInputError` (pyo3 alone would raise `OverflowError`).
pub(crate) fn extract_count(obj: &Bound<'_, PyAny>, what: &str) -> Result<u64> {
    match obj.extract::<u64>() {
        Ok(v) => Ok(v),
        Err(err) if err.is_instance_of::<PyOverflowError>(obj.py()) => Err(Error::Value(format!(
            "{what} must be a non-negative integer below 2**64, got {}",
            obj.repr().map(|r| r.to_string()).unwrap_or_default()
        ))),
        Err(err) => Err(Error::Python(err)),
    }
}

/// As [`extract_count`], as a `usize`.
pub(crate) fn extract_usize(obj: &Bound<'_, PyAny>, what: &str) -> Result<usize> {
    let v = extract_count(obj, what)?;
    usize::try_from(v).map_err(|_| Error::Value(format!("{what} = {v} is too large")))
}
