# dipole-swarm: the two commands a new user needs are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-netns test-compose image test-browser chromium bench lint typecheck clean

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

# The pages in a real headless Chromium (tests/test_browser.py; `make test` runs them too when a
# Chromium is there, and skips them with the reason when not).
test-browser: $(STAMP) chromium
	$(BIN)/python -m pytest -m browser -q tests/test_browser.py

# Debian's chromium, installed when missing (as root, with apt); nothing is downloaded otherwise.
chromium:
	@if command -v chromium >/dev/null || [ -n "$$SWARM_CHROMIUM" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing Debian's chromium for the browser tests"; \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) \
			>/dev/null 2>&1 || echo "could not install chromium: the browser tests will skip"; \
	else echo "no chromium and no root apt: the browser tests will skip (set SWARM_CHROMIUM)"; fi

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
