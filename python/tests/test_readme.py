"""The README's Python quick start runs as written."""

import os
import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[2] / "README.md"


def test_readme_python_quick_start_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert blocks, "no python block in the README"
    # The sweep block starts Ray in this process: conftest.py's variables keep it on loopback.
    assert os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER") == "0"
    assert os.environ.get("RAY_USAGE_STATS_ENABLED") == "0"
    for code in blocks:
        exec(compile(code, str(README), "exec"), {})
    assert "rmse_mean" in capsys.readouterr().out
