# Developer targets. Every target uses the project-local virtual environment .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: help install test lint smoke bench reproduce demo clean

help:
	@echo "install   create $(VENV) with the dev extras"
	@echo "test      run the test suite"
	@echo "lint      ruff check, ruff format --check, mypy"
	@echo "smoke     the demo end to end"
	@echo "bench     run every benchmark (they print their figures; VLM_MODEL=... adds bench_vlm)"
	@echo "reproduce the paper's closed-loop evidence into reproduce/ (QUICK=1: the subset)"

$(BIN)/python:
	$(PY) -m venv $(VENV)

install: $(BIN)/python
	$(BIN)/pip install -e ".[dev]"

test: $(BIN)/python
	$(BIN)/python -m pytest

lint: $(BIN)/python
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

smoke demo: $(BIN)/python
	$(BIN)/vlm-case demo

# Every benchmark; bench_vlm.py needs a checkpoint: make bench VLM_MODEL=path-or-hub-id.
BENCHMARKS := $(filter-out benchmarks/bench_vlm.py,$(wildcard benchmarks/bench_*.py))

bench: $(BIN)/python
	@for bench in $(BENCHMARKS); do echo "== $$bench"; $(BIN)/python $$bench || exit 1; done
	$(if $(VLM_MODEL),$(BIN)/python benchmarks/bench_vlm.py --model $(VLM_MODEL),@echo "== benchmarks/bench_vlm.py skipped (set VLM_MODEL)")

reproduce: $(BIN)/python
	$(BIN)/vlm-case reproduce $(if $(QUICK),--quick) --out reproduce

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis build dist src/*.egg-info
