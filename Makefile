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

.PHONY: test demo bench bench-node soak figures venv clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

demo: $(STAMP)
	$(PY) -m peis_ros.demo $(ARGS)

bench: $(STAMP)
	$(PY) bench/bench_design.py
	$(PY) bench/bench_streaming.py
	$(PY) bench/bench_callbacks.py
	$(PY) bench/bench_identify.py

# The node under load against a passthrough node (about 13 minutes): docs/benchmarks.md.
bench-node: $(STAMP)
	$(PY) bench/bench_node.py

# 10^6 samples through the node with retunes (about 8 minutes): docs/reliability.md.
soak: $(STAMP)
	$(PY) bench/soak_node.py --progress

figures: $(STAMP)
	$(PY) -m peis_ros.design figures docs/figures

clean:
	rm -rf $(VENV) build install log *.egg-info .pytest_cache .hypothesis
