# The set-up contract: `make demo` and `make test` each build .venv from scratch if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench clean venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -qq --upgrade "pip==26.3"

# Re-install when the project metadata or the pins change.
$(STAMP)-test: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -qq -c constraints.txt -e ".[test]"
	touch $@ $(STAMP)-base

$(STAMP)-base: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -qq -c constraints.txt -e .
	touch $@

venv: $(STAMP)-base

demo: $(STAMP)-base
	$(BIN)/veil demo

test: $(STAMP)-test
	command -v chromium >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) || echo "chromium not installed: the browser test will skip (fails under CI)"
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/python -m pytest -n 2 -q -rs

lint: $(STAMP)-test
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

bench: $(STAMP)-test
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) out build dist src/*.egg-info
