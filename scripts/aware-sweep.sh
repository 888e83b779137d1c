#!/usr/bin/env bash
# The exploration weight κ of the DUCB methods on both GPS-denied layouts (README, "Planning with
# the localisation on arrival"): for each layout and κ, 30 trials of bo-ducb, uibo-ducb,
# uibo-ducb-arrival and uibo-ducb-aware, every method with that κ (γ = 1). Prints one
# markdown table per layout: RMSE / distance / relative vibration per method and κ.
# Usage: scripts/aware-sweep.sh [KAPPAS...]  (default 2 3 5 10; after
# `cargo build --release -p uibo-cli`; about 15 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
B="${UIBO_BIN:-target/release/uibo}"
W="$(mktemp -d)"
trap 'rm -rf "$W"' EXIT
kappas=("${@:-2 3 5 10}")
read -r -a kappas <<< "${kappas[*]}"
methods=bo-ducb,uibo-ducb,uibo-ducb-arrival,uibo-ducb-aware
for layout in gps-degraded gps-canyon; do
    for k in "${kappas[@]}"; do
        "$B" run --config "experiments/$layout.toml" --methods "$methods" \
            --set "planner.kappa=$k" --set "planner.methods={}" \
            --out "$W/$layout-$k" --format csv --quiet
    done
done
python3 - "$W" "${kappas[@]}" <<'PY'
import csv, pathlib, sys
w, kappas = pathlib.Path(sys.argv[1]), sys.argv[2:]
for layout in ("gps-degraded", "gps-canyon"):
    print(f"\n{layout}: RMSE / distance / relative vibration (mean over 30 trials)\n")
    print("| κ | " + " | ".join(["BO-DUCB", "UIBO-DUCB", "UIBO-DUCB-ARRIVAL", "UIBO-DUCB-AWARE"]) + " |")
    print("|---|---|---|---|---|")
    for k in kappas:
        rows = {r["method"]: r for r in csv.DictReader(open(w / f"{layout}-{k}" / "summary.csv"))}
        cells = []
        for m in ("bo-ducb", "uibo-ducb", "uibo-ducb-arrival", "uibo-ducb-aware"):
            r = rows[m]
            cells.append(f"{float(r['rmse_mean']):.2f} / {float(r['distance_mean']):.1f} / "
                         f"{float(r['relative_vibration_mean']):.2f}")
        print(f"| {k} | " + " | ".join(cells) + " |")
PY
