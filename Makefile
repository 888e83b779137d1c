# One local check command that equals CI: `make test`.
.PHONY: test rust-test python-test lint docs package

test: lint rust-test docs python-test package

lint:
	cargo fmt --all -- --check
	scripts/check-feature-sets.py
	cargo clippy --workspace --all-targets -- -D warnings

# `lint` also type-checks the cargo-fuzz targets (`fuzz` is a workspace member). uibo-core
# without features is built by python-test's `cargo build -p uibo-cli`, which does not enable
# serde; the serde round trip is tests/tests/serde.rs, which names the feature itself.
rust-test:
	cargo test --workspace

docs:
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps

# Builds the `uibo` package (maturin, abi3) into the current Python, checks the repository's
# stubs (python/uibo/_uibo.pyi) against the built module with stubtest and the package's own
# annotations with mypy, then runs its tests. A dev
# build reuses the dependencies rust-test compiled (the test profile inherits dev's opt-level 3
# for dependencies), so it takes about a minute; `pip install .` without MATURIN_PEP517_ARGS
# builds the release wheel. (Cargo's `test` profile cannot be used: it yields a test harness,
# not a loadable extension.)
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
