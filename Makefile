# Two commands do all set-up on a fresh machine (see README):
#   make demo   — create .venv, install gmfloc, run the main job (gmfloc demo)
#   make test   — create .venv, install gmfloc[dev], run ruff, the import contracts and the
#                 default test suite
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test test-slow lint

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/gmfloc demo

lint: $(VENV)/.installed
	$(PY) -m ruff check src tests examples scripts
	# the layers and no import cycles (pyproject.toml [tool.importlinter])
	$(VENV)/bin/lint-imports

test: lint
	$(PY) -m pytest
	# the NumPy reference path of the numba kernels (gmfloc.numerics.kernels), on the numerics tests
	GMFLOC_KERNELS=numpy $(PY) -m pytest -q tests/numerics/test_gaussian.py \
		tests/numerics/test_mi_bound.py tests/filters/test_kalman_exact.py \
		tests/filters/test_linear_exact.py tests/filters/test_robustness.py \
		tests/filters/test_behaviour.py

test-slow: $(VENV)/.installed
	$(PY) -m pytest -m slow
