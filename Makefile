# sb3-iql developer targets. `make demo` and `make test` set everything up on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
EXTRAS := zoo,plots,cluster,dev

.PHONY: install demo test lint format bench clean clean-cache

$(BIN)/sb3-iql: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[$(EXTRAS)]"
	@touch $@

install: $(BIN)/sb3-iql  ## create .venv and install the package editable with every extra

demo: $(BIN)/sb3-iql  ## the main job: train IQL on GridS20-v0 and print the paper's metrics
	$(BIN)/sb3-iql demo

test: $(BIN)/sb3-iql  ## the test suite (slow tests included; fails if no test ran), on two workers
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

lint: $(BIN)/sb3-iql  ## ruff, ruff format and mypy
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy sb3_iql

format: $(BIN)/sb3-iql
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

bench: $(BIN)/sb3-iql  ## throughput benchmarks (print tables; results go to docs/)
	$(BIN)/python benchmarks/env_step.py
	$(BIN)/python benchmarks/throughput.py

clean-cache:  ## drop numba's compiled caches (a kernel's cache does not see edits of the modules it calls)
	find sb3_iql -path '*__pycache__*' \( -name '*.nbi' -o -name '*.nbc' \) -delete

clean: clean-cache
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache
