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
	@echo "bench     run the benchmarks (they print their figures)"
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

bench: $(BIN)/python
	$(BIN)/python benchmarks/bench_envelope.py
	$(BIN)/python benchmarks/bench_plant.py
	$(BIN)/python benchmarks/bench_episode.py
	$(BIN)/python benchmarks/bench_mpc.py
	$(BIN)/python benchmarks/bench_sweep.py

reproduce: $(BIN)/python
	$(BIN)/vlm-case reproduce $(if $(QUICK),--quick) --out reproduce

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis build dist src/*.egg-info
