"""`uibo.field`: the field pipeline from Python against the `uibo` command and by hand.

* `replay` of a bag written by the third-party `rosbags` package returns exactly (bit for bit)
  what `uibo replay` writes to its CSV files, and with `out=` writes the same bytes.
* `VibrationEstimator` posts the RMS values computed here by hand.
* `simulate_bag` writes the same bytes as `uibo simulate-bag`.
"""

from __future__ import annotations

import csv
import math
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uibo
from test_ros2_replay import (  # the rosbags bag and the CLI runner of the CLI's replay tests
    G,
    RATE,
    WINDOW,
    accel,
    expected_estimates,
    uibo_cli,
    write_bag,
)


def read_csv_exact(path: Path) -> dict[str, list]:
    """Columns of a uibo CSV file; numbers parsed from their shortest round-trip text, so equal
    floats are equal bits."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[str, list] = {k: [] for k in rows[0]}
    for row in rows:
        for k, v in row.items():
            try:
                out[k].append(float(v))
            except ValueError:
                out[k].append(v)
    return out


@pytest.fixture(scope="module")
def field_bag(tmp_path_factory) -> tuple[Path, Path]:
    """A simulated bag (one lane) and its validation CSV, written by the CLI."""
    d = tmp_path_factory.mktemp("field")
    bag, validation = d / "sim.mcap", d / "validation.csv"
    uibo_cli("simulate-bag", "--out", str(bag), "--lanes", "1", "--single-pass",
             "--validation", str(validation), capture_output=True)
    return bag, validation


def test_replay_equals_the_cli_csvs_bit_for_bit_and_writes_the_same_files(field_bag, tmp_path):
    bag, validation = field_bag
    cli_out = tmp_path / "cli"
    uibo_cli("replay", str(bag), "--imu-topic", "/imu/data", "--pose-topic",
             "/odometry/filtered", "--validation", str(validation), "--grid", "20",
             "--learn-max", "150", "--restarts", "1", "--out", str(cli_out), "--quiet")
    lines: list[str] = []
    py_out = tmp_path / "py"
    r = uibo.field.replay(bag, "/imu/data", "/odometry/filtered", validation=validation,
                          grid=20, learn_max=150, restarts=1, out=py_out,
                          progress=lines.append)
    assert isinstance(r.observations, pd.DataFrame) and isinstance(r.map, pd.DataFrame)
    for name, table in [("observations.csv", r.observations), ("map.csv", r.map),
                        ("validation.csv", r.validation)]:
        expected = read_csv_exact(cli_out / name)
        assert list(table.columns) == list(expected), name
        for column, values in expected.items():
            got = table[column].tolist()
            assert got == values, (name, column)  # exact: same floats, same strings
    # ... and the files written with out= are byte-identical to the CLI's.
    for name in ["observations.csv", "map.csv", "validation.csv", "map.mcap"]:
        assert (py_out / name).read_bytes() == (cli_out / name).read_bytes(), name
    assert len(r.map) == 20 * 20 and r.stats["poses"] > 0 and r.stats["skipped"] == 0
    assert r.stats["imu_messages"] > len(r.observations) > 10
    assert any(line.startswith("read ") for line in lines) and len(lines) >= 3
    # The models are fitted GPs whose posterior is the map.
    unc = r.models["uncertain"]
    assert unc.is_fitted and unc.n_samples == len(r.observations)
    assert unc.optimization_report is not None
    cells = r.map[["x", "y"]].to_numpy()
    mean, std = unc.predict(cells, return_std=True)
    np.testing.assert_allclose(mean, r.map["uncertain_mean"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(std, r.map["uncertain_std"], rtol=1e-12, atol=1e-12)


def test_replay_above_sparse_above_learns_sparse_gps_on_every_observation(field_bag, tmp_path):
    """Above ``sparse_above`` both maps are sparse GPs learnt on all the observations (not a
    subsample), on a grid that tracks the learnt lengthscale, and the CLI writes the same
    files; the maps are as good as the exact GPs' on the validation set."""
    bag, validation = field_bag
    common = dict(validation=validation, grid=20, learn_max=50, restarts=0)
    exact = uibo.field.replay(bag, "/imu/data", "/odometry/filtered", **common)
    lines: list[str] = []
    sparse = uibo.field.replay(bag, "/imu/data", "/odometry/filtered", sparse_above=0,
                               out=tmp_path / "py", progress=lines.append, **common)
    n = len(sparse.observations)
    assert n == len(exact.observations) > 50  # the exact GPs learn on 50 of them
    for name in ("uncertain", "standard"):
        model = sparse.models[name]
        assert isinstance(model, uibo.SparseGaussianProcess)
        assert isinstance(exact.models[name], uibo.GaussianProcess)
        assert model.n_samples == n and model.input_model == "expected-kernel"
        report = model.optimization_report
        assert report is not None and report["evaluations"] > 1
        # The grid tracks the learnt lengthscale: spacing ≤ 0.6 × the grid's lengthscale, and
        # the learnt one is at least 0.8 of that (or the grid is rebuilt).
        Z = model.inducing_points
        for q in range(2):
            axis = np.unique(Z[:, q])
            assert np.max(np.diff(axis)) <= 0.6 / 0.8 * model.lengthscale[q] + 1e-9
        cells = sparse.map[["x", "y"]].to_numpy()
        mean, std = model.predict(cells, return_std=True)
        np.testing.assert_allclose(mean, sparse.map[f"{name}_mean"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(std, sparse.map[f"{name}_std"], rtol=1e-12, atol=1e-12)
    assert any("sparse GP on all" in line for line in lines)
    rmse = dict(zip(exact.validation["model"], exact.validation["rmse"]))
    for model, value in zip(sparse.validation["model"], sparse.validation["rmse"]):
        assert value < 1.25 * rmse[model], (model, value, rmse[model])
    cli_out = tmp_path / "cli"
    uibo_cli("replay", str(bag), "--imu-topic", "/imu/data", "--pose-topic",
             "/odometry/filtered", "--validation", str(validation), "--grid", "20",
             "--learn-max", "150", "--restarts", "0", "--sparse-above", "0", "--out",
             str(cli_out), "--quiet")
    for name in ["observations.csv", "map.csv", "validation.csv"]:
        assert (tmp_path / "py" / name).read_bytes() == (cli_out / name).read_bytes(), name


def test_replay_of_a_rosbags_bag_equals_the_cli_csvs_bit_for_bit(tmp_path):
    write_bag(tmp_path / "bag")  # written by the third-party rosbags package
    (mcap_file,) = sorted((tmp_path / "bag").glob("*.mcap"))
    uibo_cli("replay", str(mcap_file), "--imu-topic", "/imu", "--pose-topic", "/odom",
             "--window", str(WINDOW), "--rate-hz", str(RATE), "--out", str(tmp_path / "cli"),
             "--quiet")
    r = uibo.field.replay(mcap_file, "/imu", "/odom", window=WINDOW, rate_hz=RATE,
                          as_frame=False)
    assert isinstance(r.observations["t"], np.ndarray) and r.validation is None
    for name, table in [("observations.csv", r.observations), ("map.csv", r.map)]:
        expected = read_csv_exact(tmp_path / "cli" / name)
        assert list(table) == list(expected), name
        for column, values in expected.items():
            assert table[column].tolist() == values, (name, column)
    # ... and both are the hand-computed RMS values.
    expected = expected_estimates()
    assert len(r.observations["t"]) == len(expected) == 20
    np.testing.assert_allclose(r.observations["vibration"], [v for _, v in expected],
                               rtol=1e-12)


def test_replay_errors_are_typed(tmp_path, field_bag):
    bag, _ = field_bag
    with pytest.raises(FileNotFoundError) as e:
        uibo.field.replay(tmp_path / "missing.mcap", "/imu/data", "/odometry/filtered")
    assert e.value.filename == str(tmp_path / "missing.mcap")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])
    with pytest.raises(uibo.UiboError):
        uibo.field.replay(truncated, "/imu/data", "/odometry/filtered")
    with pytest.raises(uibo.InvalidInputError, match="pose-topic"):
        uibo.field.replay(bag, "/imu/data", "/imu/data")
    with pytest.raises(uibo.InvalidInputError, match="pose type"):
        uibo.field.replay(bag, "/imu/data", "/odometry/filtered", pose_type="twist")  # type: ignore[arg-type]
    with pytest.raises(uibo.InvalidInputError, match="window"):
        uibo.field.replay(bag, "/imu/data", "/odometry/filtered", window=-1)

    def boom(line: str) -> None:
        raise KeyError("stop")

    with pytest.raises(KeyError, match="stop"):
        uibo.field.replay(bag, "/imu/data", "/odometry/filtered", grid=5, learn_max=20,
                          restarts=0, progress=boom)


