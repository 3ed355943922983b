# One-command entry points. Each creates the virtualenv in .venv when it is missing or
# older than pyproject.toml (or the interface packages of interfaces/), so a fresh clone
# needs nothing installed beforehand but Python 3.11, a C/C++ compiler, make and CMake.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

# DDS traffic stays on this machine; the test fixtures also pick private domain ids.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: demo compare sweep test test-fast lint bench venv clean

venv: $(STAMP)

# The message packages the registry lacks (tf2_msgs: /tf, /tf_static) are built from
# interfaces/ into the venv after the rest (interfaces/build.sh; about 15-30 s on 2 cores).
INTERFACES := interfaces/build.sh interfaces/requirements-build.txt interfaces/cmake/ric_interfaces.cmake \
	$(wildcard interfaces/*/package.xml interfaces/*/CMakeLists.txt interfaces/*/pyproject.toml \
	interfaces/*/msg/*.msg)

$(STAMP): pyproject.toml $(INTERFACES)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	bash interfaces/build.sh $(VENV)/bin/python
	touch $(STAMP)

## Run the paper's experiment headless (lockstep, mode ric) and write its results
## (runs/demo is the demo's own folder: each demo writes it anew; a bag is never
## written over, so the last one goes first).
demo: $(STAMP)
	rm -rf runs/demo
	$(VENV)/bin/ric run --mode ric --out runs/demo

## Run the three control laws and regenerate the comparison of docs/results.md and the
## README's animation (docs/compare).
compare: $(STAMP)
	$(VENV)/bin/ric compare --out docs/compare
	rm -rf docs/compare/conventional docs/compare/ric docs/compare/consistent

## The studies of docs/results.md (docs/sweep), 42 lockstep runs: the stiffness trade-off
## (joint impedance factor x projection), and what limits it: the force filter, the rate.
## Each study's table (runs.csv, study.json) is removed before and after: a sweep reuses
## the rows of a table it finds (they would be stale after a change of the code).
RM_SWEEP_TABLES = find docs/sweep \( -name runs.csv -o -name study.json \) -delete
sweep: $(STAMP)
	$(RM_SWEEP_TABLES)
	$(VENV)/bin/ric sweep --out docs/sweep
	$(VENV)/bin/ric sweep --out docs/sweep/filter --axis factor=1,10,30,100 \
		--axis ric_controller.force_filter_tau_s=0.01,0.05,0.2 \
		--axis ric_controller.mode=ric,consistent
	$(VENV)/bin/ric sweep --out docs/sweep/rate --axis ric_sim.rate_hz=1000,2000,4000 \
		--axis ric_controller.force_filter_tau_s=0.05,0.2 --axis factor=30
	rm -rf docs/sweep/runs docs/sweep/configs docs/sweep/*/runs docs/sweep/*/configs
	$(RM_SWEEP_TABLES)

## Lint (ruff check, ruff format --check, mypy), then run the whole test suite: every test
## but the serial ones on TEST_JOBS workers (pytest-xdist; each worker and each run in it
## takes a private ROS domain of its own; a file's tests on one worker, so that a module's
## shared run is made once), then the serial ones alone (test/tiers.py: those whose
## subject is a wall-clock timing). Both parts run; either failing fails the target.
TEST_JOBS ?= 2
test: lint
	$(VENV)/bin/python -m pytest -n $(TEST_JOBS) --dist loadfile -m "not serial"; parallel=$$?; \
	$(VENV)/bin/python -m pytest -m serial; serial=$$?; \
	test $$parallel -eq 0 -a $$serial -eq 0

## The unit tier alone (test/tiers.py): pure functions and in-process objects, no ROS
## context and no process, in about a minute; `make test` runs every tier.
test-fast: $(STAMP)
	$(VENV)/bin/python -m pytest -m unit -q

## The linter, the formatter's check and the type checker (configured in pyproject.toml);
## `.venv/bin/ruff format .` formats a change before it is committed.
lint: $(STAMP)
	$(VENV)/bin/ruff check ric_controller ric_sim ric_msgs_py ric_bringup ric_state_publisher ric_lab test
	$(VENV)/bin/ruff format --check ric_controller ric_sim ric_msgs_py ric_bringup ric_state_publisher ric_lab test
	$(VENV)/bin/mypy

## Print the benchmark figures of the control law.
bench: $(STAMP)
	$(VENV)/bin/ric bench law

clean:
	rm -rf $(VENV) build *.egg-info interfaces/*/build
