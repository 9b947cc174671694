# GuideDog. `make demo` runs the main job on its default, `make test` runs every test.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-python test-firmware firmware bench clean

setup: $(STAMP)

# torch goes in first, from its CPU build: anything that pulls torch before it downloads CUDA.
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

# Seeds 16-18: the inelastic leash fails 70 % of paper_route episodes, and comfort is compared
# only on seeds every method finished (seeds 0-1 leave none); 16 and 18 are two such seeds.
demo: setup
	$(PY) evaluate.py --controllers mpc,elastic,inelastic --scenario paper_route --episodes 3 --seed 16 --out results/demo

test: test-python test-firmware

test-python: setup
	$(PY) -m pytest

test-firmware:
	$(MAKE) -C firmware/fcd test

firmware:
	$(MAKE) -C firmware/fcd firmware

bench: setup
	$(PY) bench/env_throughput.py

clean:
	rm -rf results .pytest_cache
	$(MAKE) -C firmware/fcd clean
