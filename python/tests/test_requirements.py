"""requirements-test.txt and the `test` extra of pyproject.toml name the same packages with the
same bounds (the extra leaves out maturin, a build requirement), and the files the comments of
requirements-test.txt name exist."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def normalise(requirement: str) -> str:
    """The requirement without spaces, with the name lower-cased and `-`/`_` unified."""
    requirement = requirement.replace(" ", "").replace("'", '"')
    name = re.match(r"[A-Za-z0-9._-]+", requirement).group(0)
    return re.sub(r"[-_.]+", "-", name).lower() + requirement[len(name):]


def requirements_txt() -> tuple[list[str], str]:
    lines, comments = [], []
    for line in (ROOT / "requirements-test.txt").read_text().splitlines():
        code, _, comment = line.partition("#")
        comments.append(comment)
        if code.strip():
            lines.append(normalise(code.strip()))
    return lines, "\n".join(comments)


def test_the_test_extra_matches_requirements_test_txt_but_for_maturin():
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # requirements-test.txt installs tomli on 3.10
        import tomli as tomllib

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    extra = [normalise(r) for r in pyproject["project"]["optional-dependencies"]["test"]]
    wanted, _ = requirements_txt()
    assert len(set(extra)) == len(extra)
    assert sorted(extra) == sorted(r for r in wanted if not r.startswith("maturin"))
    # maturin is the build backend's requirement, with the same bounds
    (maturin,) = [r for r in wanted if r.startswith("maturin")]
    assert [normalise(r) for r in pyproject["build-system"]["requires"]] == [maturin]


def test_the_files_requirements_test_txt_names_exist():
    _, comments = requirements_txt()
    paths = re.findall(r"[\w./-]+\.(?:py|json)\b", comments)
    assert "crates/uibo-core/tests/fixtures/make_sklearn_fixtures.py" in paths
    for path in paths:
        if "/" in path:
            assert (ROOT / path).is_file() or list(ROOT.glob(path)), path
        else:
            assert (ROOT / "python" / "tests" / path).is_file(), path
