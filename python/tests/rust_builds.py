"""The Rust programs the Python tests compare against: this checkout's `uibo` and `uibo-node`
binaries and the `uibo-io` examples (`write_sample_mcap`, `plan_json`).

They come from `cargo test --workspace --no-run`, the build `make test` has already done by the
time the Python tests run (so it is a no-op there): it links the `uibo` binary and the examples
with the same dependency features as the Rust tests. Building them any other way (`cargo run -p
uibo-cli`, `cargo build -p ...`) resolves other features and compiles the numerical crates
again, minutes on 2 cores. `UIBO_BIN` overrides the binary (it must be an executable).
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=None)
def _debug_dir() -> Path:
    if shutil.which("cargo") is None:
        pytest.fail("cargo is needed to build the uibo binary and the Rust examples")
    subprocess.run(["cargo", "test", "-q", "--workspace", "--no-run"], cwd=REPO, check=True,
                   timeout=3600, capture_output=True)
    metadata = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps"],
        cwd=REPO, check=True, capture_output=True, text=True, timeout=600,
    )
    return Path(json.loads(metadata.stdout)["target_directory"]) / "debug"


def uibo_command() -> list[str]:
    """The `uibo` CLI to run: `UIBO_BIN` if set, else this checkout's, built as above."""
    given = os.environ.get("UIBO_BIN")
    if given:
        if not os.access(given, os.X_OK):
            pytest.fail(f"UIBO_BIN={given} is not an executable file")
        return [given]
    return [str(_debug_dir() / "uibo")]


def node_command() -> list[str]:
    """This checkout's `uibo-node` binary (crates/uibo-node), built as above."""
    return [str(_debug_dir() / "uibo-node")]


def examples_dir() -> Path:
    """The folder of the built `uibo-io` examples."""
    return _debug_dir() / "examples"
