# Two commands from a fresh clone: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: demo test bench lint clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[plot]'
	$(PY) -m firmware_sim.vehicle.aot build
	touch $@

$(TEST_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[test,plot,cluster]'
	$(PY) -m firmware_sim.vehicle.aot build
	touch $(STAMP) $@

# A SITL and the ground station flying the bridge-inspection plan over the radio links;
# tlogs, plot and summary in demo-out/. (`amphib-sitl demo` runs the physics scenarios.)
demo: $(STAMP)
	$(PY) -m gcs.demo --out demo-out

# One worker per core, each test file on one worker (its module fixtures built once): the
# suite is CPU-bound now that the ground station's flights run in lockstep.
# OpenBLAS on one thread: its spinning workers would take CPU from the other test worker.
test: $(TEST_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -n auto --dist loadfile

bench: $(TEST_STAMP)
	$(PY) -m benchmarks

lint: $(TEST_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) build *.egg-info

# The campaign report's browser test (tests/test_campaign_report.py) opens report.html in
# headless Chromium from the system packages: installed here as root, or with sudo; where
# neither can, make stops with one line saying so (the test is never skipped).
.PHONY: chromium
$(TEST_STAMP): | chromium
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null 2>&1; then SUDO=sudo; \
	  else echo "make: the browser test needs chromium: as root, run apt-get install chromium" >&2; \
	    exit 1; fi; \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium >/dev/null; } && \
	  command -v chromium >/dev/null 2>&1 || \
	  { echo "make: could not install chromium (apt-get install chromium) for the browser test" >&2; \
	    exit 1; }
