# peis_ros developer entry points. `make demo` runs the live demo, `make test` the test suite.
# Both create .venv on first use and install the project's dependencies from PyPI into it;
# later runs reuse it (the stamp below is only remade when the dependency files change).

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.peis_ros-installed
ARGS ?=
PYTEST_ARGS ?=

# Every ROS process started from here keeps DDS discovery on loopback.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_PYTHON_CHECK_FIELDS := 1
export MPLBACKEND := Agg

.PHONY: test test-noble noble-venv noble-python demo bench bench-node soak figures venv clean mutation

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
	$(PY) -m pytest $(PYTEST_ARGS)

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
	$(NOBLE_PY) -m pytest $(PYTEST_ARGS)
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
	$(PY) -m peis_ros.design figures docs/figures

# Mutation testing of the pure core and the codecs (mutmut, configured in setup.cfg), one
# module at a time; results are cached in mutants/ (a rerun only runs what changed). Long: see
# docs/mutation.md. MUTATION_MODULES=streaming narrows it.
MUTATION_MODULES ?= sensitivity discrete channels impulse_train pei shapers plant streaming
mutation: $(STAMP)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements-mutation.txt
	# mutmut's copy of the package (mutated, so not ament style): no linter or colcon walks it.
	mkdir -p mutants && touch mutants/AMENT_IGNORE mutants/COLCON_IGNORE
	for module in $(MUTATION_MODULES); do \
		HYPOTHESIS_PROFILE=ci $(VENV)/bin/mutmut run --max-children 2 "peis_ros.$$module.*" \
			> /dev/null || exit 1; \
	done
	$(PY) bench/mutation_summary.py --mutmut $(VENV)/bin/mutmut

clean:
	rm -rf $(VENV) $(NOBLE_VENV) build install log *.egg-info .pytest_cache .hypothesis mutants
