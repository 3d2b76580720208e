# Two entry points: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test docs lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@echo "compiling the Numba kernels once (about a minute); the first fit then loads them"
	$(VENV)/bin/taylorid compile
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/taylorid demo --out demo-output

# Two workers (CI has two cores), each given whole test files, so that a module's
# fixtures are computed once; one BLAS thread each, so that they do not oversubscribe
# the cores (two workers of two threads ran the suite slower than one worker).
test: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
		$(PY) -m pytest -q -n 2 --dist loadfile

docs: $(STAMP)
	$(VENV)/bin/sphinx-build -W --keep-going -b html docs docs/_build/html

bench: $(STAMP)
	$(PY) benchmarks/run.py
	OPENBLAS_THREAD_TIMEOUT=4 $(PY) benchmarks/io_fit.py
	OPENBLAS_THREAD_TIMEOUT=4 $(PY) benchmarks/io_stages.py
	OPENBLAS_THREAD_TIMEOUT=4 $(PY) benchmarks/io_scale.py --samples 1e6
	OPENBLAS_THREAD_TIMEOUT=4 $(PY) benchmarks/first_fit.py

clean:
	rm -rf $(VENV) demo-output .pytest_cache docs/_build docs/auto_examples docs/generated
