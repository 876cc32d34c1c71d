# mjexo: `make run` sets up .venv and runs the main job; `make test` sets up and runs the tests.
# Both install from constraints.txt, the package set CI runs; `run` installs only what it needs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip install -q -c constraints.txt
RUN_STAMP := $(VENV)/.run-stamp
TEST_STAMP := $(VENV)/.test-stamp

.PHONY: run test bench docs clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(RUN_STAMP): pyproject.toml constraints.txt | $(PY)
	$(PIP) -e .
	touch $(RUN_STAMP)

$(TEST_STAMP): pyproject.toml constraints.txt | $(PY)
	$(PIP) -e '.[dev]'
	touch $(TEST_STAMP) $(RUN_STAMP)

run: $(RUN_STAMP)
	$(VENV)/bin/mjexo paper --out results/paper

test: $(TEST_STAMP)
	$(PY) -m pytest -q

bench: $(RUN_STAMP)
	$(VENV)/bin/mjexo bench

docs: $(TEST_STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) results build
