"""The paper's Figure 3 with matplotlib (the Python side of ``uibo plot DIR``).

>>> res = uibo.run_experiment(trials=2, iterations=10)        # doctest: +SKIP
>>> fig = uibo.plot.figure3(res)                               # doctest: +SKIP
>>> fig.savefig("figure3.png")                                 # doctest: +SKIP

* :func:`paths` (Figure 3a): for one trial, the true vibration map regenerated from the
  configuration (60 × 60 cells over the domain, with a colour bar), the true path of each DUCB
  method (of every method when none is DUCB) through its arrival points, a marker at each
  arrival, the common start as a large X and a legend. 2-D domains only.
* :func:`vibration` (Figure 3b): per method, the mean vibration experienced so far against the
  iteration (per trial the running mean of the ``vibration`` column, then mean ± 1 sample std
  over trials), a line and a shaded band.
* :func:`figure3`: both panels side by side.
* :func:`vibration_curves` and :func:`terrain_grid`: the numbers those figures draw, without
  matplotlib.

Every function takes the results as a :class:`uibo.Results` (:func:`uibo.read_results`), the
dict :func:`uibo.run_experiment` returns, or the path of a results folder of ``uibo run``
(read with :func:`uibo.read_results`; the run needs CSV output). pandas is not needed.
matplotlib is an optional dependency, imported when a figure is drawn; figures are made with
:class:`matplotlib.figure.Figure`, never through :mod:`matplotlib.pyplot`, so they work headless
and leave pyplot's current figure alone. The behaviour mirrors ``crates/uibo-cli/src/plot.rs``
(docs/outputs.md, "Plots").
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Union

import numpy as np
from numpy.typing import NDArray

from . import _uibo
from .results import Results, read_results

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "HEATMAP_CELLS",
    "PALETTE",
    "ResultsLike",
    "figure3",
    "paths",
    "terrain_grid",
    "vibration",
    "vibration_curves",
]

#: What every function accepts as results: a :class:`uibo.Results`, the dict of
#: :func:`uibo.run_experiment`, or the path of a results folder.
ResultsLike = Union[Results, Mapping[str, Any], str, "os.PathLike[str]"]

#: Cells per side of the heat map of the true vibration map (as ``uibo plot``).
HEATMAP_CELLS = 60

#: Colours of the methods, by the order in which they first appear in the iterations
#: (ColorBrewer Set1, then repeated), as ``uibo plot``.
PALETTE = (
    "#e41a1c",
    "#377eb8",
    "#4daf4a",
    "#984ea3",
    "#ff7f00",
    "#a65628",
    "#f781bf",
    "#999999",
)

_MATPLOTLIB_MISSING = "uibo.plot needs matplotlib: pip install matplotlib"

# The defaults of crates/uibo-sim/src/config.rs for keys a hand-written config may leave out.
_DEFAULT_LOWER = (0.0, 0.0)
_DEFAULT_UPPER = (1.0, 1.0)
_DEFAULT_TRIALS = 30


@dataclass(frozen=True)
class _Data:
    """Results of any accepted kind, as plain data."""

    config: dict[str, Any]
    config_toml: str
    iterations: dict[str, NDArray[Any]]

    @property
    def lower(self) -> list[float]:
        domain = self.config.get("domain", {})
        return [float(v) for v in domain.get("lower", _DEFAULT_LOWER)]

    @property
    def upper(self) -> list[float]:
        domain = self.config.get("domain", {})
        return [float(v) for v in domain.get("upper", _DEFAULT_UPPER)]

    @property
    def trials(self) -> int:
        return int(self.config.get("trials", _DEFAULT_TRIALS))

    @property
    def methods(self) -> list[str]:
        """The methods in the order they first appear in the iterations."""
        return list(dict.fromkeys(str(m) for m in self.iterations["method"]))

    def run(self, method: str, trial: int) -> NDArray[np.intp]:
        """Row indices of (method, trial), in iteration order."""
        rows = np.flatnonzero(
            (self.iterations["method"] == method) & (self.iterations["trial"] == trial)
        )
        order = np.argsort(self.iterations["iteration"][rows], kind="stable")
        return rows[order]


def _columns(table: Any) -> dict[str, NDArray[Any]]:
    """A DataFrame or a mapping of columns as a dict of numpy arrays."""
    if not hasattr(table, "keys"):
        raise TypeError(
            f"the iterations must be a pandas DataFrame or a dict of columns, got "
            f"{type(table).__name__}"
        )
    out = {str(name): np.asarray(table[name]) for name in table.keys()}
    missing = [c for c in ("method", "trial", "iteration", "vibration") if c not in out]
    if missing:
        raise ValueError(f"the iterations have no column {', '.join(missing)}")
    lengths = {len(column) for column in out.values()}
    if len(lengths) > 1:
        raise ValueError(f"the iteration columns have different lengths: {sorted(lengths)}")
    out["method"] = out["method"].astype(str)
    out["trial"] = out["trial"].astype(np.int64)
    out["iteration"] = out["iteration"].astype(np.int64)
    return out


def _data(results: ResultsLike | _Data) -> _Data:
    if isinstance(results, _Data):
        return results
    if isinstance(results, (str, os.PathLike)):
        results = read_results(results, as_frame=False)
    if isinstance(results, Results):
        return _Data(dict(results.config), results.config_toml, _columns(results.iterations))
    if isinstance(results, Mapping):
        if "iterations" not in results or "config" not in results:
            raise ValueError(
                "results must have 'iterations' and 'config' (as run_experiment returns), "
                f"got keys {sorted(map(str, results))}"
            )
        config = results["config"]
        if not isinstance(config, str):
            raise TypeError(
                f"results['config'] must be the resolved TOML text, got {type(config).__name__}"
            )
        return _Data(tomllib.loads(config), config, _columns(results["iterations"]))
    raise TypeError(
        "results must be a uibo.Results, the dict of uibo.run_experiment or the path of a "
        f"results folder, got {type(results).__name__}"
    )


def _trial_index(trial: Any) -> int:
    if isinstance(trial, bool) or not isinstance(trial, (int, np.integer)):
        raise TypeError(f"trial must be an integer, got {type(trial).__name__}")
    if trial < 0:
        raise ValueError(f"trial {trial} is out of range: trials count from 0")
    return int(trial)


def _pick_methods(data: _Data, methods: Sequence[str] | None, default: list[str]) -> list[str]:
    if methods is None:
        return default
    if isinstance(methods, str):
        methods = [methods]
    known = data.methods
    unknown = [m for m in methods if m not in known]
    if unknown:
        raise ValueError(
            f"method {', '.join(map(repr, unknown))} is not in the results "
            f"(methods there: {', '.join(known) or 'none'})"
        )
    return list(dict.fromkeys(methods))


def _colour(data: _Data, method: str) -> str:
    return PALETTE[data.methods.index(method) % len(PALETTE)]


def _label(method: str) -> str:
    return method.upper()


def _matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError as err:
        raise ImportError(_MATPLOTLIB_MISSING) from err


def vibration_curves(
    results: ResultsLike, *, methods: Sequence[str] | None = None
) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The curves of Figure 3b: the mean vibration experienced so far, per method.

    Per (method, trial), the running mean ``r_t = (v_0 + ... + v_t) / (t + 1)`` of the
    ``vibration`` column over iterations ``0..t``; then, per iteration, the mean and the sample
    standard deviation (denominator ``n - 1``, 0 for one trial, as ``summary.csv``) of ``r_t``
    over the trials that reached iteration ``t``.

    Parameters
    ----------
    results : uibo.Results, dict or path
        A :class:`uibo.Results`, the dict :func:`uibo.run_experiment` returns, or the path of a
        results folder.
    methods : sequence of str, optional
        The methods, in this order; by default every method, in the order of the iterations.

    Returns
    -------
    dict of str to (numpy.ndarray, numpy.ndarray)
        Per method ``(mean, std)``, each of shape ``(T + 1,)`` for iterations ``0 ... T``.

    Raises
    ------
    ValueError
        A method is not in the results, or the iteration columns are incomplete.
    TypeError
        ``results`` is of none of the accepted kinds.
    FileNotFoundError, uibo.InvalidInputError
        As :func:`uibo.read_results`, for a path that is not a results folder with CSV output.

    Examples
    --------
    >>> res = uibo.run_experiment(trials=2, iterations=5, methods=["bo-ducb"])  # doctest: +SKIP
    >>> mean, std = uibo.plot.vibration_curves(res)["bo-ducb"]                 # doctest: +SKIP
    >>> mean.shape                                                              # doctest: +SKIP
    (6,)
    """
    return _vibration_curves(_data(results), methods)


