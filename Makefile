# Quick start: `make demo` runs the main job, `make test` the test suite. Both create .venv first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
DEMO_DIR ?= runs/demo

.PHONY: setup demo test test-slow lint format

# The LeRobot plugins (plugins/lerobot_policy_uniact, plugins/lerobot_robot_uniact_sim) are their own
# distributions: LeRobot finds plugins by distribution name.
$(STAMP): pyproject.toml plugins/lerobot_policy_uniact/pyproject.toml plugins/lerobot_robot_uniact_sim/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -e '.[dev]'
	$(PY) -m pip install -e plugins/lerobot_policy_uniact -e plugins/lerobot_robot_uniact_sim
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m uniact_adapt.demo --out $(DEMO_DIR)

test: $(STAMP)
	HF_HUB_OFFLINE=1 $(PY) -m pytest

test-slow: $(STAMP)
	HF_HUB_OFFLINE=1 $(PY) -m pytest -m slow

# ruff, configured in pyproject.toml: the linter and a check that the code is formatted.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .
