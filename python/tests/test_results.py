"""uibo.read_results reads `uibo run`'s folders back: the tables equal run_experiment's columns
for the same configuration and seed (the CSV numbers round-trip exactly), and a folder that is
not one is a typed error naming the file."""

import subprocess

import numpy as np
import pandas as pd  # installed by requirements-test.txt: the default tables are DataFrames
import pytest

import uibo
from test_planner_experiment import REPO, cli_command

SMALL = {"trials": 2, "iterations": 3, "methods": ["bo-ducb", "uibo-es"]}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("results") / "run"
    subprocess.run(
        [*cli_command(), "run", "--trials", "2", "--iterations", "3", "--seed", "5",
         "--methods", "bo-ducb,uibo-es", "--format", "csv,mcap", "--out", str(out), "--quiet"],
        cwd=REPO, check=True, timeout=1800,
    )
    return out


def test_the_tables_equal_run_experiments_columns_bit_for_bit(folder):
    ours = uibo.run_experiment(**SMALL, seed=5)
    res = uibo.read_results(folder, as_frame=False)
    assert res.config_toml == ours["config"]
    assert res.config["seed"] == 5 and res.config["methods"] == SMALL["methods"]
    assert list(res.summary) == list(ours["summary"])
    for key, column in ours["summary"].items():
        np.testing.assert_array_equal(res.summary[key], column, err_msg=key)
    assert set(res.iterations) <= set(ours["iterations"])
    for key, column in res.iterations.items():
        np.testing.assert_array_equal(column, ours["iterations"][key], err_msg=key)
    assert res.iterations["trial"].dtype == np.int64
    assert res.iterations["vibration"].dtype == np.float64
    names = [(p.parent.name, p.name) for p in res.mcap]
    assert names == [(m, f"trial-{t}.mcap") for m in ["bo-ducb", "uibo-es"] for t in (0, 1)]


def test_by_default_the_tables_are_dataframes(folder):
    res = uibo.read_results(str(folder))
    assert isinstance(res.summary, pd.DataFrame) and isinstance(res.iterations, pd.DataFrame)
    assert list(res.summary["method"]) == ["bo-ducb", "uibo-es"]
    assert res.summary["trials"].tolist() == [2, 2]
    # 2 methods × 2 trials × (start + 3 iterations)
    assert len(res.iterations) == 16
    assert res.iterations.groupby(["method", "trial"]).size().tolist() == [4, 4, 4, 4]


def test_what_is_not_a_results_folder_is_a_typed_error_naming_the_file(folder, tmp_path):
    with pytest.raises(FileNotFoundError) as missing:
        uibo.read_results(tmp_path / "nothing")
    assert missing.value.filename == str(tmp_path / "nothing" / "config.toml")
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError):
        uibo.read_results(tmp_path / "file")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.toml").write_text((folder / "config.toml").read_text())
    summary = (folder / "summary.csv").read_text().splitlines()
    (broken / "summary.csv").write_text("\n".join(["method,trials,rmse"] + summary[1:]) + "\n")
    (broken / "iterations.csv").write_text((folder / "iterations.csv").read_text())
    with pytest.raises(uibo.InvalidInputError, match=r"summary\.csv line 1: unexpected header"):
        uibo.read_results(broken)
    (broken / "summary.csv").write_text((folder / "summary.csv").read_text())
    rows = (folder / "iterations.csv").read_text().splitlines()
    rows[3] = rows[3].rsplit(",", 1)[0]
    (broken / "iterations.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(uibo.InvalidInputError, match=r"iterations\.csv line 4: .* fields"):
        uibo.read_results(broken)
    rows = (folder / "iterations.csv").read_text().splitlines()
    rows[2] = rows[2].replace(",", ",x", 1)
    (broken / "iterations.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(uibo.InvalidInputError, match="column trial"):
        uibo.read_results(broken)
    (broken / "iterations.csv").unlink()
    with pytest.raises(FileNotFoundError, match="--format csv"):
        uibo.read_results(broken)
