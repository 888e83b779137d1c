#!/usr/bin/env bash
# The Python source distribution installs into a fresh virtual environment, from its own
# contents only, and runs the README's Python quick start; `twine check` accepts its metadata
# (and that of any wheel already in target/wheels).
#
# Usage: scripts/check-python-dists.sh
#
# The build is a dev-profile build whose compiled dependencies are reused from target/ (the
# sdist is unpacked under target/ and its sources touched, so the uibo crates are compiled from
# the sdist's files while faer, nalgebra, ... are not compiled again). The release build a user
# gets from `pip install uibo-<version>.tar.gz` is measured in the README instead.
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
# every file of the sdist is newer than what target/ holds: the uibo crates rebuild from it
find "$src" -type f -exec touch {} +
python3 -m venv "$work/venv"
py="$work/venv/bin/python"
"$py" -m pip install --quiet --disable-pip-version-check numpy "maturin>=1.9,<2" twine
CARGO_TARGET_DIR="$root/target" MATURIN_PEP517_ARGS="--profile dev" \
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
