# Two commands for a new user: `make demo` and `make test`. Each creates ./.venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: install install-test demo test bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

install: $(BIN)/python
	$(BIN)/pip install -q -e .

install-test: $(BIN)/python
	$(BIN)/pip install -q -e ".[test]"

demo: install
	$(BIN)/python train.py
	$(BIN)/python evaluate.py --k 20

test: install-test
	$(BIN)/python -m pytest tests

bench: install
	$(BIN)/python benchmarks/run.py --dataset sdd --data-root $${DPIU_DATA:-../shared/data} --checkpoint checkpoints/sdd --json results/bench_sdd.json

clean:
	rm -rf runs
