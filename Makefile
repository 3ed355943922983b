# One-command entry points. Each creates the virtualenv in .venv when it is missing or
# older than pyproject.toml, so a fresh clone needs nothing installed beforehand.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

# DDS traffic stays on this machine; the test fixtures also pick private domain ids.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: demo compare sweep test bench venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

## Run the paper's experiment headless (lockstep, mode ric) and write its results.
demo: $(STAMP)
	$(VENV)/bin/ric run --mode ric --out runs/demo

## Run the three control laws and regenerate the README's comparison (docs/compare).
compare: $(STAMP)
	$(VENV)/bin/ric compare --out docs/compare
	rm -rf docs/compare/conventional docs/compare/ric docs/compare/consistent

## The stiffness trade-off study of the README (docs/sweep): 12 lockstep runs.
sweep: $(STAMP)
	$(VENV)/bin/ric sweep --out docs/sweep
	rm -rf docs/sweep/runs docs/sweep/configs

## Run the whole test suite.
test: $(STAMP)
	$(VENV)/bin/python -m pytest

## Print the benchmark figures of the control law.
bench: $(STAMP)
	$(VENV)/bin/ric bench law

clean:
	rm -rf $(VENV) build *.egg-info
