# The set-up contract: `make demo` and `make test` each build .venv from scratch if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip
STAMP  := $(VENV)/.installed
SMOKE  := build/smoke-venv

.PHONY: demo test lint bench smoke references fidelity clean venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -qq --upgrade "pip==26.3"

# Re-install when the project metadata or the pins change.
$(STAMP)-test: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -qq -c constraints.txt -e ".[test]"
	touch $@ $(STAMP)-base

$(STAMP)-base: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -qq -c constraints.txt -e ".[batch,report,augment]"
	touch $@

venv: $(STAMP)-base

demo: $(STAMP)-base
	$(BIN)/veil demo

test: $(STAMP)-test
	command -v chromium >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) || echo "chromium not installed: the browser test will skip (fails under CI)"
	$(MAKE) --no-print-directory lint
	$(BIN)/python -m pytest -n 2 -q -rs

lint: $(STAMP)-test
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	PYTHONPATH=src $(BIN)/lint-imports

# The wheel and sdist in a fresh venv beside a neighbour pinned elsewhere (numpy<2.4, pandas<3).
smoke: $(STAMP)-test
	rm -rf dist $(SMOKE)
	$(BIN)/python -m build --outdir dist . >build-log.tmp 2>&1 || (cat build-log.tmp; exit 1)
	$(PYTHON) -m venv $(SMOKE)
	$(SMOKE)/bin/python -m pip install -qq "$$(ls dist/veil-*.whl)[batch]" "numpy<2.4" "pandas<3"
	cd build && ./smoke-venv/bin/python ../tests/smoke.py ../dist

# The Mitsuba 3 reference suite (about 1.5 h on one free core) and the fidelity page.
MITSUBA_VENV ?= .venv-mitsuba
LIBLLVM ?= /usr/lib/x86_64-linux-gnu/libLLVM-19.so
$(MITSUBA_VENV)/bin/python:
	$(PYTHON) -m venv $(MITSUBA_VENV)
	$(MITSUBA_VENV)/bin/python -m pip install -qq -c constraints.txt mitsuba drjit scikit-image numpy

references: $(MITSUBA_VENV)/bin/python
	test -e $(LIBLLVM) || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19)
	DRJIT_LIBLLVM_PATH=$(LIBLLVM) nice -n 10 $(MITSUBA_VENV)/bin/python benchmarks/render_references.py
	DRJIT_LIBLLVM_PATH=$(LIBLLVM) nice -n 10 $(MITSUBA_VENV)/bin/python benchmarks/render_glow.py

fidelity: $(STAMP)-test
	$(BIN)/python benchmarks/fidelity_report.py

bench: $(STAMP)-test
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) out build dist src/*.egg-info
