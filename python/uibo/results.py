"""Results folders of ``uibo run`` (and ``uibo.distributed.run_sweep``) read back as tables.

>>> res = uibo.read_results("results/paper-sim")          # doctest: +SKIP
>>> res.summary.sort_values("rmse_mean")                   # doctest: +SKIP

The columns are those of ``summary.csv`` and ``iterations.csv`` (docs/outputs.md) and of
:func:`uibo.run_experiment`'s ``summary`` and ``iterations``: ``method`` as text, ``trial``,
``iteration`` and ``trials`` as integers, every other column as ``float64``. With
``as_frame=True`` (the default) each table is a :class:`pandas.DataFrame` (pandas is an optional
dependency); with ``as_frame=False`` a dict of equal-length numpy arrays.
"""

from __future__ import annotations

import csv
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._uibo import _SUMMARY_HEADER, InvalidInputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["Results", "read_results"]

_INTEGER = {"trial", "iteration", "trials"}
_TEXT = {"method"}


@dataclass(frozen=True)
class Results:
    """A results folder read by :func:`read_results`.

    The fields are the folder's files; the tables have the columns of ``summary.csv`` and
    ``iterations.csv`` (``docs/outputs.md``), as :class:`pandas.DataFrame` or as dicts of numpy
    arrays.

    Attributes
    ----------
    path : pathlib.Path
        The folder.
    config : dict
        ``config.toml``, the resolved configuration of the run.
    config_toml : str
        The same as text (what :func:`uibo.run_experiment` returns as ``config``).
    summary : pandas.DataFrame or dict of numpy.ndarray
        ``summary.csv``: one row per method, mean and sample std over trials.
    iterations : pandas.DataFrame or dict of numpy.ndarray
        ``iterations.csv``: one row per (method, trial, iteration).
    mcap : list of pathlib.Path
        The per-trial MCAP files (``mcap/<method>/trial-<k>.mcap``), sorted.

    See Also
    --------
    read_results : Reads a folder.
    uibo.plot.figure3 : Draws the paper's Figure 3 from it.

    Examples
    --------
    >>> res = uibo.read_results("results/paper-sim")                  # doctest: +SKIP
    >>> res.summary[["method", "rmse_mean", "rmse_std"]]               # doctest: +SKIP
    >>> len(res.mcap)                                                  # doctest: +SKIP
    """

    path: Path
    config: dict[str, Any]
    config_toml: str
    summary: Any
    iterations: Any
    mcap: list[Path] = field(default_factory=list)


def _table(path: Path, expected: list[str] | None, as_frame: bool) -> Any:
    try:
        handle = open(path, newline="")
    except FileNotFoundError as err:
        raise FileNotFoundError(
            err.errno, f"{path} is missing (was the run made with --format csv?)", str(path)
        ) from None
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise InvalidInputError(f"{path} line 1: empty file, expected a header")
        if expected is not None and header != expected:
            raise InvalidInputError(
                f"{path} line 1: unexpected header {header!r}; expected {expected!r}"
            )
        if len(set(header)) != len(header) or "method" not in header:
            raise InvalidInputError(f"{path} line 1: not a uibo results header: {header!r}")
        columns: dict[str, list[str]] = {name: [] for name in header}
        for line, row in enumerate(reader, start=2):
            if len(row) != len(header):
                raise InvalidInputError(
                    f"{path} line {line}: {len(row)} fields, the header has {len(header)}"
                )
            for name, text in zip(header, row):
                columns[name].append(text)
    out: dict[str, np.ndarray] = {}
    for name, texts in columns.items():
        try:
            if name in _TEXT:
                out[name] = np.asarray(texts, dtype=str)
            elif name in _INTEGER:
                out[name] = np.asarray([int(t) for t in texts], dtype=np.int64)
            else:
                out[name] = np.asarray([float(t) for t in texts], dtype=np.float64)
        except ValueError as err:
            raise InvalidInputError(f"{path}, column {name}: {err}") from None
    if not as_frame:
        return out
    try:
        import pandas as pd  # type: ignore[import-untyped]
    except ImportError as err:
        raise ImportError(
            "read_results(as_frame=True) needs pandas: pip install pandas, "
            "or pass as_frame=False for dicts of numpy arrays"
        ) from err
    return pd.DataFrame(out)


def read_results(path: str | os.PathLike[str], *, as_frame: bool = True) -> Results:
    """Reads a results folder of ``uibo run`` (or of a sweep's grid point).

    Parameters
    ----------
    path : str or os.PathLike
        The folder (``--out`` of ``uibo run``).
    as_frame : bool, default True
        Tables as :class:`pandas.DataFrame` (needs pandas) or, if False, as dicts of numpy
        arrays like :func:`uibo.run_experiment` returns.

    Returns
    -------
    Results
        ``config``, ``summary``, ``iterations`` and the MCAP files of the folder.

    Raises
    ------
    FileNotFoundError
        The folder, its ``config.toml`` or a CSV file does not exist (a run made with
        ``--format mcap`` only has no CSV files).
    NotADirectoryError
        ``path`` is a file.
    uibo.InvalidInputError
        A file is not what ``uibo run`` writes (header, field count, numbers), naming file and
        line.

    See Also
    --------
    Results : What it returns.
    uibo.run_experiment : The same tables, computed in the process.

    Examples
    --------
    >>> res = uibo.read_results("results/paper-sim")                  # doctest: +SKIP
    >>> res.summary.sort_values("rmse_mean")                           # doctest: +SKIP
    >>> cols = uibo.read_results("results/paper-sim", as_frame=False).summary  # doctest: +SKIP
    """
    folder = Path(path)
    if folder.is_file():
        raise NotADirectoryError(20, f"{folder} is a file, expected a results folder", str(folder))
    config_path = folder / "config.toml"
    try:
        config_toml = config_path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(
            2, f"{config_path} is missing: {folder} is not a results folder", str(config_path)
        ) from None
    try:
        config = tomllib.loads(config_toml)
    except tomllib.TOMLDecodeError as err:
        raise InvalidInputError(f"{config_path}: {err}") from None
    summary = _table(folder / "summary.csv", _SUMMARY_HEADER, as_frame)
    iterations = _table(folder / "iterations.csv", None, as_frame)
    mcap = sorted((folder / "mcap").glob("*/trial-*.mcap"))
    return Results(folder, config, config_toml, summary, iterations, mcap)
