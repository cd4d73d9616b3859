# apc_rl — `make test` runs the whole suite: the Python bridge's tests (pytest, in the project's
# own virtual environment, which it creates on first use) and the Rust crate's unit, property,
# CLI and doc tests in one cargo invocation, so a cold CI run builds the dependencies once.

CARGO ?= cargo
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: test build check-configs fmt lint venv bags demo

build:
	$(CARGO) build --all-targets

test: venv
	$(PY) -m pytest -q bridge/tests
	$(CARGO) test

# The demo: APC through ROS 2 in simulation (PointMaze, a misaligned prior), about 10 minutes of
# training (plus about 4 minutes of prior fitting the first time). DEMO_ARGS passes options to
# `apc demo`, e.g. make demo DEMO_ARGS="--goal bottom_left --minutes 5".
DEMO_ARGS ?=
demo: venv
	$(CARGO) build --bin apc
	target/debug/apc demo $(DEMO_ARGS)

# The bridge's virtual environment: PyPI packages only (mujoco pinned, see bridge/pyproject.toml).
venv: $(VENV)/.installed

$(VENV)/.installed: bridge/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e 'bridge[test]'
	touch $@

# Record the shipped demonstration bags again (seeded) and bags/bags.yaml.
bags: venv
	$(PY) -m apc_bridge ship --out bags

check-configs:
	$(CARGO) run --quiet --bin apc -- check config/*.yaml config/paper/*.yaml

fmt:
	$(CARGO) fmt --all

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings
