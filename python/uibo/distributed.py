"""Experiment sweeps on Ray: every (method, trial) of every grid point is one Ray task.

Each task calls the Rust trial runner with the GIL released and returns the trial's results
(and, with MCAP output, the bytes of its MCAP file) to the driver, which streams them into the
results folder exactly as ``uibo run`` lays it out: ``config.toml``, ``iterations.csv``,
``summary.csv`` and ``mcap/<method>/trial-<k>.mcap``. The files are byte-identical to the
CLI's for the same configuration and seed, whatever the cluster, the number of workers or the
order tasks finish in. Workers need ``uibo`` installed; they need no shared file system.

Ray is an optional dependency: ``pip install 'uibo[ray]'``.

>>> from uibo.distributed import run_sweep
>>> summary = run_sweep(trials=30, out="sweep", num_cpus=8,                     # doctest: +SKIP
...                     grid={"noise.localisation_std": [0.03, 0.07, 0.12]})
"""

from __future__ import annotations

import csv
import itertools
import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from . import _uibo

__all__ = ["grid_points", "point_name", "run_sweep"]


def _ray():
    try:
        import ray
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError(
            "uibo.distributed needs Ray: pip install 'uibo[ray]' (or pip install ray)"
        ) from err
    return ray


def _run_job(config_toml: str, method: str, trial: int, hidden: bool, mcap: bool):
    """The body of one Ray task (runs in a worker process)."""
    from uibo import _uibo as native

    return native.run_job(config_toml, method, trial, hidden, mcap)


def grid_points(grid: Mapping[str, Sequence[Any]] | None) -> list[dict[str, Any]]:
    """Expands a grid of configuration values into its points.

    The Cartesian product of ``grid``, the first key varying slowest: the experiments
    :func:`run_sweep` runs, one per point.

    Parameters
    ----------
    grid : mapping of str to sequence, or None
        Dotted configuration key (``uibo config``) -> the values to try.

    Returns
    -------
    list of dict
        One ``{key: value}`` dict per grid point; ``[{}]`` for no grid.

    Raises
    ------
    uibo.ConfigError
        ``grid`` is not a mapping, a key is not a non-empty string, or a list of values is
        empty.

    See Also
    --------
    run_sweep : Runs the points.
    point_name : The folder name of a point.

    Examples
    --------
    >>> from uibo.distributed import grid_points
    >>> points = grid_points({"trials": [1, 2], "seed": [0, 1]})
    >>> len(points), points[1]
    (4, {'trials': 1, 'seed': 1})
    """
    if not grid:
        return [{}]
    if not isinstance(grid, Mapping):
        raise _uibo.ConfigError(f"grid must be a mapping of key -> values, got {type(grid).__name__}")
    keys, values = [], []
    for key, vals in grid.items():
        if not isinstance(key, str) or not key:
            raise _uibo.ConfigError(f"grid key {key!r} is not a dotted configuration key")
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Sequence) or len(vals) == 0:
            raise _uibo.ConfigError(
                f"grid[{key!r}] must be a non-empty list of values, got {vals!r}"
            )
        keys.append(key)
        values.append(list(vals))
    return [dict(zip(keys, combo)) for combo in itertools.product(*values)]


def _format(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (np.generic,)):
        value = value.item()
    return json.dumps(value, separators=(",", ":"))


def point_name(point: Mapping[str, Any]) -> str:
    """Names the results folder of one grid point.

    Parameters
    ----------
    point : mapping of str to object
        One grid point, as :func:`grid_points` returns them.

    Returns
    -------
    str
        ``key=value`` pairs joined by ``,`` (values as JSON, strings as they are, path
        separators replaced by ``_``); ``"default"`` for the empty point.

    See Also
    --------
    grid_points : The points of a grid.

    Examples
    --------
    >>> from uibo.distributed import point_name
    >>> point_name({"noise.localisation_std": 0.07, "trials": 30})
    'noise.localisation_std=0.07,trials=30'
    """
    name = ",".join(f"{k}={_format(v)}" for k, v in point.items())
    return name.replace(os.sep, "_").replace("/", "_") or "default"


def _json_value(key: str, value: Any) -> str:
    if isinstance(value, np.generic):
        value = value.item()
    elif isinstance(value, np.ndarray):
        value = value.tolist()
    try:
        return json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise _uibo.ConfigError(f"grid value {value!r} of {key} is not plain data: {err}") from err


