# One local check command that equals CI: `make test`.
.PHONY: test rust-test python-test lint docs

test: lint rust-test docs python-test

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings

rust-test:
	cargo test --workspace
	cargo test -p uibo-core --features serde --test gp

docs:
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps

# Builds the `uibo` package (maturin, abi3) into the current Python, then runs its tests. A dev
# build (dependencies at opt-level 3) takes about a minute after rust-test and keeps the tests
# fast; `pip install .` without MATURIN_PEP517_ARGS builds the release wheel.
python-test:
	MATURIN_PEP517_ARGS="--profile dev" python3 -m pip install --quiet --no-build-isolation \
		--no-deps --force-reinstall --root-user-action=ignore .
	python3 -m pytest -q python/tests
