# Set-up and entry points. `make run` (the main job) and `make test` create .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# torch is installed first: by default the CPU build (torch==2.13.0). For a GPU, pass a CUDA build's
# requirement, e.g. `make setup TORCH=torch` (PyPI's default Linux wheel is a CUDA build).
TORCH ?= torch==2.13.0

.PHONY: setup run learned test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check $(TORCH)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,peers,learn]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: the data-set suite, Table-1 rows of the rule-based planners (4 trials, action
# noise 0 and 0.1) on test and test-interaction, 1000 generic episodes, and a GIF of one episode.
run: $(STAMP)
	mkdir -p out
	$(VENV)/bin/midas datasets build --seed 0 --out datasets
	for planner in oracle car-follower; do \
	  for dataset in test test-interaction; do \
	    for noise in 0 0.1; do \
	      $(VENV)/bin/midas eval --planner $$planner --dataset $$dataset --trials 4 \
	        --action-noise $$noise --json out/eval-$$planner-$$dataset-$$noise.json || exit 1; \
	    done; \
	  done; \
	done
	$(VENV)/bin/midas simulate --episodes 1000 --ego oracle --seed 0 --json out/simulate-oracle.json
	$(VENV)/bin/midas simulate --episodes 1000 --ego car-follower --seed 0 --json out/simulate-car-follower.json
	$(VENV)/bin/midas render --seed 3 --agents 12 --out out/episode.gif

# The learned rows of Table 1 on CPU: each model × 4 seeds with the cpu preset, evaluated on
# test and test-interaction (about 2 hours on 2 cores; MIDAS dominates). Needs the suite from `make run`.
SEEDS ?= 0 1 2 3
MODELS ?= mlp deepset social-attention midas
learned: $(STAMP)
	mkdir -p out
	for model in $(MODELS); do \
	  for seed in $(SEEDS); do \
	    $(VENV)/bin/midas train --model $$model --preset cpu --seed $$seed --threads 1 --quiet || exit 1; \
	    for dataset in test test-interaction; do \
	      for noise in 0 0.1; do \
	        $(VENV)/bin/midas eval --planner checkpoint:runs/$$model-cpu-seed$$seed/best.pt \
	          --dataset $$dataset --trials 1 --action-noise $$noise \
	          --json out/eval-$$model-seed$$seed-$$dataset-$$noise.json || exit 1; \
	      done; \
	    done; \
	  done; \
	done

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest

bench: $(STAMP)
	$(VENV)/bin/midas bench sim --json

clean:
	rm -rf $(VENV) out datasets
