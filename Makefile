# Two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint setup clean reliability-table bench

$(STAMP): pyproject.toml setup.py learners/_rbf_fused.c framework/_rk4.c framework/_float64_buffer.h robots/_leg_kinematics.c robots/_ground_wrench.c framework/_contact_admm.c  # the C parts
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch pinned first: the CPU build on this machine's disk; an unpinned torch pulls a CUDA build
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev,all]'
	touch $(STAMP)

setup: $(STAMP)

run: $(STAMP)
	$(BIN)/pinrl-train $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/pytest -q -n auto $(PYTEST_ARGS)  # one worker per core (pytest-xdist)

# docs/reliability.md: every bad-input and fault case, expected and observed, from the tests
reliability-table: $(STAMP)
	$(BIN)/pytest -q tests/framework/test_reliability.py tests/framework/test_cli.py \
		tests/framework/test_sweep.py tests/framework/test_starts.py \
		tests/framework/test_evaluation.py tests/robots/test_underactuated.py \
		tests/framework/test_gym.py tests/framework/test_baseline.py tests/framework/test_monitor.py \
		tests/framework/test_swingup.py \
		--reliability-table docs/reliability.md

bench: $(STAMP)
	$(BIN)/pinrl-bench

clean:
	rm -rf $(VENV) build *.egg-info
