# apc_rl — `make test` runs the whole suite. One build profile (dev, with dependencies
# optimised) serves tests, benchmarks and the binary, so nothing is built twice.

CARGO ?= cargo

.PHONY: test build check-configs fmt lint

build:
	$(CARGO) build --all-targets

test:
	$(CARGO) test
	$(CARGO) run --quiet --bin apc -- check config/*.yaml

check-configs:
	$(CARGO) run --quiet --bin apc -- check config/*.yaml

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings
