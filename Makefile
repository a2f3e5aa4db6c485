# Set-up and entry points. `make run` (the main job) and `make test` create .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup run test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,peers]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: the rule-based planners on 1000 generic episodes, and a GIF of one episode.
run: $(STAMP)
	mkdir -p out
	$(VENV)/bin/midas simulate --episodes 1000 --ego oracle --seed 0 --json out/simulate-oracle.json
	$(VENV)/bin/midas simulate --episodes 1000 --ego car-follower --seed 0 --json out/simulate-car-follower.json
	$(VENV)/bin/midas render --seed 3 --agents 12 --out out/episode.gif

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest

bench: $(STAMP)
	$(VENV)/bin/midas bench sim --json

clean:
	rm -rf $(VENV) out
