#!/usr/bin/env bash
# Checksums of every output the refactorings must keep byte-identical: `uibo run` (CSV and
# MCAP, paper-sim and gps-degraded), shards + merge, simulate-bag, replay, and the Python
# run_experiment / run_sweep. Usage: scripts/output-checksums.sh OUT.txt  (after `cargo build
# -p uibo-cli` and installing the Python package). A refactoring aid, not a test: compare two
# runs with `diff`.
set -euo pipefail
cd "$(dirname "$0")/.."
out="$(realpath -m "$1")"
B="${UIBO_BIN:-target/debug/uibo}"
W="$(mktemp -d)"
trap 'rm -rf "$W"' EXIT
S=(--trials 3 --iterations 6 --quiet)
"$B" run "${S[@]}" --out "$W/run" --format csv,mcap
"$B" run "${S[@]}" --config experiments/gps-degraded.toml --out "$W/gps" --format csv,mcap
"$B" run "${S[@]}" --out "$W/s1" --format csv,mcap --shard 1/2
"$B" run "${S[@]}" --out "$W/s2" --format csv,mcap --shard 2/2
"$B" merge "$W/s1" "$W/s2" --out "$W/merged" >/dev/null
"$B" simulate-bag --out "$W/bag.mcap" --lanes 4 --validation "$W/validation.csv" >/dev/null
"$B" replay "$W/bag.mcap" --imu-topic /imu/data --pose-topic /odometry/filtered \
    --validation "$W/validation.csv" --out "$W/replay" --quiet >/dev/null
"$B" inspect "$W/bag.mcap" | sed "s#$W#W#g" > "$W/inspect.txt"
"$B" table "$W/run" > "$W/table.md"
python3 - "$W" <<'PY'
import hashlib, sys, pathlib
import numpy as np
import uibo
from uibo import distributed
w = pathlib.Path(sys.argv[1])
r = uibo.run_experiment(trials=3, iterations=6, seed=0)
h = hashlib.sha256()
def feed(v, key=""):
    h.update(key.encode())
    if isinstance(v, dict):
        for k in sorted(v):
            feed(v[k], key + "/" + k)
    elif isinstance(v, str):
        h.update(v.encode())
    else:
        a = np.asarray(v)
        h.update(a.tobytes() if a.dtype != object else "\x00".join(map(str, a)).encode())
feed(r)
(w / "run_experiment.sha").write_text(h.hexdigest() + "\n")
distributed.run_sweep(trials=3, iterations=6, seed=0, methods=["bo-ducb", "uibo-ducb"],
                      out=w / "sweep", formats=["csv", "mcap"])
PY
(cd "$W" && find . -type f | LC_ALL=C sort | xargs sha256sum) > "$out"
echo "wrote $out ($(wc -l < "$out") files)"
