# Newcomer commands: `make demo` (set up, then run the paper pipeline on HP-MountainCar-v0)
# and `make test` (set up, then run the test suite). Both work on a fresh machine with
# Python 3.11 and pip: torch is installed first (CPU wheel), only when it is missing.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH_VERSION ?= 2.13.0
DEMO_OUT ?= runs/mountain_car
comma := ,

.PHONY: install install-docs demo demo-quick test test-slow lint type bench docs doc clean

# Set up $(VENV) with the project and the extras $(1): torch first (CPU wheel), only when missing.
define setup_venv
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install --quiet torch==$(TORCH_VERSION)
	$(PY) -m pip install --quiet -e ".[$(1)]"
endef

$(VENV)/.installed: setup.cfg pyproject.toml
	$(call setup_venv,dev)
	touch $@

# The docs extra holds the dev one: one pass sets up both (`make test` then installs nothing).
$(VENV)/.installed-docs: setup.cfg pyproject.toml
	$(call setup_venv,dev$(comma)docs)
	touch $@ $(VENV)/.installed

install: $(VENV)/.installed

install-docs: $(VENV)/.installed-docs

demo: install
	$(VENV)/bin/hp-analyze run --env HP-MountainCar-v0 --out $(DEMO_OUT)

demo-quick: install
	$(VENV)/bin/hp-analyze run --env HP-MountainCar-v0 --out runs/quick --quick

# Two workers (one torch thread each, tests/conftest.py), each taking whole test files, so that
# module fixtures are built once: about half the time of one process on a 2-core machine.
TEST_WORKERS ?= 2

test: install
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test-slow: install
	$(PY) -m pytest -q -m slow

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check sb3_hiddenparam gym_hp_envs tests benchmarks examples scripts docs experiments README.md

type: install
	$(VENV)/bin/mypy

# The benchmark tables, also written as the docs' Results tables (docs/results/benchmarks_*.csv)
bench: install
	$(PY) benchmarks/bench_mountain_car.py --csv docs/results/benchmarks_mountain_car.csv
	$(PY) benchmarks/bench_envs.py --csv docs/results/benchmarks_envs.csv
	$(PY) benchmarks/bench_online_memory.py --csv docs/results/benchmarks_online_memory.csv
	$(PY) benchmarks/bench_pipeline.py --csv docs/results/benchmarks_pipeline.csv
	$(PY) benchmarks/bench_sb3_wrapper.py --threads 1 --csv docs/results/benchmarks_sb3_wrapper.csv
	$(PY) benchmarks/bench_sb3_wrapper.py --env HP-UAVHover-v0 --threads 1 --csv docs/results/benchmarks_sb3_wrapper_uav_hover.csv

# The Sphinx site, warnings as errors (-E: a fresh read, so no warning hides in a cached page);
# the environment pages and the API reference are generated from the code at every build.
docs: install-docs
	$(VENV)/bin/sphinx-build -E -W --keep-going -b html docs docs/_build/html
	@echo "Docs: docs/_build/html/index.html"

doc: docs

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache .mypy_cache docs/_build docs/api docs/environments
