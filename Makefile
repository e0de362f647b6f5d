# Quick start: `make demo` runs the main job, `make test` the test suite. Both create .venv first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
DEMO_DIR ?= runs/demo
# Test processes: one per core of the 2-core machine the suite is sized for (`make test TEST_WORKERS=0` runs it in this process).
TEST_WORKERS ?= 2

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

# --dist worksteal: an idle process takes tests queued for the busy one (8 min 30 s on 2 cores,
# against 9 min 17 s with each file's tests kept in one process).
test: $(STAMP)
	HF_HUB_OFFLINE=1 $(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal

test-slow: $(STAMP)
	HF_HUB_OFFLINE=1 $(PY) -m pytest -m slow

# ruff, configured in pyproject.toml: the linter and a check that the code is formatted.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .
