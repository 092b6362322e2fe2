# sgreward: set-up and checks. `make test` and `make reproduce` work on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip --disable-pip-version-check -q
OUT    ?= results
SKAB   ?= ../shared/datasets/skab
# Every version of the test environment, as it passed (make lock refreshes it); empty: the
# newest releases (make test-latest).
LOCK   ?= requirements/test-lock.txt
CONSTRAIN := $(if $(LOCK),-c $(LOCK))
EXTRAS := test,sb3,mujoco,dask,optuna,docs,ros,reference
# Bytecode is cached (a machine may set PYTHONDONTWRITEBYTECODE): without it every pytest
# worker rewrites and compiles all test modules again, 1.5-2 s of each one's collection.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: help install test test-fast test-e2e test-latest lock lint typecheck pytest reproduce search bench bench-rl skab sweeps paper-calibrated ant-config demo-ant clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml $(LOCK) | $(BIN)/python
	$(PIP) install $(CONSTRAIN) -e .
	$(BIN)/sgreward compile
	touch $@

$(VENV)/.installed-test: pyproject.toml $(LOCK) | $(BIN)/python
	$(PIP) install $(CONSTRAIN) -e '.[$(EXTRAS)]'
	touch $@

install: $(VENV)/.installed  ## create .venv and install sgreward

lint: $(VENV)/.installed-test  ## ruff lint and format check
	$(BIN)/ruff check src tests benchmarks examples tools
	$(BIN)/ruff format --check src tests benchmarks examples tools

typecheck: $(VENV)/.installed-test  ## mypy --strict on the package, its examples and benchmarks
	$(BIN)/mypy

# Both cores; a free worker takes tests from the other's queue (worksteal: 96-99 s for
# test-fast where whole files per worker took 109-112 s). No test depends on another one
# running in its process.
XDIST  := -n 2 --dist worksteal

pytest: $(VENV)/.installed-test  ## the test suite alone, on both cores
	$(BIN)/python -m pytest -q $(XDIST)

test-fast: $(VENV)/.installed-test  ## the inner loop: pytest without tests/e2e (subprocess, cold-compile, kill-and-resume, wheel, the doc pages run)
	$(BIN)/python -m pytest -q $(XDIST) -m "not slow" --ignore=tests/e2e

test-e2e: $(VENV)/.installed-test  ## tests/e2e alone: the slow tests (subprocesses, cold compiles, kill-and-resume, the wheel, the doc pages run)
	$(BIN)/python -m pytest -q $(XDIST) -m slow tests/e2e

# The kernels compile (an empty numba cache: about a minute on one core) while ruff, mypy
# and the docs take the other core; pytest then loads them from the cache.
test: $(VENV)/.installed-test  ## everything CI runs: ruff, mypy, the docs, pytest
	@$(BIN)/python -m sgreward._warmup > $(VENV)/warmup.log 2>&1 & warm=$$!; \
	$(MAKE) --no-print-directory lint typecheck docs; status=$$?; \
	wait $$warm || status=$$?; cat $(VENV)/warmup.log; \
	[ $$status -eq 0 ] && $(MAKE) --no-print-directory pytest

test-latest:  ## make test on the newest releases of everything (in .venv-latest): breakage seen early
	rm -rf .venv-latest
	grep '^torch==' $(LOCK) > .venv-latest.torch  # the CPU build: the newest torch is a CUDA one
	$(MAKE) test VENV=.venv-latest LOCK=.venv-latest.torch

lock:  ## refresh requirements/test-lock.txt from the newest releases, and show what changed
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	grep '^torch==' $(LOCK) > .venv-lock.torch
	.venv-lock/bin/python -m pip --disable-pip-version-check -q install -c .venv-lock.torch -e '.[$(EXTRAS)]'
	.venv-lock/bin/python tools/write_lock.py .venv-lock requirements/test-lock.txt
	rm -rf .venv-lock .venv-lock.torch

.PHONY: docs
docs: $(VENV)/.installed-test  ## the documentation site into site/ (mkdocs --strict: a broken link fails)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

reproduce: $(VENV)/.installed  ## the paper's experiment, 10 seeds, at the default readings
	$(BIN)/sgreward reproduce --out $(OUT)

search: $(VENV)/.installed-test  ## the search of the readings on Optuna (about an hour)
	$(BIN)/sgreward search configs/searches/readings.toml --out $(OUT)/search

bench: $(VENV)/.installed-test  ## benchmarks against the reference implementation, then SGR as an RL reward
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/rl.py --out $(OUT)/bench

bench-rl: $(VENV)/.installed-test  ## SGR's cost beside Hopper-v5, PathGrid and the SensorAnt, as ratios (about 1 min)
	$(BIN)/python benchmarks/rl.py --out $(OUT)/bench

skab: $(VENV)/.installed  ## calibration on the Skoltech Anomaly Benchmark (SKAB=DIR, a checkout of it)
	$(BIN)/python benchmarks/skab.py --data $(SKAB) --out $(OUT)/skab

sweeps: $(VENV)/.installed-test  ## the sensitivity, reconstruction and restarting-threshold studies (hours)
	$(BIN)/sgreward sweep configs/sweeps/sensitivity.toml --out $(OUT)/sensitivity
	$(BIN)/sgreward sweep configs/sweeps/reconstruction.toml --out $(OUT)/reconstruction
	$(BIN)/sgreward sweep configs/sweeps/restarting-threshold.toml --out $(OUT)/restarting

paper-calibrated: $(VENV)/.installed  ## calibrate the paper's sensors from paved driving; reproduce with it
	$(BIN)/python examples/paved_log.py --out $(OUT)/paved/paved.csv
	$(BIN)/sgreward calibrate $(OUT)/paved/paved.csv --inputs-per-action 100 \
		--range temperature=0:100 --range collision=0:1 --out configs/paper-calibrated.toml \
		--report $(OUT)/paved
	$(BIN)/sgreward reproduce --config configs/paper-calibrated.toml --out $(OUT)/calibrated

ant-config: $(VENV)/.installed-test  ## rebuild configs/ant.toml: PPO on Ant-v5's reward, log its walking, calibrate (~15 min)
	$(BIN)/python examples/ant_sgr.py --stage config --seeds 1 --out $(OUT)/ant --config-out configs/ant.toml

demo-ant: $(VENV)/.installed-test  ## PPO on the self-rewarding MuJoCo Ant, 3 rewards x 3 seeds x 300k steps (~45 min)
	$(BIN)/python examples/ant_sgr.py --out $(OUT)/ant

clean:  ## remove the virtual environment and caches (numba's compiled kernels included)
	rm -rf $(VENV) .venv-latest .venv-lock .pytest_cache .mypy_cache .ruff_cache .hypothesis
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
