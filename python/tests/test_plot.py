"""uibo.plot draws the paper's Figure 3 from the very numbers of the results: the curves are the
running mean of `vibration` per trial, then mean ± sample std over trials (recomputed here with
pandas); each path is the method's true_x/true_y of the trial; the heat map is the trial's
terrain at the cell centres (and that terrain is the one the run observed: its value at each
arrival is the `vibration` column); a results folder of `uibo run` and run_experiment's dict
for the same configuration and seed give the same figure."""

import io
import itertools
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (only to check that uibo.plot leaves it alone)
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import uibo  # noqa: E402
import uibo.plot  # noqa: E402
from test_planner_experiment import REPO, cli_command  # noqa: E402

SMALL = {"trials": 3, "iterations": 4, "seed": 11, "methods": ["bo-ducb", "uibo-ducb", "bo-es"]}


@pytest.fixture(scope="module")
def small():
    return uibo.run_experiment(**SMALL)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("plot") / "run"
    subprocess.run(
        [*cli_command(), "run", "--trials", str(SMALL["trials"]),
         "--iterations", str(SMALL["iterations"]), "--seed", str(SMALL["seed"]),
         "--methods", ",".join(SMALL["methods"]), "--format", "csv", "--out", str(out),
         "--quiet"],
        cwd=REPO, check=True, timeout=1800,
    )
    return out


def frame(res):
    return pd.DataFrame(res["iterations"])


def reference_curves(iterations: pd.DataFrame) -> dict:
    """Running mean per (method, trial) with pandas' expanding mean, then mean and std
    (ddof=1) over trials per (method, iteration)."""
    df = iterations.sort_values(["method", "trial", "iteration"], kind="stable").copy()
    df["so_far"] = df.groupby(["method", "trial"])["vibration"].transform(
        lambda s: s.expanding().mean()
    )
    stats = df.groupby(["method", "iteration"])["so_far"].agg(["mean", "std", "count"])
    return {m: stats.loc[m] for m in df["method"].unique()}


def test_the_curves_are_the_running_mean_then_mean_and_sample_std_over_trials(small):
    curves = uibo.plot.vibration_curves(small)
    assert list(curves) == SMALL["methods"]
    want = reference_curves(frame(small))
    for method, (mean, std) in curves.items():
        ref = want[method]
        assert (ref["count"] == SMALL["trials"]).all()
        assert mean.shape == std.shape == (SMALL["iterations"] + 1,)
        np.testing.assert_allclose(mean, ref["mean"].to_numpy(), rtol=1e-12, err_msg=method)
        np.testing.assert_allclose(std, ref["std"].to_numpy(), rtol=1e-10, err_msg=method)
        assert np.all(std > 0), method  # three different trials
    sub = uibo.plot.vibration_curves(small, methods=["bo-es", "bo-ducb"])
    assert list(sub) == ["bo-es", "bo-ducb"]
    np.testing.assert_array_equal(sub["bo-es"][0], curves["bo-es"][0])


def test_the_curves_by_hand_including_uneven_trials_and_a_single_trial():
    # a: trial 0 vibrations 1, 3 (running 1, 2); trial 1: 3, 5, 10 (running 3, 4, 6).
    # b: one trial (std 0, as summary.csv), out of iteration order in the columns.
    rows = [("a", 0, 0, 1.0), ("a", 0, 1, 3.0), ("a", 1, 0, 3.0), ("a", 1, 1, 5.0),
            ("a", 1, 2, 10.0), ("b", 0, 1, 4.0), ("b", 0, 0, 2.0)]
    method, trial, iteration, vib = zip(*rows)
    res = {
        "config": "trials = 2\n",
        "iterations": {"method": np.array(method), "trial": np.array(trial),
                       "iteration": np.array(iteration), "vibration": np.array(vib)},
    }
    curves = uibo.plot.vibration_curves(res)
    s = np.sqrt(2.0)
    np.testing.assert_allclose(curves["a"][0], [2.0, 3.0, 6.0], rtol=1e-15)
    np.testing.assert_allclose(curves["a"][1], [s, s, 0.0], rtol=1e-15)
    np.testing.assert_array_equal(curves["b"][0], [2.0, 3.0])
    np.testing.assert_array_equal(curves["b"][1], [0.0, 0.0])


