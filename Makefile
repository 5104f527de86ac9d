# Every target creates .venv in the repo root when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup run test test-all bench lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The main job on the default configuration (configs/experiment.yaml): the pan's initial
# density from the cameras, learning, evaluation, best-achievable grasps, the Figure 15 rows.
# --resume makes it idempotent: a finished run adds nothing, a killed one continues.
run: $(STAMP)
	$(BIN)/graspexp learn pan --resume
	$(BIN)/graspexp evaluate pan --resume
	$(BIN)/graspexp evaluate pan --best-achievable --resume
	$(BIN)/graspexp table runs/pan

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m bench $(BENCH)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
