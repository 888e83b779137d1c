//! The field pipeline from Python (`uibo.field`, python/uibo/field.py): `uibo replay` on a
//! ROS 2 bag ([`uibo_io::replay`]) returning its tables and models instead of (or as well as)
//! writing them, the streaming [`uibo_sim::vibration::VibrationEstimator`], and `uibo
//! simulate-bag` ([`uibo_io::simulate_bag`]).

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uibo_io::replay::{FieldGp, FieldObservation, PoseType, ReplayOptions};

use crate::sparse::SparseGaussianProcess;
use uibo_io::simulate_bag::SimulateBagOptions;
use uibo_sim::vibration::{VibrationEstimator as Estimator, VibrationSettings};

use crate::convert::{self, to_array1};
use crate::errors::{Error, Result, extract_usize};
use crate::gp::GaussianProcess;

/// A usize keyword with a default (negative or huge values are `InvalidInputError`s).
fn count(obj: Option<&Bound<'_, PyAny>>, what: &str, default: usize) -> Result<usize> {
    match obj.filter(|o| !o.is_none()) {
        Some(o) => extract_usize(o, what),
        None => Ok(default),
    }
}

fn column<'py>(
    py: Python<'py>,
    rows: &[FieldObservation],
    pick: fn(&FieldObservation) -> f64,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, rows.iter().map(pick).collect())
}

/// `uibo replay` without the command line: see `uibo.field.replay` for the arguments. Returns a
/// dict: `observations`, `map` (dicts of numpy columns, `observations.csv`'s and `map.csv`'s),
/// `validation` (`model`, `rmse`, `wrmse`, or `None`), `models` (`uncertain`, `standard`:
/// fitted `GaussianProcess`es with their learning reports) and `stats`.
#[pyfunction]
#[pyo3(signature = (
    bag, imu_topic, pose_topic, *, pose_type="odometry", validation=None, out=None,
    skip_bad=false, window=None, rate_hz=2.0, min_speed=0.4, max_speed=0.7, gravity=9.80665,
    grid=None, learn_max=None, sparse_above=None, restarts=None, progress=None
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn _replay<'py>(
    py: Python<'py>,
    bag: PathBuf,
    imu_topic: String,
    pose_topic: String,
    pose_type: &str,
    validation: Option<PathBuf>,
    out: Option<PathBuf>,
    skip_bad: bool,
    window: Option<&Bound<'py, PyAny>>,
    rate_hz: f64,
    min_speed: f64,
    max_speed: f64,
    gravity: f64,
    grid: Option<&Bound<'py, PyAny>>,
    learn_max: Option<&Bound<'py, PyAny>>,
    sparse_above: Option<&Bound<'py, PyAny>>,
    restarts: Option<&Bound<'py, PyAny>>,
    progress: Option<Py<PyAny>>,
) -> Result<Bound<'py, PyDict>> {
    let defaults = ReplayOptions::default();
    let options = ReplayOptions {
        bag,
        imu_topic,
        pose_topic,
        pose_type: pose_type.parse::<PoseType>().map_err(Error::Value)?,
        validation,
        out: out.clone().unwrap_or_default(),
        skip_bad,
        window: count(window, "window", defaults.window)?,
        rate_hz,
        min_speed,
        max_speed,
        gravity,
        grid: count(grid, "grid", defaults.grid)?,
        learn_max: count(learn_max, "learn_max", defaults.learn_max)?,
        sparse_above: count(sparse_above, "sparse_above", defaults.sparse_above)?,
        restarts: count(restarts, "restarts", defaults.restarts)?,
    };
    // Progress lines go to the callback with the GIL taken back for each; the first exception
    // it raises is re-raised once the replay returns.
    let callback_error: Mutex<Option<PyErr>> = Mutex::new(None);
    let report = py.detach(|| {
        let mut log = |line: &str| {
            if let Some(cb) = &progress {
                Python::attach(|py| {
                    if let Err(e) = cb.call1(py, (line,))
                        && let Ok(mut slot) = callback_error.lock()
                    {
                        slot.get_or_insert(e);
                    }
                });
            }
        };
        let report = uibo_io::replay::analyse(&options, &mut log)?;
        if let Some(dir) = &out {
            uibo_io::replay::write_outputs(&report, dir)?;
        }
        Ok::<_, uibo_io::Error>(report)
    })?;
    if let Some(e) = callback_error.into_inner().ok().flatten() {
        return Err(Error::Python(e));
    }

    let result = PyDict::new(py);
    let rows = &report.data.observations;
    let obs = PyDict::new(py);
    obs.set_item("t", column(py, rows, |o| o.t))?;
    obs.set_item("x", column(py, rows, |o| o.pose.x))?;
    obs.set_item("y", column(py, rows, |o| o.pose.y))?;
    obs.set_item("cov_xx", column(py, rows, |o| o.pose.cov[0]))?;
    obs.set_item("cov_xy", column(py, rows, |o| o.pose.cov[1]))?;
    obs.set_item("cov_yy", column(py, rows, |o| o.pose.cov[2]))?;
    obs.set_item("vibration", column(py, rows, |o| o.vibration))?;
    result.set_item("observations", obs)?;

    let map = PyDict::new(py);
    let points = report.map.points();
    map.set_item("x", to_array1(py, points.column(0).as_slice()))?;
    map.set_item("y", to_array1(py, points.column(1).as_slice()))?;
    for (name, values) in &report.map.columns {
        map.set_item(name, to_array1(py, values))?;
    }
    result.set_item("map", map)?;

    match &report.validation {
        Some(rows) => {
            let v = PyDict::new(py);
            let names: Vec<String> = rows.iter().map(|r| r.model.clone()).collect();
            v.set_item("model", names)?;
            v.set_item(
                "rmse",
                PyArray1::from_vec(py, rows.iter().map(|r| r.rmse).collect()),
            )?;
            v.set_item(
                "wrmse",
                PyArray1::from_vec(py, rows.iter().map(|r| r.wrmse).collect()),
            )?;
            result.set_item("validation", v)?;
        }
        None => result.set_item("validation", py.None())?,
    }

    let models = PyDict::new(py);
    for m in &report.models {
        match &m.fitted {
            FieldGp::Exact(f) => {
                let gp = GaussianProcess::from_fitted((**f).clone(), Some(m.report.clone()));
                models.set_item(m.name, Bound::new(py, gp)?)?;
            }
            FieldGp::Sparse(s) => {
                let gp = SparseGaussianProcess::from_model((**s).clone(), Some(m.report.clone()))?;
                models.set_item(m.name, Bound::new(py, gp)?)?;
            }
        }
    }
    result.set_item("models", models)?;

    let stats = PyDict::new(py);
    stats.set_item("imu_messages", report.data.imu_messages)?;
    stats.set_item("poses", report.data.track.samples().len())?;
    stats.set_item("skipped", report.data.skipped)?;
    stats.set_item("unpaired", report.data.unpaired)?;
    stats.set_item("read_seconds", report.read_seconds)?;
    stats.set_item("fit_seconds", report.fit_seconds)?;
    result.set_item("stats", stats)?;
    Ok(result)
}