def _vibration_curves(
    data: _Data, methods: Sequence[str] | None
) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    chosen = _pick_methods(data, methods, data.methods)
    trials = data.iterations["trial"]
    vib = data.iterations["vibration"].astype(np.float64)
    curves: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    for method in chosen:
        runs = []
        for trial in dict.fromkeys(trials[data.iterations["method"] == method].tolist()):
            v = vib[data.run(method, int(trial))]
            runs.append(np.cumsum(v) / np.arange(1, len(v) + 1))
        length = max((len(r) for r in runs), default=0)
        mean = np.empty(length)
        std = np.empty(length)
        for t in range(length):
            at = np.array([r[t] for r in runs if len(r) > t])
            mean[t] = at.mean()
            std[t] = at.std(ddof=1) if len(at) > 1 else 0.0
        curves[method] = (mean, std)
    return curves


def terrain_grid(
    results: ResultsLike, trial: int = 0, cells: int = HEATMAP_CELLS
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The true vibration map of one trial on a grid of cell centres (the heat map of Fig. 3a).

    The terrain is regenerated from the configuration of the results and its seed
    (``uibo._uibo.terrain_values``), so it is the very terrain the trial ran on.

    Parameters
    ----------
    results : uibo.Results, dict or path
        A :class:`uibo.Results`, the dict :func:`uibo.run_experiment` returns, or the path of a
        results folder.
    trial : int, default 0
        The trial (from 0, below the configuration's ``trials``).
    cells : int, default 60
        Cells per side.

    Returns
    -------
    xs : numpy.ndarray of shape (cells,)
        The cell centres along x, ``lower + (upper - lower) * (i + 0.5) / cells``.
    ys : numpy.ndarray of shape (cells,)
        The same along y.
    values : numpy.ndarray of shape (cells, cells)
        ``values[j, i]`` is the true vibration at ``(xs[i], ys[j])`` (rows are y, as
        :meth:`matplotlib.axes.Axes.imshow` with ``origin="lower"`` expects).

    Raises
    ------
    ValueError
        The domain is not 2-D, ``trial`` is negative or not below the configuration's
        ``trials``, or ``cells`` is not positive.
    TypeError
        ``trial`` or ``cells`` is not an integer, or ``results`` is of none of the accepted
        kinds.

    Examples
    --------
    >>> xs, ys, values = uibo.plot.terrain_grid(res, trial=1)   # doctest: +SKIP
    >>> values.shape                                             # doctest: +SKIP
    (60, 60)
    """
    return _terrain_grid(_data(results), trial, cells)


def _terrain_grid(
    data: _Data, trial: int, cells: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    trial = _trial_index(trial)
    if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)):
        raise TypeError(f"cells must be an integer, got {type(cells).__name__}")
    if cells < 1:
        raise ValueError(f"cells must be at least 1, got {cells}")
    lower, upper = data.lower, data.upper
    if len(lower) != 2 or len(upper) != 2:
        raise ValueError(
            f"the vibration map needs a 2-D domain; this one has {len(lower)} dimensions"
        )
    if trial >= data.trials:
        raise ValueError(
            f"trial {trial} is out of range: the configuration has {data.trials} trials"
        )
    centres = (np.arange(cells, dtype=np.float64) + 0.5) / cells
    xs = lower[0] + (upper[0] - lower[0]) * centres
    ys = lower[1] + (upper[1] - lower[1]) * centres
    gx, gy = np.meshgrid(xs, ys)  # gx[j, i] = xs[i], gy[j, i] = ys[j]
    points = np.column_stack([gx.ravel(), gy.ravel()])
    values = np.asarray(_uibo.terrain_values(data.config_toml, trial, points), dtype=np.float64)
    return xs, ys, values.reshape(cells, cells)


def paths(
    results: ResultsLike,
    trial: int = 0,
    *,
    ax: Axes | None = None,
    methods: Sequence[str] | None = None,
) -> Axes:
    """Figure 3a: the true paths of one trial over its true vibration map.

    The heat map (an image, ``ax.images[0]``) is :func:`terrain_grid` with a colour bar; each
    method is one line (in ``ax.lines``, labelled with its upper-case name) through its true
    positions on arrival, ``true_x``/``true_y`` for iterations ``0 ... T``, with a marker at each
    arrival; the common start (iteration 0) is a large black X (a scatter, not in
    ``ax.lines``).

    Parameters
    ----------
    results : uibo.Results, dict or path
        A :class:`uibo.Results`, the dict :func:`uibo.run_experiment` returns, or the path of a
        results folder.
    trial : int, default 0
        The trial to draw.
    ax : matplotlib.axes.Axes, optional
        Where to draw (the colour bar takes room from it); by default a new
        :class:`matplotlib.figure.Figure` of 9 × 7.6 inches.
    methods : sequence of str, optional
        The methods to draw; by default the DUCB methods (``*-ducb``), or every method when the
        results have none.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on.

    Raises
    ------
    ImportError
        matplotlib is not installed.
    ValueError
        The domain is not 2-D, ``trial`` is not in the results (the message names it and the
        trials there), or a method is not in the results.
    TypeError
        ``trial`` is not an integer, or ``results`` is of none of the accepted kinds.
    FileNotFoundError, uibo.InvalidInputError
        As :func:`uibo.read_results`, for a path that is not a results folder with CSV output.

    Examples
    --------
    >>> ax = uibo.plot.paths("results/paper-sim", trial=3)      # doctest: +SKIP
    >>> ax.figure.savefig("paths.png")                           # doctest: +SKIP
    """
    _matplotlib()
    return _paths(_data(results), trial, ax, methods)


def _paths(data: _Data, trial: int, ax: Axes | None, methods: Sequence[str] | None) -> Axes:
    from matplotlib import patheffects
    from matplotlib.figure import Figure

    trial = _trial_index(trial)
    if len(data.lower) != 2 or len(data.upper) != 2:
        raise ValueError(
            f"the paths figure needs a 2-D domain; this one has {len(data.lower)} dimensions"
        )
    present = sorted(set(data.iterations["trial"].tolist()))
    if trial not in present:
        raise ValueError(
            f"trial {trial} is not in the results "
            f"(trials there: {', '.join(map(str, present)) or 'none'})"
        )
    ducb = [m for m in data.methods if m.endswith("-ducb")]
    chosen = _pick_methods(data, methods, ducb or data.methods)
    _, _, values = _terrain_grid(data, trial, HEATMAP_CELLS)
    (x0, y0), (x1, y1) = data.lower, data.upper

    if ax is None:
        ax = Figure(figsize=(9.0, 7.6), layout="constrained").add_subplot()
    image = ax.imshow(
        values,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap="viridis",
        interpolation="nearest",
        aspect="equal",
    )
    colorbar = ax.figure.colorbar(image, ax=ax)
    colorbar.set_label("true vibration")

    halo = [patheffects.Stroke(linewidth=4.5, foreground="white"), patheffects.Normal()]
    start: tuple[float, float] | None = None
    for method in chosen:
        rows = data.run(method, trial)
        if len(rows) == 0:
            continue
        px = data.iterations["true_x"][rows].astype(np.float64)
        py = data.iterations["true_y"][rows].astype(np.float64)
        if start is None:
            start = (float(px[0]), float(py[0]))
        (line,) = ax.plot(
            px,
            py,
            color=_colour(data, method),
            linewidth=2,
            marker="o",
            markersize=6,
            markeredgecolor="white",
            markeredgewidth=1,
            label=_label(method),
        )
        line.set_path_effects(halo)
        line.set_gid(method)
    if start is not None:
        ax.scatter(
            [start[0]],
            [start[1]],
            marker="X",
            s=320,
            color="black",
            edgecolors="white",
            linewidths=1.5,
            zorder=5,
            label="start",
        )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"Trial {trial}: true paths over the true vibration map")
    ax.legend(loc="upper right", framealpha=0.85, edgecolor="black")
    return ax


def vibration(
    results: ResultsLike,
    *,
    ax: Axes | None = None,
    methods: Sequence[str] | None = None,
) -> Axes:
    """Figure 3b: the mean vibration experienced so far, mean ± 1 std over trials.

    Per method one line (in ``ax.lines``, labelled with its upper-case name; x the iteration,
    y the mean of :func:`vibration_curves`) and one shaded band between mean − std and
    mean + std (in ``ax.collections``).

    Parameters
    ----------
    results : uibo.Results, dict or path
        A :class:`uibo.Results`, the dict :func:`uibo.run_experiment` returns, or the path of a
        results folder.
    ax : matplotlib.axes.Axes, optional
        Where to draw; by default a new :class:`matplotlib.figure.Figure` of 9 × 5.6 inches.
    methods : sequence of str, optional
        The methods, in this order; by default every method, in the order of the iterations.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on.

    Raises
    ------
    ImportError
        matplotlib is not installed.
    ValueError
        A method is not in the results.
    TypeError
        ``results`` is of none of the accepted kinds.
    FileNotFoundError, uibo.InvalidInputError
        As :func:`uibo.read_results`, for a path that is not a results folder with CSV output.

    Examples
    --------
    >>> ax = uibo.plot.vibration(res, methods=["bo-ducb", "uibo-ducb"])   # doctest: +SKIP
    """
    _matplotlib()
    return _vibration(_data(results), ax, methods)


def _vibration(data: _Data, ax: Axes | None, methods: Sequence[str] | None) -> Axes:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    curves = _vibration_curves(data, methods)
    trials = len(set(data.iterations["trial"].tolist()))
    if ax is None:
        ax = Figure(figsize=(9.0, 5.6), layout="constrained").add_subplot()
    for method, (mean, std) in curves.items():
        colour = _colour(data, method)
        t = np.arange(len(mean), dtype=np.float64)
        ok = np.isfinite(mean) & np.isfinite(std)
        ax.fill_between(
            t[ok], (mean - std)[ok], (mean + std)[ok], color=colour, alpha=0.18, linewidth=0
        )
        (line,) = ax.plot(t, mean, color=colour, linewidth=2, label=_label(method))
        line.set_gid(method)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=12, integer=True))
    ax.grid(True, color="#e1e1e1", linewidth=0.8)
    ax.set_axisbelow(True)
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean experienced vibration")
    ax.set_title(f"Mean experienced vibration (mean ± 1 std over {trials} trials)")
    if curves:
        ax.legend(loc="upper right", framealpha=0.85, edgecolor="black")
    return ax


def figure3(results: ResultsLike, trial: int = 0) -> Figure:
    """The paper's Figure 3: :func:`paths` of ``trial`` (left) and :func:`vibration` (right).

    Parameters
    ----------
    results : uibo.Results, dict or path
        A :class:`uibo.Results`, the dict :func:`uibo.run_experiment` returns, or the path of a
        results folder (read once).
    trial : int, default 0
        The trial of the paths panel.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure (16 × 6.5 inches, not registered with :mod:`matplotlib.pyplot`) whose
        axes are the paths panel (``fig.axes[0]``), the vibration panel (``fig.axes[1]``) and
        the colour bar of the paths panel.

    Raises
    ------
    ImportError
        matplotlib is not installed.
    ValueError, TypeError, FileNotFoundError, uibo.InvalidInputError
        As :func:`paths` and :func:`vibration` (a non-2-D domain has no paths panel: use
        :func:`vibration` alone).

    Examples
    --------
    >>> fig = uibo.plot.figure3(uibo.read_results("results/paper-sim"))   # doctest: +SKIP
    >>> fig.savefig("figure3.pdf")                                         # doctest: +SKIP
    """
    _matplotlib()
    from matplotlib.figure import Figure

    data = _data(results)  # a folder is read once for both panels
    fig = Figure(figsize=(16.0, 6.5), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=[1.0, 1.15])
    _paths(data, trial, left, None)
    _vibration(data, right, None)
    return fig
