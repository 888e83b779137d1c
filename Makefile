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

python-test:
	@if [ -d python/tests ]; then python3 -m pytest -q python/tests; else echo "no Python tests yet"; fi
