# Set-up and entry points. Every target creates or refreshes the virtual environment first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test test-all validate bench setup-mpi

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,pardiso]"
	touch $@

# MPI, PETSc with hypre and MUMPS, mpi4py and petsc4py (the petsc-* solvers, mpiexec runs).
setup-mpi: $(VENV)/.installed
	VENV=$(VENV) sh scripts/setup-mpi.sh

demo: $(VENV)/.installed
	$(BIN)/pycpm run dam-break --out runs/dam-break
	$(BIN)/pycpm plot runs/dam-break

test: $(VENV)/.installed
	$(BIN)/python -m pytest -q

test-all: $(VENV)/.installed
	$(BIN)/python -m pytest -q -m "slow or not slow"

# Every validation at its coarse resolution (tables, figures and report.md under runs/validation/).
validate: $(VENV)/.installed
	$(BIN)/pycpm validate --all --resolution coarse

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/bench_operators.py
