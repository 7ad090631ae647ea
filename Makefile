# peis_ros developer entry points. `make demo` runs the live demo, `make test` the test suite.
# Both create .venv on first use and install the project's dependencies from PyPI into it;
# later runs reuse it (the stamp below is only remade when the dependency files change).

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.peis_ros-installed
ARGS ?=
PYTEST_ARGS ?=
# The suite on two workers (pytest-xdist), a test module at a time each (loadscope: a module's
# shared node, run or build is made once), modules in the order test/conftest.py gives them
# (--no-loadscope-reorder: the linters first on each worker). PYTEST_WORKERS=0: one process.
PYTEST_WORKERS ?= 2
XDIST_WORKERS := -n $(PYTEST_WORKERS) --dist loadscope --no-loadscope-reorder
PYTEST_XDIST := $(if $(filter 0,$(PYTEST_WORKERS)),-p no:xdist,$(XDIST_WORKERS))

# Every ROS process started from here keeps DDS discovery on loopback.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_PYTHON_CHECK_FIELDS := 1
export MPLBACKEND := Agg

.PHONY: test test-busy test-noble noble-venv noble-python demo bench bench-node soak figures venv clean mutation

# Ubuntu 24.04 (Noble) leg: the suite on Python 3.12 with apt's numpy 1.26.4 / scipy 1.11.4
# (requirements-noble.txt), in a venv of its own. Python 3.12: pyenv's 3.12.1, else python3.12
# on PATH; without either, `make test-noble` says so and skips.
NOBLE_VENV ?= .venv-noble
NOBLE_PY := $(NOBLE_VENV)/bin/python
NOBLE_STAMP := $(NOBLE_VENV)/.peis_ros-installed
NOBLE_PYTHON ?= $(firstword $(wildcard $(shell pyenv root 2>/dev/null)/versions/3.12.1/bin/python3.12) \
	$(shell p=$$(command -v python3.12 2>/dev/null) && "$$p" -c '' 2>/dev/null && echo "$$p"))

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_XDIST) $(PYTEST_ARGS)

# The suite with two busy loops beside it at its own priority (a loaded 2-core machine: the
# tests' bounds must hold there too); bench/with_busy_loops.py ends them by PID. Slow.
BUSY_LOOPS ?= 2
test-busy: $(STAMP)
	$(PY) bench/with_busy_loops.py --loops $(BUSY_LOOPS) -- $(PY) -m pytest $(PYTEST_XDIST) $(PYTEST_ARGS)

$(NOBLE_STAMP): requirements.txt requirements-noble.txt setup.py setup.cfg package.xml
	test -x $(NOBLE_PY) || $(NOBLE_PYTHON) -m venv $(NOBLE_VENV)
	$(NOBLE_PY) -m pip install --disable-pip-version-check -q -r requirements-noble.txt
	$(NOBLE_PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	touch $(NOBLE_STAMP)

# The Python 3.12 the Noble leg uses (empty output: none here).
noble-python:
	@echo $(NOBLE_PYTHON)

ifeq ($(strip $(NOBLE_PYTHON)),)
noble-venv test-noble:
	@echo "$@: skipped: no Python 3.12 here (pyenv's 3.12.1 or python3.12 on PATH)"
else
noble-venv: $(NOBLE_STAMP)

test-noble: $(NOBLE_STAMP)
	$(NOBLE_PY) -c 'import sys, numpy, scipy; print("test-noble: Python", sys.version.split()[0], "numpy", numpy.__version__, "scipy", scipy.__version__)'
	$(NOBLE_PY) -m pytest $(PYTEST_XDIST) $(PYTEST_ARGS)
endif

demo: $(STAMP)
	$(PY) -m peis_ros.demo $(ARGS)

bench: $(STAMP)
	$(PY) bench/bench_design.py
	$(PY) bench/bench_streaming.py
	$(PY) bench/bench_callbacks.py
	$(PY) bench/bench_warm_start.py
	$(PY) bench/bench_identify.py

# The node under load against a passthrough node (about 13 minutes): docs/benchmarks.md.
bench-node: $(STAMP)
	$(PY) bench/bench_node.py

# 10^6 samples through the node with retunes (about 8 minutes): docs/reliability.md.
soak: $(STAMP)
	$(PY) bench/soak_node.py --progress

figures: $(STAMP)
	$(PY) -m peis_ros.tools.design_cli figures docs/figures

# Mutation testing of the pure core and the codecs (mutmut), one module at a time, each with
# its own fast tests (setup.cfg [mutmut:tests]) in its own work directory mutants/MODULE/
# (bench/mutation_run.py); verdicts are kept there (a rerun only runs what changed). Long, so
# at the lowest CPU priority: see docs/mutation.md. MUTATION_MODULES=streaming narrows it.
MUTATION_MODULES ?= streaming impulse_train checks plant channels shapers pei sensitivity discrete
mutation: $(STAMP)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements-mutation.txt
	nice -n 19 $(PY) bench/mutation_run.py --mutmut $(VENV)/bin/mutmut $(MUTATION_MODULES)
	$(PY) bench/mutation_summary.py --mutmut $(VENV)/bin/mutmut $(MUTATION_MODULES)

clean:
	rm -rf $(VENV) $(NOBLE_VENV) build install log *.egg-info .pytest_cache .hypothesis mutants
