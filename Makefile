# One local check command that equals CI: `make test`.
.PHONY: test rust-test python-test lint docs

test: lint rust-test docs python-test

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings

# uibo-py enables uibo-core's `serde` feature, so the workspace build also runs the serde tests.
rust-test:
	cargo test --workspace

docs:
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps

# Builds the `uibo` package (maturin, abi3) into the current Python, then runs its tests. A dev
# build reuses the dependencies rust-test compiled (the test profile inherits dev's opt-level 3
# for dependencies), so it takes about a minute; `pip install .` without MATURIN_PEP517_ARGS
# builds the release wheel. (Cargo's `test` profile cannot be used: it yields a test harness,
# not a loadable extension.)
python-test:
	MATURIN_PEP517_ARGS="--profile dev" python3 -m pip install --quiet --no-build-isolation \
		--no-deps --force-reinstall --root-user-action=ignore .
	python3 -m pytest -q python/tests