def run_sweep(
    config: None | str | os.PathLike[str] | Mapping[str, Any] = None,
    trials: int | None = None,
    iterations: int | None = None,
    out: str | os.PathLike[str] = "results",
    num_cpus: int | None = None,
    address: str | None = None,
    grid: Mapping[str, Sequence[Any]] | None = None,
    *,
    seed: int | None = None,
    methods: Sequence[str] | None = None,
    formats: Sequence[str] = ("csv",),
    resume: bool = False,
) -> dict[str, np.ndarray]:
    """Runs an experiment (or a grid of experiments) as Ray tasks and writes the CLI's folders.

    Every (method, trial) of every grid point is one Ray task; the driver streams the results
    into the folders ``uibo run`` writes, byte-identical to the command's for the same
    configuration and seed whatever the number of workers. Every configuration is resolved
    and checked before any task starts.

    Parameters
    ----------
    config : None, dict, str or os.PathLike, default=None
        The experiment (TOML text or a path, as for :func:`uibo.run_experiment`); ``None`` is
        the paper's protocol.
    trials : int, optional
        Trials per method (``None`` keeps the configuration's), as ``uibo run --trials``.
    iterations : int, optional
        Iterations per trial (``None`` keeps the configuration's).
    out : str or os.PathLike, default="results"
        Results folder. Without ``grid`` it receives the files of ``uibo run --out``; with
        ``grid``, one such folder per grid point (named by :func:`point_name`) and a combined
        ``summary.csv`` whose first columns are the grid keys.
    num_cpus : int, optional
        CPUs of the local Ray instance started when Ray is not initialised yet and
        ``address`` is ``None``.
    address : str, optional
        Passed to ``ray.init`` when Ray is not initialised yet: ``None`` starts a local
        instance, ``"auto"`` or ``"ray://head:10001"`` joins a cluster. An instance started
        here is shut down at the end.
    grid : mapping of str to sequence, optional
        Dotted configuration key -> list of values, e.g.
        ``{"noise.localisation_std": [0.03, 0.07, 0.12]}``; every combination is run. Keys
        are those of the configuration file (``uibo config``).
    seed : int, optional
        The master seed (``None`` keeps the configuration's).
    methods : sequence of str, optional
        The methods to run (``None`` keeps the configuration's).
    formats : sequence of {"csv", "mcap"}, default=("csv",)
        The outputs, as ``uibo run --format``.
    resume : bool, default=False
        Reuse the trials an interrupted sweep already stored (as ``uibo run --resume``).

    Returns
    -------
    dict of str to numpy.ndarray
        The summary columns of ``summary.csv`` (with the grid keys first when ``grid`` is
        given), ready for ``pandas.DataFrame``.

    Raises
    ------
    uibo.ConfigError
        An unknown key or an invalid value in the configuration or the grid, before any
        task starts.
    ImportError
        Ray is not installed.

    See Also
    --------
    uibo.run_experiment : The same experiment in this process.
    grid_points : The points of a grid.
    uibo.read_results : Reads a results folder back.

    Examples
    --------
    >>> from uibo.distributed import run_sweep
    >>> summary = run_sweep(trials=30, out="sweep", num_cpus=8,                 # doctest: +SKIP
    ...                     grid={"noise.localisation_std": [0.03, 0.07, 0.12]})
    >>> summary["noise.localisation_std"]                                      # doctest: +SKIP
    array([0.03, 0.03, ..., 0.12])
    """
    out = Path(out)
    if isinstance(config, Mapping) and not isinstance(config, dict):
        config = dict(config)  # the native side reads a dict
    points = grid_points(grid)
    formats = list(formats)
    # Resolve and validate every configuration before any work starts.
    resolved = []
    for point in points:
        overrides = [(k, _json_value(k, v)) for k, v in point.items()]
        toml = _uibo.sweep_config(config, trials, iterations, seed, methods, overrides)
        resolved.append((point, toml, out / point_name(point) if grid else out))
    folders = [_uibo._RunFolder(str(d), toml, formats, resume) for _, toml, d in resolved]

    ray = _ray()
    started = False
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=num_cpus, include_dashboard=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_run_job)
        pending: dict[Any, tuple[int, str, int, bool]] = {}
        for i, folder in enumerate(folders):
            for method, trial, hidden in folder.pending():
                ref = task.remote(folder.config_toml, method, trial, hidden, folder.writes_mcap)
                pending[ref] = (i, method, trial, hidden)
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i, method, trial, hidden = pending.pop(ref)
                    part, mcap = ray.get(ref)
                    folders[i].store(method, trial, hidden, part, mcap)
        except BaseException:
            for ref in pending:
                ray.cancel(ref)
            raise
        summaries = [folder.finish() for folder in folders]
    finally:
        if started:
            ray.shutdown()

    if not grid:
        return summaries[0]
    return _combine(out, [p for p, _, _ in resolved], [d for _, _, d in resolved])


def _combine(out: Path, points: list[dict[str, Any]], dirs: list[Path]) -> dict[str, np.ndarray]:
    """Writes ``out/summary.csv``: every point's ``summary.csv`` rows behind its grid values."""
    keys = list(points[0])
    header: list[str] | None = None
    rows: list[list[str]] = []
    owners: list[dict[str, Any]] = []
    for point, d in zip(points, dirs):
        with open(d / "summary.csv", newline="") as f:
            reader = csv.reader(f)
            head = next(reader)
            header = header or head
            for r in reader:
                rows.append([_format(point[k]) for k in keys] + r)
                owners.append(point)
    assert header is not None
    columns = keys + header
    tmp = out / f".summary.csv.tmp-{os.getpid()}"
    with open(tmp, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(rows)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, out / "summary.csv")
    result: dict[str, np.ndarray] = {}
    for j, name in enumerate(columns):
        cells = [r[j] for r in rows]
        if name in keys:
            values = [p[name] for p in owners]
            scalar = all(isinstance(v, (int, float, str, bool, np.generic)) for v in values)
            result[name] = np.asarray(values) if scalar else np.asarray(values, dtype=object)
        elif name == "method":
            result[name] = np.asarray(cells)
        elif name == "trials":
            result[name] = np.asarray([int(c) for c in cells], dtype=np.int64)
        else:
            result[name] = np.asarray([float(c) for c in cells])
    return result
