# Two commands do all set-up on a fresh machine (see README):
#   make demo   — create .venv, install gmfloc[fast] (only what the demo needs), run the
#                 main job (gmfloc demo)
#   make test   — create .venv, install gmfloc[dev], run ruff, the import contracts and the
#                 default test suite
#   make smoke-py310 — the oldest supported Python (3.10, ROS 2 Humble's): a venv of its
#                 own with gmfloc[test] (no numba, dask, rosbags), and a fast subset of the tests
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test test-slow lint smoke-py310

$(VENV)/.created:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	touch $@

# the demo: the library and numba (the fast extra), nothing of the developers' tools
$(VENV)/.installed-demo: pyproject.toml $(VENV)/.created
	$(PY) -m pip install --quiet -e ".[fast]"
	touch $@

$(VENV)/.installed: pyproject.toml $(VENV)/.created
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $@

demo: $(VENV)/.installed-demo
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
		tests/filters/test_behaviour.py tests/numerics/test_reduction.py \
		tests/filters/test_reduce.py

test-slow: $(VENV)/.installed
	$(PY) -m pytest -m slow

# the oldest supported Python: a fresh venv (gmfloc installed as a wheel, only the test
# extra) and the fast tests of the library, the numerics and the command line (~2 min)
# the first Python 3.10 found: on PATH, else a pyenv install (whose python3.10 shim works
# only when 3.10 is among pyenv's selected versions), else the system's
PY310 ?= $(shell for p in python3.10 $${PYENV_ROOT:-$$HOME/.pyenv}/versions/3.10*/bin/python3.10 \
	/usr/local/bin/python3.10 /usr/bin/python3.10; do \
	"$$p" -c 'import sys; assert sys.version_info[:2] == (3, 10)' 2>/dev/null && \
	{ echo "$$p"; break; }; done)
VENV310 ?= .venv310
SMOKE ?= tests/test_packaging.py tests/test_files.py tests/numerics tests/filters/test_kalman_exact.py \
	tests/filters/test_linear_exact.py tests/filters/test_registry.py tests/cli/test_bad_input.py \
	tests/studies/test_montecarlo.py tests/filters/test_predict_dt.py
smoke-py310:
	@test -n "$(PY310)" || { echo "smoke-py310: no Python 3.10 found (set PY310=...)"; exit 1; }
	rm -rf $(VENV310)
	$(PY310) -m venv $(VENV310)
	$(VENV310)/bin/python -m pip install --quiet --upgrade pip
	$(VENV310)/bin/python -m pip install --quiet ".[test]"
	$(VENV310)/bin/python --version
	$(VENV310)/bin/python -m pytest -q -p no:cacheprovider $(SMOKE)
