# The README's two commands: `make demo` and `make test`.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: install demo lint test test-slow bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $(STAMP)

demo: install
	$(BIN)/contactsos demo --out out

lint: install
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check tests benchmarks
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -q

test-slow: install
	$(BIN)/python -m pytest -q -m slow

bench: install
	$(BIN)/python benchmarks/sdp_sizes.py --quartic
	$(BIN)/python benchmarks/simulate_bench.py
	$(BIN)/python benchmarks/sweep_bench.py
	$(BIN)/python benchmarks/dask_bench.py
	$(BIN)/python benchmarks/sparsity_bench.py --modes dense,chordal
	$(BIN)/python benchmarks/convergence_bench.py
	$(BIN)/python benchmarks/projection_bench.py

clean:
	rm -rf out .pytest_cache
