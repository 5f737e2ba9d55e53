# Two commands do all the set-up on a fresh machine (Python 3.11+ and pip):
#   make demo   - create .venv/, install tuner, reproduce the seed paper, tune its three joints
#                 (QFT) and score every design alike; writes results/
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
	$(BIN)/tuner design problems/manipulator.toml --loop all --controller pid \
		--prefilter first-order --compare --plot results/qft/figures --out results/qft

test: $(STAMP)
	$(BIN)/python -m ruff check tuner tests benchmarks
	$(BIN)/python -m ruff format --check tuner tests benchmarks
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/python -m ruff check tuner tests benchmarks
	$(BIN)/python -m ruff format --check tuner tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/scoring_throughput.py --out results/benchmarks
	$(BIN)/python benchmarks/qft_design.py --out results/benchmarks

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
