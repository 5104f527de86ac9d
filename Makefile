# Every target creates .venv in the repo root when it is missing, from requirements.lock: the
# exact version of every package, direct and transitive (regenerate it with `make lock`).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LATEST := .venv-latest
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup run test test-all test-latest lock golden bench lint clean

setup: $(STAMP)

# A lock newer than the environment rebuilds it from scratch, so that .venv holds the lock's
# packages and nothing else.
$(STAMP): pyproject.toml $(LOCK)
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	touch $(STAMP)

# The main job on the default configuration (configs/experiment.yaml): the pan's initial
# density from the cameras, learning, evaluation, best-achievable grasps, the Figure 15 rows,
# and graspexp's discriminative row (paper §4.5).
# --resume makes it idempotent: a finished run adds nothing, a killed one continues.
run: $(STAMP)
	$(BIN)/graspexp learn pan --resume
	$(BIN)/graspexp evaluate pan --resume
	$(BIN)/graspexp evaluate pan --best-achievable --resume
	$(BIN)/graspexp evaluate pan --discriminative --resume
	$(BIN)/graspexp table runs/pan

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest -q

# requirements.lock from pyproject.toml's ranges and requirements-tools.in: the newest
# versions they allow today, for every platform and Python >= 3.11.
lock: $(STAMP)
	$(BIN)/uv pip compile --quiet --universal --python-version 3.11 --extra test \
	  --upgrade --custom-compile-command "make lock" \
	  pyproject.toml requirements-tools.in -o $(LOCK)

# The drift check: a separate environment with the newest versions pyproject.toml allows
# (no lock), the packages whose newest version differs from the lock, then the tests there.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade -e '.[test]'
	$(LATEST)/bin/python .ci/drift.py $(LOCK) requirements-tools.in
	$(LATEST)/bin/python -m pytest -q -m "not slow" -p no:cacheprovider

# Regenerate the golden trial record of tests/test_records_golden.py, for a change that means to
# change trials (in a commit of its own that says why).
golden: $(STAMP)
	$(BIN)/python tests/test_records_golden.py --update

bench: $(STAMP)
	$(BIN)/python -m bench $(BENCH)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) $(LATEST) .pytest_cache .ruff_cache
