"""conftest.py's CI rule: with CI set, a test that skips or xfails fails the session.

Each case runs pytest in a subprocess on a throwaway test file, with this folder's conftest.py
copied next to it, and checks the exit status and the report.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

CONFTEST = Path(__file__).with_name("conftest.py")

CASES = {
    "skip": """
        import pytest

        def test_skips():
            pytest.skip("no widget installed")
    """,
    "importorskip": """
        import pytest

        def test_needs_a_missing_package():
            pytest.importorskip("uibo_no_such_package_for_the_ci_rule")
    """,
    "module_skip": """
        import pytest

        pytest.importorskip("uibo_no_such_package_for_the_ci_rule")

        def test_never_collected():
            pass
    """,
    "xfail": """
        import pytest

        @pytest.mark.xfail(reason="known bug 12")
        def test_known_bug():
            assert False
    """,
    "xpass": """
        import pytest

        @pytest.mark.xfail(reason="fixed since")
        def test_fixed_bug():
            pass
    """,
    "pass": """
        def test_runs_too():
            pass
    """,
    "fail": """
        import pytest

        def test_fails():
            assert False

        def test_skips():
            pytest.skip("no widget installed")
    """,
}


def run_pytest(tmp_path: Path, case: str, ci: str | None) -> subprocess.CompletedProcess:
    shutil.copy(CONFTEST, tmp_path / "conftest.py")
    (tmp_path / f"test_{case}.py").write_text(textwrap.dedent(CASES[case]))
    # Every session also holds a test that runs, so "no tests ran" is never the outcome.
    (tmp_path / "test_runs.py").write_text("def test_runs():\n    pass\n")
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci is not None:
        env["CI"] = ci
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-c",
         str(tmp_path / "pytest.ini"), str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )


@pytest.mark.parametrize("case", ["skip", "importorskip", "module_skip", "xfail", "xpass"])
def test_with_ci_set_a_test_that_did_not_run_fails_the_session_and_is_named(tmp_path, case):
    result = run_pytest(tmp_path, case, ci="1")
    assert result.returncode == pytest.ExitCode.TESTS_FAILED, result.stdout + result.stderr
    assert "CI is set: this fails the session" in result.stdout
    assert "1 passed" in result.stdout
    named = {
        "skip": "SKIPPED test_skip.py::test_skips: Skipped: no widget installed",
        "importorskip": "SKIPPED test_importorskip.py::test_needs_a_missing_package: "
        "Skipped: could not import 'uibo_no_such_package_for_the_ci_rule'",
        "module_skip": "SKIPPED test_module_skip.py: Skipped: could not import "
        "'uibo_no_such_package_for_the_ci_rule'",
        "xfail": "XFAILED test_xfail.py::test_known_bug: known bug 12",
        "xpass": "XPASSED test_xpass.py::test_fixed_bug: fixed since",
    }[case]
    assert named in result.stdout, result.stdout


@pytest.mark.parametrize("case", ["skip", "importorskip", "module_skip", "xfail", "xpass"])
@pytest.mark.parametrize("ci", [None, ""])
def test_without_ci_a_skip_or_xfail_leaves_the_session_green(tmp_path, case, ci):
    result = run_pytest(tmp_path, case, ci=ci)
    assert result.returncode == pytest.ExitCode.OK, result.stdout + result.stderr
    assert "CI is set" not in result.stdout and "1 passed" in result.stdout


def test_with_ci_set_a_session_where_everything_ran_passes(tmp_path):
    result = run_pytest(tmp_path, "pass", ci="1")
    assert result.returncode == pytest.ExitCode.OK, result.stdout + result.stderr
    assert "2 passed" in result.stdout and "CI is set" not in result.stdout


def test_with_ci_set_a_failure_keeps_its_exit_status_and_the_skip_is_still_named(tmp_path):
    result = run_pytest(tmp_path, "fail", ci="1")
    assert result.returncode == pytest.ExitCode.TESTS_FAILED, result.stdout + result.stderr
    assert "1 failed" in result.stdout
    assert "SKIPPED test_fail.py::test_skips" in result.stdout


def test_the_conftest_keeps_ray_on_loopback_in_this_process_and_its_children():
    assert os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] == "0"
    assert os.environ["RAY_USAGE_STATS_ENABLED"] == "0"
    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.environ['RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER'],"
         " os.environ['RAY_USAGE_STATS_ENABLED'])"],
        capture_output=True, text=True, check=True,
    )
    assert child.stdout.split() == ["0", "0"]
