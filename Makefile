# Set-up and entry points. `make run` (the main job) and `make test` create .venv on first use,
# from the lock: exactly the versions of requirements/lock.txt (every extra, the CPU build of
# torch), then the package itself, editable, with no dependency resolution of its own.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
LOCK := requirements/lock.txt
# The torch of the lock is the CPU build (torch==2.13.0+cpu), which pip finds where its
# find-links hold it (this project's machines) or in PyTorch's CPU index: elsewhere pass
# TORCH_INDEX=https://download.pytorch.org/whl/cpu. For a GPU, pass a CUDA build's requirement,
# e.g. `make setup TORCH=torch==2.13.0` (PyPI's Linux wheel; its CUDA libraries are not locked).
TORCH ?= $(shell sed -n 's/^\(torch==[^ ;]*\).*/\1/p' $(LOCK))
TORCH_INDEX ?=
UV_VERSION := 0.13.15
LOCK_VENV := .venv-lock

.PHONY: setup run learned fleet test test-setup test-latest test-lowest lint lock upgrade check-lock bench docs clean

check-lock:
	@$(PYTHON) tools/lock.py check

$(STAMP): pyproject.toml $(LOCK) requirements/torch-cpu.txt
	@$(PYTHON) tools/lock.py check
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	grep -v '^torch==' $(LOCK) > $(VENV)/lock-without-torch.txt
	$(PY) -m pip install --quiet --no-deps -r $(VENV)/lock-without-torch.txt
	$(PY) -m pip install --quiet $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX)) '$(TORCH)' || { \
	  echo "could not install $(TORCH): outside this project's machines the CPU build is in PyTorch's" \
	    "CPU index (make ... TORCH_INDEX=https://download.pytorch.org/whl/cpu)"; exit 1; }
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	$(PY) -m pip check
	$(VENV)/bin/midas compile
	touch $(STAMP)

setup: $(STAMP)

# Headless Chromium (Debian's package, about 460 MB with what it pulls in) for the replay
# viewer's browser tests: a test dependency only. Installed where it is missing and apt-get and
# root are at hand, saying so first; NO_BROWSER=1 skips it (those tests are then skipped, saying
# why).
test-setup:
	@if [ -n "$(NO_BROWSER)" ] || command -v chromium >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Debian's chromium (about 460 MB) for the replay viewer's browser tests" \
	    "(NO_BROWSER=1 skips it)"; \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
	    echo "chromium could not be installed: the browser tests will be skipped"; \
	else echo "chromium not installed (needs apt-get and root): the browser tests will be skipped"; fi

# The main job: the data-set suite, Table-1 rows of the rule-based planners (4 trials, action
# noise 0 and 0.1) on test and test-interaction, 1000 generic episodes, and a GIF of one episode.
# out/ is this Makefile's own directory: its files are replaced (--force) whoever wrote them.
run: $(STAMP)
	mkdir -p out
	$(VENV)/bin/midas datasets build --seed 0 --out datasets
	for planner in oracle car-follower; do \
	  for dataset in test test-interaction; do \
	    for noise in 0 0.1; do \
	      $(VENV)/bin/midas eval --planner $$planner --dataset $$dataset --trials 4 \
	        --action-noise $$noise --force --json out/eval-$$planner-$$dataset-$$noise.json || exit 1; \
	    done; \
	  done; \
	done
	$(VENV)/bin/midas simulate --episodes 1000 --ego oracle --seed 0 --force --json out/simulate-oracle.json
	$(VENV)/bin/midas simulate --episodes 1000 --ego car-follower --seed 0 --force \
	  --json out/simulate-car-follower.json
	$(VENV)/bin/midas render --seed 3 --agents 12 --force --out out/episode.gif

# The learned rows of Table 1 on CPU and the shipped policies: each model × 4 seeds with the cpu
# preset, two runs at a time on one thread each (torch's and the simulator's; MIDAS first: it
# takes longest); a run stopped half-way resumes from its last.pt, a finished one is kept. Then
# every run's best policy is evaluated (one thread too: validation, test, test-interaction;
# action noise 0 and 0.1) and written into the package (src/midas/learn/pretrained/) as soon as
# its run is done, with the table of all shipped policies and the training curves in out/.
# Builds the suite first where `make run` has not (the same files, seed 0).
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
	$(VENV)/bin/midas plot curves --force --out out/curves \
	  $(foreach m,$(MODELS),$(foreach s,$(SEEDS),$(RUNS)/$(m)-cpu-seed$(s)))
	cat out/learned.md

