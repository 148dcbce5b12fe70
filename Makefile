# One-step entry points. Everything installs into .venv from the package registries.
PYTHON ?= python3.11
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP_RUN  = $(VENV)/.installed-run
STAMP_TEST = $(VENV)/.installed-test

.PHONY: demo test lint bench clean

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

clean:
	rm -rf $(VENV) build dist *.egg-info
