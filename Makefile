# fsi: set-up, demo, tests and benchmarks. Every target creates .venv when it is missing.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
MPIEXEC := $(VENV)/bin/mpiexec
NP    ?= 2
# pytest worker processes of the serial suite (pytest-xdist; 0: in this process)
TEST_WORKERS ?= 2
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1

# First Python >= 3.12 that really runs (a pyenv shim may exist but fail).
PYTHON_CANDIDATES := python3.14 python3.13 python3.12 python3 \
	$(wildcard $(shell pyenv root 2>/dev/null)/versions/3.1[2-9]*/bin/python3)
FIND_PYTHON = for p in $(PYTHON_CANDIDATES); do \
	  if $$p -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; then \
	    echo $$p; break; fi; done

.PHONY: venv demo demo-solid test test-serial test-mpi test-all bench lint clean paper

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	@set -e; py=$$($(FIND_PYTHON)); \
	if [ -z "$$py" ]; then \
	  echo "error: no Python >= 3.12 found (tried: $(PYTHON_CANDIDATES)); install one and retry" >&2; exit 1; fi; \
	if [ ! -x $(PY) ]; then echo "creating $(VENV) with $$py"; $$py -m venv $(VENV); fi
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $@

demo: venv
	$(MPIEXEC) -n $(NP) $(PY) demos/soft_wing_fsi.py --out results/soft_wing_fsi

demo-solid: venv
	$(PY) demos/soft_wing_morphing.py --out results/soft_wing_morphing

# Serial suite (everything not slow, spread over $(TEST_WORKERS) processes), then the
# MPI-marked tests on $(NP) ranks.
test: test-serial test-mpi

test-serial: venv
	$(PY) -m pytest -m "not slow" -q -n $(TEST_WORKERS)

test-mpi: venv
	$(MPIEXEC) -n $(NP) tests/rank0_output.sh $(PY) -m pytest -m "mpi and not slow" -q -p no:cacheprovider

test-all: venv
	$(PY) -m pytest -q -n $(TEST_WORKERS)
	$(MPIEXEC) -n $(NP) tests/rank0_output.sh $(PY) -m pytest -m mpi -q -p no:cacheprovider

bench: venv
	$(PY) bench/run.py --out results/bench
	$(VENV)/bin/mpiexec -n 2 $(PY) bench/run.py --fluid --out results/bench
	$(VENV)/bin/mpiexec -n 2 $(PY) bench/run.py --glider coarse default --out results/bench

# The paper's whole study on the coarse preset (cached: a rerun skips what is done), then its
# report and figures copied to docs/paper/ (the README's gallery). Exit code 3 (some points
# did not converge; the report says which) still copies the report and counts as done.
# `make paper PAPER_PRESET=tiny` runs the whole chain in about two minutes.
PAPER_PRESET ?= coarse
paper: venv
	@rc=0; $(MPIEXEC) -n $(NP) $(VENV)/bin/fsi study paper --preset $(PAPER_PRESET) --out results/paper \
	  || rc=$$?; \
	if [ $$rc -ne 0 ] && [ $$rc -ne 3 ]; then exit $$rc; fi; \
	rm -rf docs/paper && mkdir -p docs/paper && \
	cp -r results/paper/report.md results/paper/figures docs/paper/ && \
	echo "report: results/paper/report.md (html: report.html), copied to docs/paper/"

lint: venv
	$(VENV)/bin/ruff check fsi tests demos bench

clean:
	rm -rf results .pytest_cache build *.egg-info
