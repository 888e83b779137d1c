# One local check command that equals CI: `make test`.
.PHONY: test rust-test python-test lint docs package

test: lint rust-test docs python-test package

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings

# The serde round trip is run explicitly with the feature on, not left to feature unification
# through uibo-py; uibo-core also builds and tests alone without its default features; the
# cargo-fuzz targets (their own workspace) must compile.
rust-test:
	cargo test --workspace
	cargo test -p uibo-core --features serde --test gp serde
	cargo test -p uibo-core --no-default-features
	cargo check --manifest-path fuzz/Cargo.toml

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
	cargo build -q -p uibo-cli -p uibo-io --bin uibo --example write_sample_mcap \
		--example plan_json
	python3 -m pytest -q -rs python/tests

# What users install must build from its own contents: each crate meant for crates.io from its
# package (scripts/check-packages.sh), and the Python sdist in a fresh virtual environment,
# running the README's quick start, with `twine check` on the sdist and wheel
# (scripts/check-python-dists.sh).
package:
	scripts/check-packages.sh
	scripts/check-python-dists.sh