# The shipped fleet policy (issue 35, `pretrained:midas-fleet`): MIDAS trained with the cpu preset
# driving FLEET_CONTROLLED vehicles of every world (one thread; a run stopped half-way resumes
# from its last.pt, a finished one is kept), then exported with its fleet rows. Rebuilds the suite
# first (a suite of an earlier release gains the fleet data sets; the others stay as they are).
FLEET_CONTROLLED ?= all
FLEET_RUN := midas-cpu-fleet$(FLEET_CONTROLLED)-seed0
fleet: $(STAMP)
	mkdir -p $(RUNS) $(POLICIES)
	$(VENV)/bin/midas datasets build --seed 0 --out datasets --quiet
	if [ ! -f $(RUNS)/$(FLEET_RUN)/run.json ]; then \
	  resume=; [ -f $(RUNS)/$(FLEET_RUN)/last.pt ] && resume=--resume; \
	  $(VENV)/bin/midas train --model midas --preset cpu --controlled $(FLEET_CONTROLLED) --seed 0 \
	    --threads 1 --quiet --out $(RUNS) $$resume || exit 1; \
	fi
	$(VENV)/bin/midas policies export --threads 1 --out $(POLICIES) $(RUNS)/$(FLEET_RUN)

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks tools
	$(VENV)/bin/ruff format --check src tests benchmarks tools
	$(VENV)/bin/mypy

test: lint test-setup
	$(PY) -m pytest

# The newest versions pyproject.toml allows (torch held at the lock's CPU build), in a venv of
# their own: what a user who installs the package into a new environment gets today. Reported,
# not gating (.ci/run).
LATEST_VENV := .venv-latest
test-latest: test-setup
	rm -rf $(LATEST_VENV)
	$(PYTHON) -m venv $(LATEST_VENV)
	echo '$(TORCH)' > $(LATEST_VENV)/torch.txt
	$(LATEST_VENV)/bin/python -m pip install --quiet $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX)) \
	  -c $(LATEST_VENV)/torch.txt -e '.[dev,peers,learn,ray,multi,sb3]'
	$(LATEST_VENV)/bin/python -m pip check
	$(LATEST_VENV)/bin/python -m pip freeze --exclude-editable > $(LATEST_VENV)/freeze.txt
	$(LATEST_VENV)/bin/python tools/lock.py diff $(LOCK) $(LATEST_VENV)/freeze.txt
	$(LATEST_VENV)/bin/ruff check src tests benchmarks tools
	$(LATEST_VENV)/bin/ruff format --check src tests benchmarks tools
	$(LATEST_VENV)/bin/mypy
	$(LATEST_VENV)/bin/python -m pytest

# The lower bounds of pyproject.toml: each direct requirement at the lowest version it allows
# (their own dependencies as new as allowed), for $(PYTHON), resolved by uv; the test suite only
# (the type checker reads the installed stubs, which are the lock's business). Not in CI: run it
# when a lower bound moves.
LOWEST_VENV := .venv-lowest
test-lowest: $(LOCK_VENV)/bin/uv test-setup
	rm -rf $(LOWEST_VENV)
	$(PYTHON) -m venv $(LOWEST_VENV)
	$(PYTHON) tools/lock.py lowest --uv $(LOCK_VENV)/bin/uv --output $(LOWEST_VENV)/lowest.txt
	$(LOWEST_VENV)/bin/python -m pip install --quiet --no-deps -r $(LOWEST_VENV)/lowest.txt
	$(LOWEST_VENV)/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(LOWEST_VENV)/bin/python -m pip check
	$(LOWEST_VENV)/bin/python -m pytest

# The lock: `make lock` after editing pyproject.toml's requirements (today's pins are kept where
# they still fit); `make upgrade` moves every pin to the newest version allowed, prints what
# moved, and runs the whole suite in a new venv from the new lock. uv resolves; pip installs.
$(LOCK_VENV)/bin/uv:
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet uv==$(UV_VERSION)

lock: $(LOCK_VENV)/bin/uv
	$(PYTHON) tools/lock.py compile --uv $(LOCK_VENV)/bin/uv

upgrade: $(LOCK_VENV)/bin/uv
	$(PYTHON) tools/lock.py compile --uv $(LOCK_VENV)/bin/uv --upgrade
	$(MAKE) test

# The measured tables of README.md and docs/results.md, written from docs/results/results.json
# and the shipped policies' cards; `make docs RESULTS=results` first takes the results.json and
# figures of a new `midas reproduce --out results` (with NAME=twin-roundabouts, a report kept
# apart in docs/results/NAME/). The test suite fails where they differ.
docs: $(STAMP)
	$(PY) -m midas.reproduce.docs $(if $(RESULTS),--from $(RESULTS)) $(if $(NAME),--name $(NAME))

bench: $(STAMP)
	$(VENV)/bin/midas bench sim --json

clean:
	rm -rf $(VENV) $(LATEST_VENV) $(LOWEST_VENV) $(LOCK_VENV) out datasets