def test_the_vibration_panel_draws_each_curve_and_its_band(small):
    ax = uibo.plot.vibration(small)
    assert isinstance(ax, Axes) and isinstance(ax.figure, Figure)
    curves = uibo.plot.vibration_curves(small)
    assert [line.get_label() for line in ax.lines] == [m.upper() for m in SMALL["methods"]]
    assert len(ax.collections) == len(SMALL["methods"])
    for line, band, (method, (mean, std)) in zip(ax.lines, ax.collections, curves.items()):
        np.testing.assert_array_equal(line.get_xdata(), np.arange(SMALL["iterations"] + 1))
        np.testing.assert_array_equal(line.get_ydata(), mean)
        # the band runs along mean + std and back along mean - std
        ys = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
        for edge in (mean + std, mean - std):
            assert np.all(np.min(np.abs(ys[:, None] - edge[None, :]), axis=0) < 1e-12), method
        assert np.isclose(ys.max(), (mean + std).max()) and np.isclose(ys.min(), (mean - std).min())
        assert matplotlib.colors.same_color(line.get_color(), band.get_facecolor()[0][:3])
    assert ax.get_xlabel() == "iteration"
    assert f"over {SMALL['trials']} trials" in ax.get_title()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == [m.upper() for m in SMALL["methods"]]


def true_path(iterations: pd.DataFrame, method: str, trial: int) -> pd.DataFrame:
    rows = iterations[(iterations["method"] == method) & (iterations["trial"] == trial)]
    return rows.sort_values("iteration")


def test_each_path_is_the_true_positions_of_its_method_in_that_trial(small):
    df = frame(small)
    ax = uibo.plot.paths(small, trial=1)
    # only the DUCB methods: bo-es is not drawn
    assert [line.get_label() for line in ax.lines] == ["BO-DUCB", "UIBO-DUCB"]
    for line, method in zip(ax.lines, ["bo-ducb", "uibo-ducb"]):
        want = true_path(df, method, 1)
        assert len(want) == SMALL["iterations"] + 1
        np.testing.assert_array_equal(line.get_xdata(), want["true_x"].to_numpy())
        np.testing.assert_array_equal(line.get_ydata(), want["true_y"].to_numpy())
        assert line.get_marker() == "o"  # a marker at every arrival
    # the start: one big X at iteration 0, common to the methods of the trial
    (start,) = ax.collections
    first = df[(df["trial"] == 1) & (df["iteration"] == 0)]
    assert first[["true_x", "true_y"]].drop_duplicates().shape[0] == 1
    np.testing.assert_array_equal(start.get_offsets(), first[["true_x", "true_y"]].to_numpy()[:1])
    assert start.get_label() == "start"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["BO-DUCB", "UIBO-DUCB", "start"]
    assert ax.get_title().startswith("Trial 1:")
    assert ax.get_xlim() == (0.0, 1.0) and ax.get_ylim() == (0.0, 1.0)
    # a colour bar next to the map
    assert len(ax.figure.axes) == 2 and ax.figure.axes[1].get_ylabel() == "true vibration"

    # chosen methods, in the given order; with no DUCB method every method is drawn
    ax = uibo.plot.paths(small, trial=2, methods=["bo-es", "bo-ducb"])
    assert [line.get_label() for line in ax.lines] == ["BO-ES", "BO-DUCB"]
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), true_path(df, "bo-es", 2)["true_x"])
    es_only = {**small, "iterations": {k: v[(df["method"] == "bo-es").to_numpy()]
                                       for k, v in small["iterations"].items()}}
    ax = uibo.plot.paths(es_only, trial=0)
    assert [line.get_label() for line in ax.lines] == ["BO-ES"]
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), true_path(df, "bo-es", 0)["true_y"])


def test_the_heat_map_is_the_trials_terrain_at_the_cell_centres(small):
    trial = 2
    ax = uibo.plot.paths(small, trial=trial)
    (image,) = ax.images
    drawn = np.asarray(image.get_array())
    assert drawn.shape == (60, 60)
    centres = [(i + 0.5) / 60 for i in range(60)]
    # row j is y, column i is x, with origin at the bottom left
    points = np.array([(x, y) for y, x in itertools.product(centres, centres)])
    want = uibo._uibo.terrain_values(small["config"], trial, points).reshape(60, 60)
    np.testing.assert_allclose(drawn, want, rtol=1e-14)
    assert image.origin == "lower" and tuple(image.get_extent()) == (0.0, 1.0, 0.0, 1.0)
    xs, ys, values = uibo.plot.terrain_grid(small, trial)
    np.testing.assert_allclose(xs, centres, rtol=1e-15)
    np.testing.assert_allclose(ys, centres, rtol=1e-15)
    np.testing.assert_array_equal(values, drawn)
    # the map is not flat, and other trials have other terrains
    assert np.ptp(values) > 0.5
    assert not np.allclose(uibo.plot.terrain_grid(small, 0)[2], values)
    # it is the terrain the run observed: in arrival mode `vibration` is f at the arrival
    df = frame(small)
    rows = df[df["trial"] == trial]
    at = uibo._uibo.terrain_values(small["config"], trial, rows[["true_x", "true_y"]].to_numpy())
    np.testing.assert_allclose(at, rows["vibration"].to_numpy(), rtol=1e-12)


