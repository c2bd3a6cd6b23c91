# dipole-swarm: the two commands a new user needs are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-netns bench lint typecheck clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev,orca]'
	$(BIN)/python -m swarm.runtime.warmup
	touch $(STAMP)

# `make .venv` makes the environment alone.
$(VENV): $(STAMP)

demo: $(STAMP)
	$(BIN)/swarm demo --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q

# Multi-host deployment emulated in network namespaces (root, `ip netns`, `nft`).
test-netns: $(STAMP)
	$(BIN)/python -m pytest -m netns -q -s tests/test_multihost.py

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[bench]'
	$(BIN)/swarm bench planner

lint: $(STAMP)
	$(BIN)/ruff check swarm world tests
	$(BIN)/ruff format --check swarm world tests
	$(BIN)/mypy
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
