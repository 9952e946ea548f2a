# Quickstart: `make demo` and `make test`. Both bootstrap .venv/ from the pinned
# requirements on first use and reuse it afterwards.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Every run and test gets its own DDS domain, heard only on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: demo test lint bench experiments docs venv clean

venv: $(STAMP)

# Reinstalled whenever a source or config file changes, so console scripts never run stale code.
SOURCES := $(shell find tov_shared_control config -type f -not -name '*.pyc' 2>/dev/null)

$(STAMP): requirements.txt setup.py setup.cfg package.xml $(SOURCES)
	$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11+ is needed")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tov_session --scene paper --trajectory t2 --operator regrasp --guidance on \
		--set tov_cue.constraint=admissible --duration 45 --bag bags/demo

test: lint
	$(BIN)/python -m pytest

# Style (ruff) and the layers of docs/design.md §3 (import-linter, contracts in setup.cfg).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache --config setup.cfg

bench: $(STAMP)
	$(BIN)/tov_bench

experiments: $(STAMP)
	$(BIN)/tov_experiment all --out experiments_out

# The pages of docs/ as a site in site/ (mkdocs is installed for this target only).
docs: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r docs/requirements.txt
	$(BIN)/mkdocs build --quiet

clean:
	rm -rf $(VENV) build install log site *.egg-info
