# dipole-swarm: the two commands a new user needs are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-netns test-compose image bench lint typecheck clean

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
	$(BIN)/python -m pytest -m "not slow and not compose" -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q

# Multi-host deployment emulated in network namespaces (root, `ip netns`, `nft`).
test-netns: $(STAMP)
	$(BIN)/python -m pytest -m netns -q -s tests/test_multihost.py

# The image, without an image registry (docker/image.sh): a debootstrap base, a local wheelhouse.
image: $(STAMP)
	PYTHON=$(BIN)/python docker/image.sh

# Compose for real (docker/test-compose.sh): installs and starts a Docker engine when there is
# none, builds the image, runs tests/test_compose_up.py, tears everything down.
test-compose: $(STAMP)
	PYTHON=$(BIN)/python docker/test-compose.sh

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