def test_the_map_covers_the_configured_domain():
    config = {"seed": 2, "trials": 1, "iterations": 1, "methods": ["bo-ducb"],
              "domain": {"lower": [-1.0, 2.0], "upper": [3.0, 4.0]}}
    res = uibo.run_experiment(config)
    xs, ys, values = uibo.plot.terrain_grid(res, 0, cells=8)
    np.testing.assert_allclose(xs, -1.0 + 4.0 * (np.arange(8) + 0.5) / 8, rtol=1e-15)
    np.testing.assert_allclose(ys, 2.0 + 2.0 * (np.arange(8) + 0.5) / 8, rtol=1e-15)
    gx, gy = np.meshgrid(xs, ys)
    want = uibo._uibo.terrain_values(config, 0, np.column_stack([gx.ravel(), gy.ravel()]))
    np.testing.assert_allclose(values, want.reshape(8, 8), rtol=1e-14)
    ax = uibo.plot.paths(res)
    assert tuple(ax.images[0].get_extent()) == (-1.0, 3.0, 2.0, 4.0)
    assert ax.get_xlim() == (-1.0, 3.0) and ax.get_ylim() == (2.0, 4.0)


def figure_data(fig):
    """Everything figure3 draws, as numbers and text."""
    paths_ax, vibration_ax = fig.axes[0], fig.axes[1]
    return {
        "titles": [paths_ax.get_title(), vibration_ax.get_title()],
        "map": np.asarray(paths_ax.images[0].get_array()),
        "start": paths_ax.collections[0].get_offsets().data.tolist(),
        "paths": [(l.get_label(), l.get_xdata().tolist(), l.get_ydata().tolist())
                  for l in paths_ax.lines],
        "curves": [(l.get_label(), l.get_xdata().tolist(), l.get_ydata().tolist())
                   for l in vibration_ax.lines],
        "bands": [np.concatenate([p.vertices for p in c.get_paths()]).tolist()
                  for c in vibration_ax.collections],
    }


def test_a_results_folder_and_run_experiments_dict_give_the_same_figure(small, folder):
    assert (folder / "config.toml").read_text() == small["config"]
    fig = uibo.plot.figure3(small, trial=1)
    assert isinstance(fig, Figure) and len(fig.axes) == 3  # paths, vibration, colour bar
    ours = figure_data(fig)
    assert ours["titles"][0].startswith("Trial 1:") and "vibration" in ours["titles"][1]
    assert [p[0] for p in ours["paths"]] == ["BO-DUCB", "UIBO-DUCB"]
    assert [c[0] for c in ours["curves"]] == ["BO-DUCB", "UIBO-DUCB", "BO-ES"]
    for given in (folder, str(folder), uibo.read_results(folder),
                  uibo.read_results(folder, as_frame=False)):
        theirs = figure_data(uibo.plot.figure3(given, trial=1))
        for key, value in ours.items():
            np.testing.assert_array_equal(np.asarray(theirs[key], dtype=object),
                                          np.asarray(value, dtype=object), err_msg=key)
    a = uibo.plot.vibration_curves(folder)
    for method, (mean, std) in uibo.plot.vibration_curves(small).items():
        np.testing.assert_array_equal(a[method][0], mean)
        np.testing.assert_array_equal(a[method][1], std)
    png = io.BytesIO()
    fig.savefig(png, format="png")
    assert png.getvalue().startswith(b"\x89PNG\r\n\x1a\n")


