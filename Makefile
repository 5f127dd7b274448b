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
test: $(TEST_STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n auto --dist loadfile

bench: $(TEST_STAMP)
	$(PY) -m benchmarks

lint: $(TEST_STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
