# One local check command that equals CI: `make test`.
.PHONY: test rust-test python-test lint docs package

test: lint rust-test docs python-test package

lint:
	cargo fmt --all -- --check
	scripts/check-feature-sets.py
	cargo clippy --workspace --all-targets -- -D warnings

# `lint` also type-checks the cargo-fuzz targets (`fuzz` is a workspace member). uibo-core
# without its serde feature is type-checked, all targets, by scripts/check-packages.sh (no
# packaged crate enables it); the serde round trip is tests/tests/serde.rs, which names the
# feature itself.
rust-test:
	cargo test --workspace

docs:
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps

# Builds the `uibo` package (maturin, abi3) into the current Python, checks the repository's
# stubs (python/uibo/_uibo.pyi) against the built module with stubtest and the package's own
# annotations with mypy, then runs its tests. The dev build reuses what rust-test compiled (the
# test profile is the dev profile, and crates/uibo-py names the features the tests' resolution
# adds: scripts/check-feature-sets.py), 40 s from a fresh clone; `pip install .` without
# MATURIN_PEP517_ARGS builds the release wheel. `cargo test --no-run` (a no-op after rust-test)
# provides the `uibo` binary and the examples the Python tests run (python/tests/rust_builds.py).
python-test:
	MATURIN_PEP517_ARGS="--profile dev" python3 -m pip install --quiet --no-build-isolation \
		--no-deps --force-reinstall --root-user-action=ignore .
	MYPYPATH=python python3 -m mypy.stubtest uibo._uibo
	python3 -m mypy python/uibo
	cargo test -q --workspace --no-run
	python3 -m pytest -q -rs python/tests

# What users install must build from its own contents: each crate meant for crates.io from its
# package (scripts/check-packages.sh), and the Python sdist in a fresh virtual environment,
# running the README's quick start, with `twine check` on the sdist and wheel
# (scripts/check-python-dists.sh).
package:
	scripts/check-packages.sh
	scripts/check-python-dists.sh
