#!/usr/bin/env python3
"""Fails when maturin's build of `uibo-py` would resolve other features of a dependency than
`cargo test --workspace` does (apart from pyo3's `extension-module`).

A dependency with other features is compiled again, and with it everything above it: a
difference in `serde` or `bitflags` recompiles faer, gemm and nalgebra (minutes on 2 cores).
The fix is to name the missing features in crates/uibo-py/Cargo.toml (see the comment there);
this script prints which.

Usage: scripts/check-feature-sets.py
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# pyo3's extension-module changes only the pyo3 crates (and numpy, uibo-py above them).
ALLOWED = {"pyo3", "pyo3-ffi", "pyo3-build-config", "pyo3-macros", "pyo3-macros-backend"}


def features(*args: str) -> dict[str, set[str]]:
    out = subprocess.run(
        ["cargo", "tree", "-f", "{p}|{f}", "--prefix", "none", *args],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout
    table: dict[str, set[str]] = {}
    for line in out.splitlines():
        line = line.replace(" (*)", "").strip()
        if "|" not in line:
            continue
        package, names = line.split("|", 1)
        table.setdefault(package, set()).update(n for n in names.split(",") if n)
    return table


def main() -> int:
    tests = features("--workspace", "-e", "normal,build,dev")
    maturin = features("-p", "uibo-py", "-e", "normal,build", "-F", "uibo-py/extension-module")
    problems = []
    for package, names in sorted(maturin.items()):
        name = package.split()[0]
        if name.startswith("uibo") or name in ALLOWED:
            continue
        if names != tests.get(package, set()):
            missing = sorted(tests.get(package, set()) - names)
            extra = sorted(names - tests.get(package, set()))
            problems.append(f"  {package}: maturin lacks {missing}, has extra {extra}")
    if problems:
        print("maturin's build of uibo-py resolves other dependency features than the tests;")
        print("name the missing ones in crates/uibo-py/Cargo.toml:")
        print("\n".join(problems))
        return 1
    print("uibo-py's maturin build shares the tests' dependency features")
    return 0


if __name__ == "__main__":
    sys.exit(main())