/// The times and values of the estimates `push_many` posted.
type Posted<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// The streaming vibration estimator of the field pipeline, for use on a robot.
///
/// It turns an IMU stream into vibration estimates: the RMS of ``accel_z - gravity`` over the
/// last ``window`` samples, posted at most every ``1 / rate_hz`` seconds while the speed is in
/// ``[min_speed, max_speed]``. This is the estimator :func:`uibo.field.replay` runs on a bag;
/// its memory is bounded by the window.
///
/// Parameters
/// ----------
/// window : int, default=100
///     IMU samples in the sliding window.
/// rate_hz : float, default=2.0
///     Highest posting rate (Hz).
/// min_speed, max_speed : float, default=0.4, 0.7
///     The speed band (m/s, bounds included) in which estimates are posted.
/// gravity : float, default=9.80665
///     Subtracted from the vertical acceleration (m/s²).
///
/// Attributes
/// ----------
/// window : int
///     IMU samples in the window.
/// rate_hz : float
///     Posting rate (Hz).
/// min_speed, max_speed : float
///     The speed band (m/s).
/// gravity : float
///     The gravity subtracted (m/s²).
///
/// Raises
/// ------
/// ConfigError
///     ``window`` is 0, ``rate_hz`` is not positive, ``min_speed > max_speed`` or a value is not
///     finite.
///
/// See Also
/// --------
/// uibo.field.replay : The field pipeline on a recorded bag.
///
/// Notes
/// -----
/// After each sample it posts ``sqrt(mean over the window of (a_z - g)²)`` if the window is
/// full, at least ``1 / rate_hz`` seconds have passed since the last post, and the speed is in
/// the band (the paper's §5.2; ``docs/method.md`` §7).
///
/// Examples
/// --------
/// >>> import numpy as np, uibo
/// >>> est = uibo.field.VibrationEstimator(window=4)
/// >>> t = np.arange(10) / 10                                    # 10 Hz
/// >>> accel_z = 9.80665 + np.array([1.0, -2.0, 3.0, -4.0] * 3)[:10]
/// >>> times, values = est.push_many(t, accel_z, speed=0.5)
/// >>> times.tolist(), values.round(4).tolist()
/// ([0.3, 0.8], [2.7386, 2.7386])
#[pyclass(module = "uibo.field", name = "VibrationEstimator")]
pub(crate) struct VibrationEstimator {
    inner: Estimator,
}

impl VibrationEstimator {
    fn check_sample(t: f64, accel_z: f64, i: Option<usize>) -> Result<()> {
        let at = i.map(|i| format!(" at index {i}")).unwrap_or_default();
        if !t.is_finite() {
            return Err(Error::Value(format!("t must be finite, got {t}{at}")));
        }
        if !accel_z.is_finite() {
            return Err(Error::Value(format!(
                "accel_z must be finite, got {accel_z}{at}"
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl VibrationEstimator {
    #[new]
    #[pyo3(
        signature = (window=None, rate_hz=2.0, min_speed=0.4, max_speed=0.7, gravity=9.80665),
        text_signature = "(window=100, rate_hz=2.0, min_speed=0.4, max_speed=0.7, gravity=9.80665)"
    )]
    fn new(
        window: Option<&Bound<'_, PyAny>>,
        rate_hz: f64,
        min_speed: f64,
        max_speed: f64,
        gravity: f64,
    ) -> Result<Self> {
        let settings = VibrationSettings {
            window: count(window, "window", VibrationSettings::default().window)?,
            rate_hz,
            min_speed,
            max_speed,
            gravity,
        };
        Ok(VibrationEstimator {
            inner: Estimator::new(settings)?,
        })
    }

    /// Feeds one IMU sample and returns the estimate if one is posted.
    ///
    /// Parameters
    /// ----------
    /// t : float
    ///     Time of the sample (s).
    /// accel_z : float
    ///     Vertical acceleration, gravity included (m/s²).
    /// speed : float
    ///     The robot's current speed (m/s).
    ///
    /// Returns
    /// -------
    /// float or None
    ///     The vibration estimate (m/s²) when one is posted after this sample, else ``None``.
    ///
    /// Raises
    /// ------
    /// InvalidInputError
    ///     ``t`` or ``accel_z`` is not finite.
    ///
    /// See Also
    /// --------
    /// VibrationEstimator.push_many : Many samples in one call.
    ///
    /// Examples
    /// --------
    /// >>> import uibo
    /// >>> est = uibo.field.VibrationEstimator(window=2)
    /// >>> est.push(0.0, 10.0, 0.5) is None, round(est.push(0.1, 10.0, 0.5), 5)
    /// (True, 0.19335)
    fn push(&mut self, t: f64, accel_z: f64, speed: f64) -> Result<Option<f64>> {
        Self::check_sample(t, accel_z, None)?;
        Ok(self.inner.push(t, accel_z, speed))
    }

    /// Feeds many IMU samples in order and returns the estimates posted.
    ///
    /// All samples are checked first: on an error the estimator is unchanged. The samples are
    /// processed with the GIL released.
    ///
    /// Parameters
    /// ----------
    /// t : array-like of shape (n,)
    ///     Times of the samples (s).
    /// accel_z : array-like of shape (n,)
    ///     Vertical accelerations, gravity included (m/s²).
    /// speed : float or array-like of shape (n,)
    ///     The speed (m/s), one for all samples or one per sample.
    ///
    /// Returns
    /// -------
    /// times : ndarray of shape (k,)
    ///     Times of the samples that posted an estimate.
    /// values : ndarray of shape (k,)
    ///     The estimates posted (m/s²).
    ///
    /// Raises
    /// ------
    /// ShapeError
    ///     ``t`` and ``accel_z`` are not 1-D arrays of one length, or ``speed`` is neither one
    ///     number nor of their length.
    /// InvalidInputError
    ///     A time or acceleration is not finite (the message gives its index).
    ///
    /// See Also
    /// --------
    /// VibrationEstimator.push : One sample at a time.
    ///
    /// Examples
    /// --------
    /// >>> import numpy as np, uibo
    /// >>> est = uibo.field.VibrationEstimator(window=4)
    /// >>> times, values = est.push_many(np.arange(10) / 10, np.full(10, 10.0), 0.5)
    /// >>> times.tolist()
    /// [0.3, 0.8]
    fn push_many<'py>(
        &mut self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        accel_z: &Bound<'py, PyAny>,
        speed: &Bound<'py, PyAny>,
    ) -> Result<Posted<'py>> {
        let t = convert::array(t, "t")?;
        let a = convert::array(accel_z, "accel_z")?;
        let s = convert::array(speed, "speed")?;
        let n = t.data.len();
        if t.shape.len() != 1 || a.shape != t.shape {
            return Err(Error::Shape(format!(
                "t and accel_z must be 1-D arrays of one length, got shapes {} and {}",
                t.shape_text(),
                a.shape_text()
            )));
        }
        if !(s.shape.is_empty() || s.shape == t.shape) {
            return Err(Error::Shape(format!(
                "speed must be one number or have shape ({n},), got {}",
                s.shape_text()
            )));
        }
        for i in 0..n {
            Self::check_sample(t.data[i], a.data[i], Some(i))?;
        }
        let inner = &mut self.inner;
        let (times, values) = py.detach(|| {
            let mut times = Vec::new();
            let mut values = Vec::new();
            for i in 0..n {
                let speed = if s.shape.is_empty() {
                    s.data[0]
                } else {
                    s.data[i]
                };
                if let Some(v) = inner.push(t.data[i], a.data[i], speed) {
                    times.push(t.data[i]);
                    values.push(v);
                }
            }
            (times, values)
        });
        Ok((
            PyArray1::from_vec(py, times),
            PyArray1::from_vec(py, values),
        ))
    }

    /// Forgets the samples and the last posting time; the settings are kept.
    fn reset(&mut self) -> Result<()> {
        self.inner = Estimator::new(self.inner.settings().clone())?;
        Ok(())
    }

    /// IMU samples in the window.
    #[getter]
    fn window(&self) -> usize {
        self.inner.settings().window
    }

    /// Highest posting rate (Hz).
    #[getter]
    fn rate_hz(&self) -> f64 {
        self.inner.settings().rate_hz
    }

    /// Lowest speed at which estimates are posted (m/s).
    #[getter]
    fn min_speed(&self) -> f64 {
        self.inner.settings().min_speed
    }

    /// Highest speed at which estimates are posted (m/s).
    #[getter]
    fn max_speed(&self) -> f64 {
        self.inner.settings().max_speed
    }

    /// Gravity subtracted from the vertical acceleration (m/s²).
    #[getter]
    fn gravity(&self) -> f64 {
        self.inner.settings().gravity
    }

    fn __repr__(&self) -> String {
        let s = self.inner.settings();
        format!(
            "VibrationEstimator(window={}, rate_hz={}, min_speed={}, max_speed={}, gravity={})",
            s.window, s.rate_hz, s.min_speed, s.max_speed, s.gravity
        )
    }
}

/// `uibo simulate-bag` without the command line: see `uibo.field.simulate_bag`. Returns a dict
/// `imu_messages`, `odometry_messages`, `duration` (s), `length` (m).
#[pyfunction]
#[pyo3(signature = (out, *, config=None, lanes=None, single_pass=false, trial=None, validation=None))]
pub(crate) fn _simulate_bag<'py>(
    py: Python<'py>,
    out: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    lanes: Option<&Bound<'py, PyAny>>,
    single_pass: bool,
    trial: Option<&Bound<'py, PyAny>>,
    validation: Option<PathBuf>,
) -> Result<Bound<'py, PyDict>> {
    let mut options = SimulateBagOptions::new(&out);
    let experiment = match config.filter(|c| !c.is_none()) {
        Some(c) => crate::experiment::resolve_config(py, Some(c))?.check()?,
        // `uibo simulate-bag`'s own resolution: the embedded field-bag.toml
        None => uibo_io::simulate_bag::config(&options)?,
    };
    options.lanes = count(lanes, "lanes", options.lanes)?;
    options.trial = count(trial, "trial", options.trial)?;
    options.single_pass = single_pass;
    options.validation = validation;
    let written = py.detach(|| uibo_io::simulate_bag::simulate_bag_from(&experiment, &options))?;
    let d = PyDict::new(py);
    d.set_item("imu_messages", written.imu_messages)?;
    d.set_item("odometry_messages", written.odometry_messages)?;
    d.set_item("duration", written.duration)?;
    d.set_item("length", written.length)?;
    Ok(d)
}
