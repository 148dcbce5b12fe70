# One-step entry points. Everything installs into .venv from the package registries.
PYTHON ?= python3.11
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP_RUN  = $(VENV)/.installed-run
STAMP_TEST = $(VENV)/.installed-test

.PHONY: demo test system-deps lint bench leaderboards leaderboard-real clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP_RUN): pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install -q -c constraints.txt -e .
	touch $@

$(STAMP_TEST): pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install -q -c constraints.txt -e ".[test]"
	# test-only exact solver; its numpy<2 pin is stale (it runs with numpy 2, which pyarrow needs)
	$(BIN)/pip install -q --no-deps "extremitypathfinder==2.7.2"
	# test-only routing solver (tests/test_tours_ortools.py); its protobuf<6.34 pin is stale (it
	# runs with the protobuf 7 that ray and tensorboard need); its other dependencies: [test]
	$(BIN)/pip install -q --no-deps "ortools==9.15.6755"
	touch $@ $(STAMP_RUN)

demo: $(STAMP_RUN)
	$(BIN)/sos-bench demo

# The Debian packages the tests need (chromium, chromium-driver, ffmpeg): installed with apt-get
# when missing and run as root, else it stops with the command to run; a no-op when present.
system-deps:
	bash scripts/system-deps.sh

test: system-deps lint
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=25

# Static checks (ruff lint and format, mypy); configured in pyproject.toml.
LINT_PATHS = sos_bench benchmarks tests docs/*.py

lint: $(STAMP_TEST)
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)
	$(BIN)/mypy sos_bench

bench: $(STAMP_TEST)
	$(BIN)/python -m benchmarks.run_all

# A committed leaderboard from scratch: each policy evaluated on the dataset's committed test
# split, one after another, then the table (and for sos-real-v1 the per-building table in
# docs/). Only some policies again (e.g. after new weights):
#   make leaderboard-sos-procedural-v2 POLICIES=sos
# make leaderboards: all five; make leaderboard-real: sos-real-v1 (REAL_POLICIES, as before);
# the tours' table sos-tour-v1 evaluates TOUR_POLICIES (the tour oracles instead of the
# single-target ones; POLICIES=... on the command line still picks some).
POLICIES ?= sos ddppo obstacle-avoider random oracle-inspection oracle-navigation
REAL_POLICIES ?= $(POLICIES)
TOUR_POLICIES ?= oracle-tour oracle-greedy random obstacle-avoider sos ddppo
WORKERS ?= 1
LEADERBOARDS = sos-procedural-v1 sos-procedural-v2 sos-real-v1 sos-surface-v1 sos-tour-v1

leaderboard-sos-tour-v1: POLICIES = $(TOUR_POLICIES)

leaderboard-%: $(STAMP_TEST)
	for policy in $(POLICIES); do \
	  $(BIN)/sos-bench evaluate --policy $$policy --dataset $* --split test \
	    --mode all --workers $(WORKERS) --quiet --out leaderboards/$*-test/$$policy.json || exit 1; \
	done
	$(BIN)/sos-bench leaderboard leaderboards/$*-test/*.json --out leaderboards/$*-test.md
	if [ "$*" = sos-real-v1 ]; then \
	  $(BIN)/sos-bench leaderboard leaderboards/$*-test/*.json --per-scene \
	    --out docs/real-buildings-per-building.md; fi

leaderboard-real:
	$(MAKE) leaderboard-sos-real-v1 POLICIES="$(REAL_POLICIES)"

leaderboards: $(addprefix leaderboard-,$(LEADERBOARDS))

clean:
	rm -rf $(VENV) build dist *.egg-info
