"""Session-wide rules of the Python tests.

* Ray stays on this machine. Ray reads these variables when it is first imported (and every
  process it starts inherits them), so they are set here, before any test module imports it:
  ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` makes a local instance use 127.0.0.1 as its node
  address, so its servers listen on loopback only instead of the machine's network address,
  and ``RAY_USAGE_STATS_ENABLED=0`` stops it posting usage statistics to ray.io.
  ``test_distributed.py`` checks both.
* With ``CI`` set (non-empty), a skipped, xfailed or xpassed test fails the session: in CI
  every dependency is installed, so a test that did not run is a failure.
  ``test_conftest.py`` checks this.
"""

from __future__ import annotations

import os
import sys

import pytest

RAY_LOCAL_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_USAGE_STATS_ENABLED": "0",
}

if "ray" in sys.modules:  # pragma: no cover - a plugin imported Ray before this file
    raise RuntimeError(
        "ray was imported before python/tests/conftest.py could keep it on loopback; "
        f"set {' '.join(f'{k}={v}' for k, v in RAY_LOCAL_ENV.items())} in the environment"
    )
os.environ.update(RAY_LOCAL_ENV)

# Outcomes that mean a test did not run (or did not run as written).
NOT_RUN = ("skipped", "xfailed", "xpassed")


def _in_ci() -> bool:
    return bool(os.environ.get("CI"))


def _not_run(config: pytest.Config) -> list:
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None:
        return []
    return [(outcome, report) for outcome in NOT_RUN for report in reporter.stats.get(outcome, [])]


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    ok = (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED)
    if _in_ci() and _not_run(session.config) and exitstatus in ok:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    reports = _not_run(config)
    if not (_in_ci() and reports):
        return
    terminalreporter.section("tests that did not run (CI is set: this fails the session)", red=True)
    for outcome, report in reports:
        if getattr(report, "wasxfail", None) is not None:
            reason = report.wasxfail or "xfail"
        elif isinstance(report.longrepr, tuple):  # a skip: (file, line, "Skipped: reason")
            reason = report.longrepr[2]
        else:
            reason = str(report.longrepr)
        terminalreporter.write_line(f"{outcome.upper()} {report.nodeid}: {reason}", red=True)


@pytest.fixture(scope="session")
def rust_examples():
    """The folder of this checkout's built `uibo-io` examples (`write_sample_mcap`,
    `plan_json`); see rust_builds.py."""
    from rust_builds import examples_dir

    return examples_dir()
