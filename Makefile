# lstm-planner: the two commands a newcomer needs are `make demo` and `make test`.
SHELL := /bin/bash
.DEFAULT_GOAL := help
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.requirements-installed
RUN := scripts/with_env.sh

.PHONY: help setup build demo test test-all lint bench clean

help:
	@echo "make demo      plan a path with the shipped model on a built-in map (sets up first)"
	@echo "make test      run the test suite (sets up first); make test-all adds slow tests"
	@echo "make lint      ruff (style, pyflakes, import order) and mypy; make test runs it first"
	@echo "make setup     create .venv with every dependency and colcon-build into install/"
	@echo "make bench     run every benchmark script (figures printed; not tests)"

# The venv is rebuilt only when requirements.txt changes.
$(STAMP): requirements.txt
	@test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	set -o pipefail; $(VENV)/bin/pip install --disable-pip-version-check -q \
	  -r requirements.txt 2>&1 | { grep -v "^WARNING: Location" || true; }
	$(VENV)/bin/python -c "import rclpy, torch, ompl, numpy, scipy"
	@touch $@

setup: $(STAMP) build

build: $(STAMP)
	@$(RUN) colcon build --event-handlers console_cohesion- console_stderr- \
	  --cmake-args -DPython3_EXECUTABLE=$(abspath $(VENV))/bin/python3 >/dev/null \
	  || (echo "colcon build failed; see log/latest_build" >&2; exit 1)
	@echo "colcon build: ok (install/)"

demo: setup
	$(RUN) demo --out out/demo

# Optional extras (the Ray dataset backend): installed for the tests, not by `make setup`.
RAY_STAMP := $(VENV)/.requirements-ray-installed
$(RAY_STAMP): requirements-ray.txt $(STAMP)
	set -o pipefail; $(VENV)/bin/pip install --disable-pip-version-check -q \
	  -r requirements-ray.txt 2>&1 | { grep -v "^WARNING: Location" || true; }
	@touch $@

# The lint and type gate's tools (requirements-dev.txt): installed for the tests, not by setup.
DEV_STAMP := $(VENV)/.requirements-dev-installed
$(DEV_STAMP): requirements-dev.txt $(STAMP)
	set -o pipefail; $(VENV)/bin/pip install --disable-pip-version-check -q \
	  -r requirements-dev.txt 2>&1 | { grep -v "^WARNING: Location" || true; }
	@touch $@

# ruff over the whole tree, mypy over both Python packages (settings: pyproject.toml).
lint: $(DEV_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test: lint setup $(RAY_STAMP)
	$(RUN) python -m pytest test -q

# test-all adds the tests marked slow (the copied-workspace build, the training quick mode).
test-all: lint setup $(RAY_STAMP)
	$(RUN) python -m pytest test -q -m "slow or not slow"

# Every benchmark script, one after another (each prints its figures; none is a test).
# bench_scale_out needs the Ray backend; the ROS ones start planner_node from install/.
BENCH_OUT ?= benchmark
bench: setup $(RAY_STAMP)
	$(RUN) python scripts/bench_dataset.py
	$(RUN) python scripts/teacher_consistency.py
	$(RUN) lstm-planner benchmark --out-dir $(BENCH_OUT)
	$(RUN) python scripts/bench_map_families.py
	$(RUN) python scripts/bench_scale_out.py
	$(RUN) python scripts/bench_ros_latency.py --json $(BENCH_OUT)/ros_latency.json
	$(RUN) python scripts/bench_replan.py --json $(BENCH_OUT)/replan.json

clean:
	rm -rf build install log
