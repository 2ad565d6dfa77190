# vtol-sitl: the two commands. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The install again when the build changes, or a source in a package setup.py compiles modules of (the flight core
# and the per-tick path: autopilot.native.COMPILED).
COMPILED_DIRS := autopilot/core autopilot/wire autopilot/shell sim_bridge/plant sim_bridge/sim
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml Makefile setup.py autopilot/native.py $(addsuffix /*.py,$(COMPILED_DIRS)) | cksum | cut -d" " -f1)

.PHONY: demo test lint docs paper bench clean

# Python's bytecode cache (__pycache__, .gitignore'd) even where the environment turns it off: with
# PYTHONDONTWRITEBYTECODE set, each pytest worker compiled and rewrote every test module again (8.8 s of CPU against
# 4.1 s for its collection), and each ground tool and sweep worker the sources it imports.
unexport PYTHONDONTWRITEBYTECODE

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q -e '.[test,docs]'
	@# MAVProxy headless: its declared deps pull GUI packages (wxPython, opencv, vtk) a console run never
	@# imports; what it does import headless (pyserial) comes with the test extras above.
	$(BIN)/python -m pip install -q --no-deps --no-warn-conflicts MAVProxy==1.8.75
	rm -f $(VENV)/.installed-* && touch $@

demo: $(STAMP)
	$(BIN)/python -m gcs_scripts demo --out build/demo --speed 10 $(DEMO_ARGS)

paper: $(STAMP)
	$(BIN)/vtol-paper --out build/paper

bench: $(STAMP)
	$(BIN)/vtol-bench $(BENCH_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(MAKE) docs

# The site (mkdocs.yml, docs/) into build/site; --strict: a warning, or a page naming a module, option or parameter
# that does not exist (docs/hooks.py), fails it. Material's notice about its successor is left out of the log.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# Three pytest-xdist workers on two cores: SITL vehicles claim their own instances (worker K's pinned to core K
# in turn), and a module's tests (which often share one vehicle) stay on one worker (--dist loadscope). The third
# worker takes the CPU the paced vehicles leave idle (the third-party client tests fly at the pace their wall-clock
# timers allow, the fault tests at one that leaves a loaded machine time to command them): with two the cores
# idled a third of the time. --no-loadscope-reorder hands the modules out in
# collection order (the slow clients and SITL modules first, the many short unit modules last to even out the two
# workers' ends) instead of by test count, which leaves the one-test modules (the longest flights) for the end.
# PYTEST_ARGS="-n 0" runs them in one process.
PYTEST_ARGS ?= -n 3 --dist loadscope --no-loadscope-reorder

test: lint
	$(BIN)/python -m pytest $(PYTEST_ARGS); rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing the run" >&2; exit 1; fi; exit $$rc

clean:
	rm -rf $(VENV) build
	rm -f $(addsuffix /*.so,$(COMPILED_DIRS)) $(addsuffix /compiled.json,$(COMPILED_DIRS)) vtol_core__mypyc.*.so  # setup.py's
