#!/usr/bin/env bash
# The Python source distribution installs into a fresh virtual environment, from its own
# contents only, and runs the README's Python quick start; `twine check` accepts its metadata
# (and that of any wheel already in target/wheels).
#
# Usage: scripts/check-python-dists.sh
#
# The build is a dev-profile build whose compiled dependencies (faer, nalgebra, ...) are reused
# from target/. Cargo gives the sdist's uibo crates the same artifact names as the checkout's
# (paths inside a workspace do not enter them), so their dev artifacts are removed before the
# build (it must compile the sdist's files) and after it (the checkout's next build must not
# take the sdist's). The release build a user gets from `pip install uibo-<version>.tar.gz` is
# measured in the README instead.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
work=target/dist-check
rm -rf "$work"
mkdir -p "$work"
python3 -m maturin sdist -o "$work" > "$work/sdist.log" 2>&1 || { cat "$work/sdist.log"; exit 1; }
sdist="$(ls "$work"/uibo-*.tar.gz)"
tar xzf "$sdist" -C "$work"
src="$(ls -d "$work"/uibo-*/)"
forget_uibo_artifacts() {
    cargo clean --quiet --profile dev -p uibo-core -p uibo-sim -p uibo-io -p uibo-py
}
forget_uibo_artifacts
trap forget_uibo_artifacts EXIT
python3 -m venv "$work/venv"
py="$work/venv/bin/python"
"$py" -m pip install --quiet --disable-pip-version-check numpy "maturin>=1.9,<2" twine
# Our crates at opt-level 0 (the dependencies keep their own override, so they are reused): the
# check is that the sdist builds and runs the quick start, not how fast.
CARGO_PROFILE_DEV_OPT_LEVEL=0 CARGO_TARGET_DIR="$root/target" MATURIN_PEP517_ARGS="--profile dev" \
    "$py" -m pip install --quiet --disable-pip-version-check --no-build-isolation "$src"
# the quick start, from outside the repository (so only the installed package is importable)
python3 - "$root/README.md" > "$work/quickstart.py" <<'PY'
import re, sys
blocks = re.findall(r"```python\n(.*?)```", open(sys.argv[1]).read(), re.S)
print(blocks[0])
PY
(cd "$work" && "$root/$py" quickstart.py > quickstart.out)
grep -q rmse_mean "$work/quickstart.out"
"$py" -c "import uibo, pathlib; assert 'site-packages' in pathlib.Path(uibo.__file__).parts, uibo.__file__"
wheels=(target/wheels/uibo-*.whl)
[ -e "${wheels[0]}" ] || wheels=()
"$py" -m twine check --strict "$sdist" "${wheels[@]}"
echo "sdist $(basename "$sdist") installs and runs the quick start"
