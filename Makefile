# GuideDog. `make demo` runs the main job on its default, `make test` runs every test.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-fast test-python test-firmware firmware bench clean

setup: $(STAMP)

# torch goes in first, from its CPU build: anything that pulls torch before it downloads CUDA.
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

# Table I's three methods on paper_route seeds 16-18 (a few minutes on two cores), run afresh.
demo: setup
	$(PY) evaluate.py --controllers mpc,elastic,inelastic --scenario paper_route --episodes 3 --seed 16 --out results/demo --fresh

test: test-python test-firmware

test-python: setup
	$(PY) -m pytest

# every Python test but those marked slow (over ~10 s each)
test-fast: setup
	$(PY) -m pytest -m "not slow"

test-firmware:
	$(MAKE) -C firmware/fcd test

firmware:
	$(MAKE) -C firmware/fcd firmware

bench: setup
	$(PY) bench/env_throughput.py

clean:
	rm -rf results .pytest_cache
	$(MAKE) -C firmware/fcd clean
