# Targets are exactly what CI calls (.ci/run). Everything runs inside .venv, created on first use.
PYTHON ?= python3
# The CPU build of PyTorch, installed before the extras so that they do not pull a CUDA build.
TORCH_SPEC ?= torch==2.13.0
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The exact versions the shipped numbers were measured with (scripts/freeze-constraints.py): `make reproduce` installs
# them; `make install` takes the newest versions pyproject.toml allows.
CONSTRAINTS ?= constraints.txt
LOCKED := $(VENV)/.installed-constraints

.PHONY: install reproduce constraints demo test test-e2e test-all lint typecheck check bench clean

# $(call venv_install,PIP_OPTIONS): the system libraries, the venv, the CPU PyTorch, then the project and its extras.
define venv_install
	bash scripts/install-system-deps.sh
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(1) "$(TORCH_SPEC)"
	$(BIN)/python -m pip install -q $(1) -e ".[dev,learn,study,ray,calibrate,web]"
endef

$(STAMP): pyproject.toml scripts/install-system-deps.sh
	$(call venv_install,)
	touch $(STAMP)

# The same install held to $(CONSTRAINTS) (over an existing .venv it moves every package to its pinned version).
$(LOCKED): $(CONSTRAINTS) pyproject.toml scripts/install-system-deps.sh
	$(call venv_install,-c $(CONSTRAINTS))
	touch $(STAMP) $(LOCKED)

install: $(STAMP)

## The main job: the paper end to end with the shipped agents (demonstrations, generalisation test, both simulated
## studies with calibrated people, their predictions, report in out/reproduce/report/index.html), with the package
## versions of constraints.txt. cosurgeon reproduce took 14.4 minutes on 2 cores (plus the install); rerun to resume.
reproduce: $(LOCKED)
	$(BIN)/cosurgeon reproduce --out out/reproduce

## Pin what .venv holds now (after re-measuring): rewrites constraints.txt, which `make reproduce` installs from.
constraints: install
	$(BIN)/python scripts/freeze-constraints.py > $(CONSTRAINTS).tmp
	mv $(CONSTRAINTS).tmp $(CONSTRAINTS)

## A quick look: measure the scripted expert, then record and render an episode.
demo: install
	$(BIN)/cosurgeon expert evaluate --episodes 20
	$(BIN)/cosurgeon render --target far --obstacle physical --out out/episode.mp4

## The test suite CI runs: everything except tests marked slow or e2e.
test: install
	$(BIN)/python -m pytest -n 2 -m "not slow and not e2e" -q

## The end-to-end runs (cosurgeon reproduce --quick and its resume): CI's second step.
test-e2e: install
	$(BIN)/python -m pytest -m e2e -q

## Everything, slow statistical sweeps included.
test-all: install
	$(BIN)/python -m pytest -n 2 -q

lint: install
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

typecheck: install
	$(BIN)/mypy

check: lint typecheck

bench: install
	$(BIN)/cosurgeon bench env

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache .hypothesis
