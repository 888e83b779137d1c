#!/usr/bin/env bash
# Every crate meant for crates.io builds from its own package: `cargo package` writes each
# .crate (refusing files outside the crate, path dependencies without versions, missing
# metadata), then the unpacked packages — and nothing else of the repository — are
# type-checked together with all their targets (library, binaries, tests, examples,
# benchmarks), the path dependencies between them patched to the unpacked copies.
#
# This is `cargo package`'s own verification made affordable: that one builds every package
# separately with the default dev profile (8 minutes and 2 GB more of target/ here, each crate
# resolving its own dependency features); one `cargo check` of all five with the workspace's
# profile reuses what `cargo clippy` compiled.
set -euo pipefail
cd "$(dirname "$0")/.."
crates=(uibo-core uibo-sim uibo-io uibo-node uibo-cli)
version="$(cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json,sys; print(next(p["version"] for p in json.load(sys.stdin)["packages"] if p["name"]=="uibo-core"))')"
cargo package --no-verify --allow-dirty --quiet "${crates[@]/#/--package=}"
scratch=target/package-check
rm -rf "$scratch"
mkdir -p "$scratch"
members=()
patches=()
for c in "${crates[@]}"; do
    tar xzf "target/package/$c-$version.crate" -C "$scratch"
    for f in README.md LICENSE-MIT LICENSE-APACHE; do
        [ -f "$scratch/$c-$version/$f" ] && [ ! -L "$scratch/$c-$version/$f" ] ||
            { echo "$c package lacks $f" >&2; exit 1; }
    done
    members+=("\"$c-$version\"")
    patches+=("$c = { path = \"$c-$version\" }")
done
{
    echo "# written by scripts/check-packages.sh"
    echo "[workspace]"
    echo "resolver = \"3\""
    echo "members = [$(IFS=,; echo "${members[*]}")]"
    # the repository's profiles (packaged manifests carry none)
    sed -n '/^\[profile/,$p' Cargo.toml
    echo "[patch.crates-io]"
    printf '%s\n' "${patches[@]}"
} > "$scratch/Cargo.toml"
cp Cargo.lock "$scratch/Cargo.lock"
CARGO_TARGET_DIR="$PWD/target" cargo check --quiet --manifest-path "$scratch/Cargo.toml" \
    --workspace --all-targets
echo "packages build from their own files: ${crates[*]} ($version)"
