# The two commands of the README: `make demo` and `make test`. `make bench` runs the benchmarks.
# Everything installs into .venv; nothing is installed by hand.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= runs/demo

.PHONY: demo test lint typecheck contracts unit bench clean

$(STAMP): pyproject.toml scripts/ensure-system.sh scripts/compile-kernels.py
	@scripts/ensure-system.sh
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python scripts/compile-kernels.py
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/viewatlas learn --out $(OUT)

test: lint typecheck contracts unit

lint: $(STAMP)
	$(BIN)/ruff check framework plugins tests bench docs scripts
	$(BIN)/ruff format --check framework plugins tests bench docs scripts

typecheck: $(STAMP)
	$(BIN)/mypy

contracts: $(STAMP)
	$(BIN)/lint-imports

unit: $(STAMP)
	$(BIN)/pytest

bench: $(STAMP)
	$(BIN)/python bench/sensor.py --json --quiet
	$(BIN)/python bench/learn.py --json --quiet
	$(BIN)/python bench/loop_search.py --json
	$(BIN)/python bench/encoder.py --json --quiet
	$(BIN)/python bench/heavy_change.py --json --quiet
	$(BIN)/python bench/memory.py --json --quiet
	$(BIN)/python bench/camera.py --json
	$(BIN)/python bench/espp.py --json --quiet
	$(BIN)/python bench/replay.py --json --quiet

clean:
	rm -rf $(VENV) runs .mypy_cache .ruff_cache .pytest_cache .import_linter_cache
