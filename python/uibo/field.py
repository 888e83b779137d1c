"""The field pipeline of the paper's robot experiment (§5.2), from Python.

* :func:`replay` reads a ROS 2 bag (MCAP storage, CDR messages: ``sensor_msgs/msg/Imu`` and
  ``nav_msgs/msg/Odometry`` or ``geometry_msgs/msg/PoseWithCovarianceStamped``), turns the IMU
  stream into vibration estimates paired with the localisation estimate (an uncertain input
  ``N(u_i, Σ_i)`` per observation), learns and fits the uncertain-input and the standard GP and
  predicts both maps: what ``uibo replay`` does, returned as tables and models (and, with
  ``out=``, written as the command writes them).
* :class:`VibrationEstimator` is its streaming estimator, for use on a robot.
* :func:`simulate_bag` writes the bag of the simulated field robot (``uibo simulate-bag``).

>>> info = uibo.field.simulate_bag("field.mcap")                      # doctest: +SKIP
>>> r = uibo.field.replay("field.mcap", "/imu/data", "/odometry/filtered")  # doctest: +SKIP
>>> r.observations.head()                                               # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from . import _uibo
from ._uibo import GaussianProcess, SparseGaussianProcess, VibrationEstimator

__all__ = ["Replay", "VibrationEstimator", "replay", "simulate_bag"]

_Path = str | os.PathLike[str]


@dataclass(frozen=True)
class Replay:
    """What :func:`replay` returns.

    Attributes
    ----------
    observations : pandas.DataFrame or dict of numpy.ndarray
        One row per vibration estimate paired with a pose: ``t`` (s), ``x``, ``y``, ``cov_xx``,
        ``cov_xy``, ``cov_yy`` (the x-y block of the pose covariance) and ``vibration``
        (m/s²): the columns of ``observations.csv``.
    map : pandas.DataFrame or dict of numpy.ndarray
        The ``grid × grid`` cell centres (``x``, ``y``, x fastest) and the posterior latent mean
        and std of each model there (``uncertain_mean``, ``uncertain_std``, ``standard_mean``,
        ``standard_std``): the columns of ``map.csv``.
    validation : pandas.DataFrame or dict of numpy.ndarray or None
        With ``validation=``: ``model``, ``rmse``, ``wrmse`` of each posterior mean at the
        validation points (``validation.csv``).
    models : dict of str to GaussianProcess or SparseGaussianProcess
        ``"uncertain"`` (expected SE kernel on the Gaussian inputs) and ``"standard"`` (SE
        kernel on the means), fitted on every observation with the learnt hyperparameters
        (sparse GPs above ``sparse_above`` observations); ``optimization_report`` tells what
        learning achieved.
    stats : dict
        ``imu_messages``, ``poses``, ``skipped`` (undecodable messages, with
        ``skip_bad=True``), ``unpaired`` (estimates outside the pose time range),
        ``read_seconds``, ``fit_seconds``.

    See Also
    --------
    replay : Makes it.

    Examples
    --------
    >>> r = uibo.field.replay("field.mcap", "/imu/data", "/odometry/filtered")  # doctest: +SKIP
    >>> r.models["uncertain"].hyperparameters                                   # doctest: +SKIP
    """

    observations: Any
    map: Any
    validation: Any
    models: dict[str, GaussianProcess | SparseGaussianProcess]
    stats: dict[str, Any]


def _frame(columns: dict[str, Any] | None, as_frame: bool) -> Any:
    if columns is None or not as_frame:
        return columns
    try:
        import pandas as pd  # type: ignore[import-untyped]
    except ImportError as err:
        raise ImportError(
            "uibo.field.replay(as_frame=True) needs pandas: pip install pandas, "
            "or pass as_frame=False for dicts of numpy arrays"
        ) from err
    return pd.DataFrame(columns)


def replay(
    bag: _Path,
    imu_topic: str,
    pose_topic: str,
    *,
    pose_type: Literal["odometry", "pose-with-covariance"] = "odometry",
    validation: _Path | None = None,
    out: _Path | None = None,
    skip_bad: bool = False,
    window: int = 100,
    rate_hz: float = 2.0,
    min_speed: float = 0.4,
    max_speed: float = 0.7,
    gravity: float = 9.80665,
    grid: int = 50,
    learn_max: int = 500,
    sparse_above: int = 10000,
    restarts: int = 2,
    as_frame: bool = True,
    progress: Callable[[str], object] | None = None,
) -> Replay:
    """Replays a ROS 2 bag through the paper's field pipeline (``uibo replay``).

    The bag is streamed (memory does not grow with the IMU message count) with the GIL
    released. Defaults are the paper's settings (§5.2).

    Parameters
    ----------
    bag : str or os.PathLike
        The ROS 2 bag: an ``.mcap`` file (MCAP storage, CDR serialisation).
    imu_topic : str
        Topic of the ``sensor_msgs/msg/Imu`` messages.
    pose_topic : str
        Topic of the localisation estimates.
    pose_type : {"odometry", "pose-with-covariance"}, default="odometry"
        ``nav_msgs/msg/Odometry`` (speed from its twist) or
        ``geometry_msgs/msg/PoseWithCovarianceStamped`` (speed from consecutive poses).
    validation : str or os.PathLike, optional
        A CSV ``x, y, vibration`` measured with precise localisation; the maps' RMSE and
        WRMSE against it are returned as ``validation``.
    out : str or os.PathLike, optional
        Also write ``uibo replay``'s files there (``observations.csv``, ``map.csv``,
        ``map.mcap``, ``validation.csv``), each atomically.
    skip_bad : bool, default=False
        Skip (and count) messages that do not decode instead of raising.
    window : int, default=100
        IMU samples in the vibration window.
    rate_hz : float, default=2.0
        Vibration posting rate (Hz).
    min_speed, max_speed : float, default=0.4, 0.7
        The speed band (m/s) in which estimates are posted.
    gravity : float, default=9.80665
        Subtracted from the vertical acceleration (m/s²).
    grid : int, default=50
        Map cells per side (over the observations' bounding box padded by 5 %).
    learn_max : int, default=500
        Hyperparameters are learnt (COBYLA, as in the paper) on at most this many
        observations taken at an even stride.
    sparse_above : int, default=10000
        Above this many observations both models are :class:`uibo.SparseGaussianProcess`
        learnt (L-BFGS) on every observation, on a grid that tracks the lengthscale.
    restarts : int, default=2
        Extra random starts of the hyperparameter search.
    as_frame : bool, default=True
        Tables as :class:`pandas.DataFrame` (needs pandas) or, if False, dicts of numpy
        arrays.
    progress : callable, optional
        Called with each progress line (what was read, the learnt hyperparameters, timings);
        an exception it raises is re-raised when the replay returns.

    Returns
    -------
    Replay
        The observations, the maps, the validation metrics, the two fitted models and counts.

    Raises
    ------
    OSError
        The bag or validation file cannot be read (``FileNotFoundError``, ... with
        ``filename``), or ``out`` cannot be written.
    uibo.InvalidInputError
        A truncated or malformed bag (the message names the topic and message), bad settings,
        or too few paired observations.

    See Also
    --------
    simulate_bag : A bag to try it on.
    VibrationEstimator : The estimator, one sample at a time.

    Examples
    --------
    >>> r = uibo.field.replay("field.mcap", "/imu/data", "/odometry/filtered",
    ...                       validation="validation.csv")               # doctest: +SKIP
    >>> r.validation                                                        # doctest: +SKIP
    """
    raw = _uibo._replay(
        bag,
        imu_topic,
        pose_topic,
        pose_type=pose_type,
        validation=validation,
        out=out,
        skip_bad=skip_bad,
        window=window,
        rate_hz=rate_hz,
        min_speed=min_speed,
        max_speed=max_speed,
        gravity=gravity,
        grid=grid,
        learn_max=learn_max,
        sparse_above=sparse_above,
        restarts=restarts,
        progress=progress,
    )
    return Replay(
        observations=_frame(raw["observations"], as_frame),
        map=_frame(raw["map"], as_frame),
        validation=_frame(raw["validation"], as_frame),
        models=raw["models"],
        stats=raw["stats"],
    )


def simulate_bag(
    out: _Path,
    *,
    config: None | str | os.PathLike[str] | dict[str, Any] = None,
    lanes: int = 10,
    single_pass: bool = False,
    trial: int = 0,
    validation: _Path | None = None,
) -> dict[str, Any]:
    """Writes the ROS 2 bag of the simulated field robot (``uibo simulate-bag``).

    A lawnmower path over the configured domain (``lanes`` lanes along x, then along y unless
    ``single_pass``) at the configured speed over trial ``trial``'s terrain; topics
    ``/imu/data`` (``sensor_msgs/msg/Imu``), ``/odometry/filtered`` (the localiser's estimate
    with its covariance) and ``/ground_truth/odom`` (``nav_msgs/msg/Odometry``).

    Parameters
    ----------
    out : str or os.PathLike
        The bag to write (MCAP, written atomically).
    config : None, dict, str or os.PathLike, default=None
        The experiment configuration (TOML text or a path, as :func:`uibo.run_experiment`
        takes it); ``None`` is the embedded ``experiments/field-bag.toml``.
    lanes : int, default=10
        Lanes of the lawnmower path.
    single_pass : bool, default=False
        Drive the lanes along x only.
    trial : int, default=0
        Which trial's terrain (and noise streams) of the configuration.
    validation : str or os.PathLike, optional
        Also write the true vibration on a 30 × 30 lattice as ``x, y, vibration`` (the
        ``validation=`` file of :func:`replay`).

    Returns
    -------
    dict
        ``imu_messages``, ``odometry_messages`` (per odometry topic), ``duration`` (s) and
        ``length`` (m).

    See Also
    --------
    replay : Replays the bag.

    Examples
    --------
    >>> info = uibo.field.simulate_bag("field.mcap", lanes=4)                # doctest: +SKIP
    >>> sorted(info)                                                         # doctest: +SKIP
    ['duration', 'imu_messages', 'length', 'odometry_messages']
    """
    return _uibo._simulate_bag(
        out, config=config, lanes=lanes, single_pass=single_pass, trial=trial,
        validation=validation,
    )