def test_replay_releases_the_gil(field_bag):
    bag, _ = field_bag
    ticks = 0
    done = threading.Event()

    def tick():
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            done.wait(0.001)

    t = threading.Thread(target=tick)
    t.start()
    try:
        uibo.field.replay(bag, "/imu/data", "/odometry/filtered", grid=10, learn_max=40,
                          restarts=0)
    finally:
        done.set()
        t.join()
    assert ticks > 20


def test_vibration_estimator_posts_the_hand_computed_rms():
    est = uibo.field.VibrationEstimator(window=WINDOW, rate_hz=RATE)
    n = 1000
    t = np.arange(n) / 100.0
    a = np.array([G + accel(k) for k in range(n)])
    speed = np.where((t > 3.0) & (t < 4.0), 0.1, 0.5)  # a slow stretch posts nothing
    times, values = est.push_many(t, a, speed)
    expected = []
    last = None
    for k in range(WINDOW - 1, n):
        if not 0.4 <= speed[k] <= 0.7:
            continue
        if last is not None and t[k] - last < 1.0 / RATE - 1e-9:
            continue
        last = t[k]
        window = [accel(j) for j in range(k - WINDOW + 1, k + 1)]
        expected.append((t[k], math.sqrt(sum(x * x for x in window) / WINDOW)))
    assert len(expected) > 10
    np.testing.assert_array_equal(times, [e[0] for e in expected])
    np.testing.assert_allclose(values, [e[1] for e in expected], rtol=1e-12)
    # One at a time gives the same as push_many.
    one = uibo.field.VibrationEstimator(window=WINDOW, rate_hz=RATE)
    posted = [(tk, v) for tk, ak, sk in zip(t, a, speed) if (v := one.push(tk, ak, sk)) is not None]
    assert [p[1] for p in posted] == values.tolist()
    est.reset()
    assert est.push(0.0, G, 0.5) is None  # the window is empty again
    assert "window=10" in repr(est)