def test_figures_are_not_pyplots_and_a_given_axes_is_drawn_on(small):
    before = plt.get_fignums()
    uibo.plot.figure3(small)
    uibo.plot.paths(small)
    uibo.plot.vibration(small)
    assert plt.get_fignums() == before
    fig = Figure()
    left, right = fig.subplots(1, 2)
    assert uibo.plot.vibration(small, ax=right, methods=["bo-es"]) is right
    assert [line.get_label() for line in right.lines] == ["BO-ES"]
    assert uibo.plot.paths(small, 0, ax=left) is left
    assert len(left.lines) == 2 and len(fig.axes) == 3
    assert plt.get_fignums() == before


def test_bad_input_is_a_typed_error(small, folder, tmp_path):
    with pytest.raises(ValueError, match=r"trial 3 is not in the results \(trials there: 0, 1, 2\)"):
        uibo.plot.paths(small, trial=3)
    with pytest.raises(ValueError, match="trial 3"):
        uibo.plot.figure3(small, trial=3)
    with pytest.raises(ValueError, match="trial 7 is out of range"):
        uibo.plot.terrain_grid(small, trial=7)
    with pytest.raises(ValueError, match="trial -1"):
        uibo.plot.paths(small, trial=-1)
    with pytest.raises(TypeError, match="trial must be an integer"):
        uibo.plot.paths(small, trial="0")
    with pytest.raises(ValueError, match="'ubo-es' is not in the results"):
        uibo.plot.vibration(small, methods=["ubo-es"])
    with pytest.raises(ValueError, match="'ubo-es' is not in the results"):
        uibo.plot.paths(small, methods=["bo-ducb", "ubo-es"])
    with pytest.raises(TypeError, match="results must be"):
        uibo.plot.vibration(42)
    with pytest.raises(ValueError, match="'iterations' and 'config'"):
        uibo.plot.vibration({"summary": small["summary"]})
    with pytest.raises(ValueError, match="cells must be at least 1"):
        uibo.plot.terrain_grid(small, 0, cells=0)
    # a folder without iterations.csv (an MCAP-only run): read_results' error
    mcap_only = tmp_path / "mcap-only"
    mcap_only.mkdir()
    for name in ("config.toml", "summary.csv"):
        (mcap_only / name).write_text((folder / name).read_text())
    with pytest.raises(FileNotFoundError) as want:
        uibo.read_results(mcap_only)
    for draw in (uibo.plot.paths, uibo.plot.vibration, uibo.plot.figure3,
                 uibo.plot.vibration_curves):
        with pytest.raises(FileNotFoundError) as got:
            draw(mcap_only)
        assert str(got.value) == str(want.value) and "iterations.csv" in str(got.value)
    with pytest.raises(FileNotFoundError, match="config.toml"):
        uibo.plot.figure3(tmp_path / "nothing")


def test_a_domain_that_is_not_2d_has_no_paths_panel_but_a_vibration_panel():
    config = {"domain": {"lower": [0.0], "upper": [1.0]}}
    res = uibo.run_experiment(config, trials=2, iterations=2, seed=1, methods=["bo-ducb"])
    for draw in (uibo.plot.paths, uibo.plot.figure3, uibo.plot.terrain_grid):
        with pytest.raises(ValueError, match="2-D domain; this one has 1 dimensions"):
            draw(res)
    ax = uibo.plot.vibration(res)
    np.testing.assert_array_equal(ax.lines[0].get_ydata(),
                                  reference_curves(frame(res))["bo-ducb"]["mean"].to_numpy())


def test_without_matplotlib_drawing_is_an_import_error_and_the_data_still_works(
    small, monkeypatch
):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    for draw in (uibo.plot.paths, uibo.plot.vibration, uibo.plot.figure3):
        with pytest.raises(ImportError, match=r"^uibo\.plot needs matplotlib: pip install "
                                              r"matplotlib$") as err:
            draw(small)
        assert isinstance(err.value.__cause__, ImportError)
    assert list(uibo.plot.vibration_curves(small)) == SMALL["methods"]
    assert uibo.plot.terrain_grid(small, 0, cells=4)[2].shape == (4, 4)


def test_without_pandas_a_folder_is_read_as_numpy_columns(small, folder, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError):
        uibo.read_results(folder)  # as_frame=True needs pandas
    fig = uibo.plot.figure3(folder)
    assert [line.get_label() for line in fig.axes[0].lines] == ["BO-DUCB", "UIBO-DUCB"]
    np.testing.assert_array_equal(uibo.plot.vibration_curves(folder)["bo-es"][0],
                                  uibo.plot.vibration_curves(small)["bo-es"][0])
