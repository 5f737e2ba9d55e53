# Two commands do all the set-up on a fresh machine (Python 3.11+ and pip):
#   make demo   - create .venv/, install tuner, score the seed problem and write results/
#   make test   - create .venv/, install tuner with test tools, lint and run the tests
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/tuner check problems/manipulator.toml
	$(BIN)/tuner reproduce paper --out results/reproduction

test: $(STAMP)
	$(BIN)/python -m ruff check tuner tests benchmarks
	$(BIN)/python -m ruff format --check tuner tests benchmarks
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/python -m ruff check tuner tests benchmarks
	$(BIN)/python -m ruff format --check tuner tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/scoring_throughput.py --out results/benchmarks

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
