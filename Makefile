PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-busy bench docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,dask,web,serial,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/microdex demo

# The suite includes tests/test_docs.py, which builds the documentation site with --strict.
# lint-imports checks the import contracts of pyproject.toml (docs/architecture.md).
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src
	$(BIN)/lint-imports
	$(BIN)/pytest

# The documentation site (MkDocs, Material, mkdocstrings) into site/, warnings as errors.
docs: $(STAMP)
	$(BIN)/mkdocs build --strict

# The test suite with both cores kept busy by two CPU-bound processes, as on a shared CI machine.
test-busy: $(STAMP)
	@hogs=""; for i in 1 2; do $(BIN)/python -c 'while True: pass' & hogs="$$hogs $$!"; done; \
	trap 'kill $$hogs' EXIT; $(MAKE) --no-print-directory test

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build site src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
