# apc_rl — `make test` runs the whole suite (unit, property, CLI and doc tests) in one cargo
# invocation, so a cold CI run builds the dependencies once (dev settings, deps optimised).

CARGO ?= cargo

.PHONY: test build check-configs fmt lint

build:
	$(CARGO) build --all-targets

test:
	$(CARGO) test

check-configs:
	$(CARGO) run --quiet --bin apc -- check config/*.yaml

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings
