# One-step entry points. Everything installs into .venv from the package registries.
PYTHON ?= python3.11
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP_RUN  = $(VENV)/.installed-run
STAMP_TEST = $(VENV)/.installed-test

.PHONY: demo test lint bench leaderboard-real clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP_RUN): pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install -q -c constraints.txt -e .
	touch $@

$(STAMP_TEST): pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install -q -c constraints.txt -e ".[test]"
	# test-only exact solver; its numpy<2 pin is stale (it runs with numpy 2, which pyarrow needs)
	$(BIN)/pip install -q --no-deps "extremitypathfinder==2.7.2"
	touch $@ $(STAMP_RUN)

demo: $(STAMP_RUN)
	$(BIN)/sos-bench demo

test: lint
	$(BIN)/python -m pytest -q

# Static checks (ruff lint and format, mypy); configured in pyproject.toml.
LINT_PATHS = sos_bench benchmarks

lint: $(STAMP_TEST)
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)
	$(BIN)/mypy sos_bench

bench: $(STAMP_TEST)
	$(BIN)/python -m benchmarks.run_all

# The sos-real-v1 leaderboard from scratch: each policy evaluated on the committed test split,
# one after another, then the table and the per-building table (docs/). Only some policies
# again (e.g. after new weights): make leaderboard-real REAL_POLICIES=sos
REAL_POLICIES ?= sos ddppo obstacle-avoider random oracle-inspection oracle-navigation
REAL_BOARD     = leaderboards/sos-real-v1-test

leaderboard-real: $(STAMP_TEST)
	for policy in $(REAL_POLICIES); do \
	  $(BIN)/sos-bench evaluate --policy $$policy --dataset sos-real-v1 --split test \
	    --mode all --workers 1 --quiet --out $(REAL_BOARD)/$$policy.json || exit 1; \
	done
	$(BIN)/sos-bench leaderboard $(REAL_BOARD)/*.json --out $(REAL_BOARD).md
	$(BIN)/sos-bench leaderboard $(REAL_BOARD)/*.json --per-scene \
	  --out docs/real-buildings-per-building.md

clean:
	rm -rf $(VENV) build dist *.egg-info
