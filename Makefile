# trustuav: the README's commands.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out
# Test processes (pytest-xdist); the suite is CPU-bound and one process runs one flight at a time.
TEST_WORKERS ?= 2

.PHONY: reproduce test test-slow test-all lint format bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	@echo "installing trustuav and its dependencies into $(VENV) (about 1.5 minutes on a fresh machine)"
	$(BIN)/python -m pip install --progress-bar on -e '.[dev]'
	touch $(STAMP)

## Reproduce the paper's case study into out/.
reproduce: $(STAMP)
	$(BIN)/trustuav reproduce --out $(OUT) --force
	@echo "the trustuav command is $(BIN)/trustuav; '. $(VENV)/bin/activate' puts it on PATH"

## Run the test suite (the tests marked slow are left out: make test-slow, or make test-all).
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

## Benchmark against scipy, python-control and numba; writes $(OUT)/bench.md (copy it over
## benchmarks/RESULTS.md, the tracked record, to update that).
$(VENV)/.installed-bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $@

bench: $(VENV)/.installed-bench
	mkdir -p $(OUT)
	$(BIN)/python benchmarks/bench.py --markdown $(OUT)/bench.md

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache .hypothesis
