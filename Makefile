# erm_planner developer entry points. Everything runs from .venv/ (created and
# kept up to date by scripts/setup.sh; every target below runs it first, and it
# is a ~1 s no-op when nothing changed).
SHELL := /bin/bash
.DEFAULT_GOAL := test

VENV := $(CURDIR)/.venv
PY   := $(VENV)/bin/python
PYTEST_ARGS ?=

# ROS 2 isolation for tests and demos: traffic stays on this machine, and each
# make invocation gets its own random DDS domain unless ROS_DOMAIN_ID is set.
ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
ifeq ($(origin ROS_DOMAIN_ID),undefined)
ROS_DOMAIN_ID := $(shell echo $$(( RANDOM % 100 + 1 )))
endif
export ROS_AUTOMATIC_DISCOVERY_RANGE ROS_DOMAIN_ID
# ament_index (get_package_share_directory) finds packages installed in .venv.
export AMENT_PREFIX_PATH := $(VENV)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
# A guard inherited from another venv's Python would keep the ROS wheels'
# bootstrapper from putting .venv/lib on LD_LIBRARY_PATH.
unexport _ROS_WHEELS_BOOTSTRAP_COMPLETE

.PHONY: help setup test test-unit test-fast lint demo bench bench-drake bench-formulations reliability clean distclean

help:
	@echo "make setup       create or update .venv (every target runs it first)"
	@echo "make test        every test (what CI runs)"
	@echo "make test-unit   the ROS-free unit tier: no DDS, no rclpy, well under a minute"
	@echo "make test-fast   unit + heavy + ROS tests, all but the slow group"
	@echo "make lint        ruff (with the complexity gate) and mypy"
	@echo "make demo | bench | bench-drake | bench-formulations | reliability | clean | distclean"

setup:
	bash scripts/setup.sh

# The test tiers (pytest.ini): test-unit is ROS-free (test/ros/ not collected, no rclpy
# in the process) and runs in well under a minute; test-fast adds the heavy ones and the
# ROS tests that are not slow; test runs everything (what CI runs).
test: setup
	@echo "[make] ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) ROS_AUTOMATIC_DISCOVERY_RANGE=$(ROS_AUTOMATIC_DISCOVERY_RANGE)"
	$(PY) -m pytest -q test $(PYTEST_ARGS)

test-unit: setup
	$(PY) -m pytest -q test --ignore=test/ros -m "not slow and not heavy" $(PYTEST_ARGS)

test-fast: setup
	@echo "[make] ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) ROS_AUTOMATIC_DISCOVERY_RANGE=$(ROS_AUTOMATIC_DISCOVERY_RANGE)"
	$(PY) -m pytest -q test -m "not slow" $(PYTEST_ARGS)

# ruff (pycodestyle, pyflakes, bugbear, pyupgrade; ruff.toml) over the tree and mypy
# (mypy.ini) over the library; .ci/run runs it before the tests.
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

demo: setup
	$(VENV)/bin/erm-plan demo

bench: setup
	$(PY) bench/run_bench.py

# Optional peer baseline (Drake + SNOPT / IPOPT on the identical block NLP) in its own
# venv bench/.venv-drake; never a runtime dependency.
bench-drake: setup
	bash bench/setup-drake.sh
	$(PY) bench/drake_baseline.py $(BENCH_ARGS)

# Every robot's default formulation against the paper's complementarity form (and Drake +
# SNOPT on the block's NLP when bench/.venv-drake exists), interleaved; docs/performance.md.
# BENCH_ARGS: e.g. --models block --runs 5, or --max-sigmas 2 --skip-replay for the slow robots
bench-formulations: setup
	$(PY) bench/formulations.py $(BENCH_ARGS)

# Re-measure the figures of docs/reliability.md (runs the robustness tests).
reliability: setup
	$(PY) scripts/reliability_figures.py --write docs/reliability.md

# Remove the CMake build tree (the installed interfaces stay in .venv).
clean:
	rm -rf build

# Remove everything setup.sh made; the next `make setup` starts from scratch.
distclean: clean
	rm -rf .venv
