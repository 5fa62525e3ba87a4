# trustuav: the README's commands.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out
# Test processes (pytest-xdist); the suite is CPU-bound and one process runs one flight at a time.
TEST_WORKERS ?= 2

.PHONY: reproduce test lint format bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## Reproduce the paper's case study into out/.
reproduce: $(STAMP)
	$(BIN)/trustuav reproduce --out $(OUT) --force

## Run the test suite.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

## Benchmark against scipy, python-control and numba; writes benchmarks/RESULTS.md.
$(VENV)/.installed-bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $@

bench: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench.py --markdown benchmarks/RESULTS.md

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache .hypothesis