def test_vibration_estimator_rejects_bad_input_and_stays_unchanged():
    with pytest.raises(uibo.InvalidInputError, match="window"):
        uibo.field.VibrationEstimator(window=0)
    with pytest.raises(uibo.InvalidInputError, match="rate_hz"):
        uibo.field.VibrationEstimator(rate_hz=math.nan)
    with pytest.raises(uibo.InvalidInputError, match="max_speed"):
        uibo.field.VibrationEstimator(min_speed=1.0, max_speed=0.5)
    est = uibo.field.VibrationEstimator(window=2)
    with pytest.raises(uibo.InvalidInputError, match="accel_z must be finite, got NaN at index 1"):
        est.push_many([0.0, 0.1], [G, math.nan], 0.5)
    with pytest.raises(uibo.ShapeError):
        est.push_many([0.0, 0.1], [G], 0.5)
    with pytest.raises(uibo.ShapeError):
        est.push_many([0.0, 0.1], [G, G], [0.5, 0.5, 0.5])
    with pytest.raises(uibo.InvalidInputError, match="t must be finite"):
        est.push(math.inf, G, 0.5)
    # nothing was fed: the first sample does not fill the window of 2
    assert est.push(0.0, G + 1.0, 0.5) is None
    assert est.push(0.1, G - 1.0, 0.5) == pytest.approx(1.0)


def test_simulate_bag_writes_the_cli_bytes(tmp_path):
    cli = tmp_path / "cli.mcap"
    uibo_cli("simulate-bag", "--out", str(cli), "--lanes", "1", "--single-pass",
             "--validation", str(tmp_path / "cli.csv"), capture_output=True)
    info = uibo.field.simulate_bag(tmp_path / "py.mcap", lanes=1, single_pass=True,
                                   validation=tmp_path / "py.csv")
    assert (tmp_path / "py.mcap").read_bytes() == cli.read_bytes()
    assert (tmp_path / "py.csv").read_bytes() == (tmp_path / "cli.csv").read_bytes()
    # one 30 m lane at 0.55 m/s (the embedded field-bag.toml): 54.5 s, IMU at 200 Hz
    assert info["imu_messages"] == 10910 and info["odometry_messages"] == 1091
    assert info["length"] == pytest.approx(30.0, rel=1e-3)
    with pytest.raises(uibo.InvalidInputError, match="lanes"):
        uibo.field.simulate_bag(tmp_path / "x.mcap", lanes=0)
    with pytest.raises(uibo.UiboError, match="2-D"):
        uibo.field.simulate_bag(tmp_path / "x.mcap", config={"domain": {"lower": [0.0],
                                                                       "upper": [1.0]}})
