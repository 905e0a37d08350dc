# Two commands for a new user: `make demo` and `make test`. Each creates a venv first.
# `make test` is the fast tier (a few minutes); `make test-all` adds the `slow` marker's tier.
# PY picks the interpreter (default python3); its exact tested versions come from
# requirements/py3XX.txt (pip constraints), e.g. `PY=python3.12 make test` -> .venv312.
PY ?= python3
PYVER := $(shell $(PY) -c 'import sys; print(f"{sys.version_info[0]}{sys.version_info[1]}")')
VENV ?= $(if $(filter 311,$(PYVER)),.venv,.venv$(PYVER))
BIN := $(VENV)/bin
# 3.13 uses the 3.12 file (the same current releases); a newer Python installs unconstrained.
CONSTRAINTS := $(firstword $(wildcard requirements/py$(PYVER).txt) $(if $(filter 313,$(PYVER)),requirements/py312.txt))
PIP_C := $(if $(CONSTRAINTS),-c $(CONSTRAINTS))

.PHONY: install install-test demo test test-all bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

install: $(BIN)/python
	$(BIN)/pip install -q $(PIP_C) -e .

install-test: $(BIN)/python
	$(BIN)/pip install -q $(PIP_C) -e ".[test]"

demo: install
	$(BIN)/python train.py
	$(BIN)/python evaluate.py --k 20

# Both tiers run on two pytest workers (pytest-xdist), one test file per worker at a time.
XDIST := -n 2 --dist loadfile

test: install-test
	$(BIN)/python -m pytest tests -m "not slow" $(XDIST)

test-all: install-test
	$(BIN)/python -m pytest tests $(XDIST) --durations=15

# `make bench OLD=/path/to/older/checkout` also times that checkout and this one back to back.
bench: install
	$(BIN)/python benchmarks/run.py --dataset sdd --data-root $${DPIU_DATA:-../shared/data} --checkpoint checkpoints/sdd --json results/bench_sdd.json
	$(if $(OLD),$(BIN)/python benchmarks/compare.py --old $(OLD) --new . --data-root $${DPIU_DATA:-../shared/data} --checkpoint checkpoints/sdd --json results/bench_compare.json)
	$(if $(OLD),$(BIN)/python benchmarks/compare.py --old $(OLD) --new . --data-root $${DPIU_DATA:-../shared/data} --own-checkpoints --json results/bench_compare_shipped.json)

clean:
	rm -rf runs
