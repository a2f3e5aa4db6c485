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
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,peers,learn,ray,multi,sb3]'
	touch $(STAMP)

# Headless Chromium (Debian's package) for the replay viewer's browser tests, installed where it
# is missing and apt-get and root are at hand; elsewhere those tests are skipped, saying why.
setup: $(STAMP)
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } || \
	  echo "chromium not installed (needs apt-get and root): the browser tests will be skipped"

# The main job: the data-set suite, Table-1 rows of the rule-based planners (4 trials, action
# noise 0 and 0.1) on test and test-interaction, 1000 generic episodes, and a GIF of one episode.
run: setup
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

# The learned rows of Table 1 on CPU and the shipped policies: each model × 4 seeds with the cpu
# preset, two runs at a time on one thread each (torch's and the simulator's; MIDAS first: it
# takes longest); a run stopped half-way resumes from its last.pt, a finished one is kept. Then
# every run's best policy is evaluated (one thread too: validation, test, test-interaction;
# action noise 0 and 0.1) and written into the package (src/midas/learn/pretrained/) as soon as
# its run is done, with the table of all shipped policies and the training curves in out/.
# Builds the suite first where `make run` has not (about 20 s; the same files, seed 0).
SEEDS ?= 0 1 2 3
MODELS ?= midas social-attention deepset mlp
RUNS ?= runs
JOBS ?= 2
POLICIES ?= src/midas/learn/pretrained
learned: $(STAMP)
	mkdir -p out $(RUNS) $(POLICIES)
	[ -f datasets/manifest.json ] || $(VENV)/bin/midas datasets build --seed 0 --out datasets
	printf '%s\n' $(foreach m,$(MODELS),$(foreach s,$(SEEDS),$(m)-cpu-seed$(s))) | \
	  xargs -P $(JOBS) -I{} sh -c 'run=$$1; model=$${run%-cpu-seed*}; seed=$${run##*-seed}; \
	    if [ ! -f $(RUNS)/$$run/run.json ]; then \
	      resume=; [ -f $(RUNS)/$$run/last.pt ] && resume=--resume; \
	      $(VENV)/bin/midas train --model $$model --preset cpu --seed $$seed --threads 1 \
	        --quiet --out $(RUNS) $$resume || exit 255; \
	    fi; \
	    $(VENV)/bin/midas policies export --threads 1 --out $(POLICIES) $(RUNS)/$$run || exit 255' _ {}
	$(VENV)/bin/midas policies table --dir $(POLICIES) > out/learned.md
	$(VENV)/bin/midas plot curves --out out/curves \
	  $(foreach m,$(MODELS),$(foreach s,$(SEEDS),$(RUNS)/$(m)-cpu-seed$(s)))
	cat out/learned.md

lint: setup
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest

bench: $(STAMP)
	$(VENV)/bin/midas bench sim --json

clean:
	rm -rf $(VENV) out datasets
