#!/usr/bin/env bash
# uibo-core GP fit+predict and add-one next to SciPy/LAPACK and scikit-learn on the same work,
# alternating the two three times in one run (take the minima): issue 2's performance targets.
# Run from the repository root: bench/core_vs_lapack.sh
set -euo pipefail
cargo build --release -q -p uibo-core --example fit_predict_timing
for round in 1 2 3; do
  echo "== round $round: uibo-core (Rust, release)"
  target/release/examples/fit_predict_timing
  echo "== round $round: SciPy/LAPACK and scikit-learn"
  python3 bench/lapack_floor.py
done
