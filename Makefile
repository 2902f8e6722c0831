# Quick start: `make demo` (set-up + the main job) and `make test` (set-up + the full test suite,
# the tutorial, the site's strict build, ruff and mypy included); `make docs` builds the site.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo demo-architectures test docs lint bench setup clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,docs,lint]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: the paper's sizing and both paper designs on its cycle, then the default
# optimisation study (HST and PST over the catalogue, engine energy vs cost; resumes if it was
# run before) and its report. Prints where the report is.
demo: $(STAMP)
	$(BIN)/pstopt size --vehicle paper-10t
	mkdir -p results
	$(BIN)/pstopt simulate --design paper-hst --design paper-pst --cycle paper-120s \
		--plot results/paper-designs.png --trace results/paper-hst-trace.csv
	$(BIN)/pstopt study run paper-wheel-loader --out results/paper-wheel-loader
	$(BIN)/pstopt report results/paper-wheel-loader

# The second demo: every shipped architecture (catalog/data/architectures) in one study on the paper's
# cycle and the short loading cycle, and its report (about 45 s on 2 cores from scratch).
demo-architectures: $(STAMP)
	mkdir -p results
	$(BIN)/pstopt study run architectures --out results/architectures
	$(BIN)/pstopt report results/architectures

# The suite on the machine's two cores (pytest-xdist, one test file per worker at a time: a
# file's fixtures are built once), with the slowest tests listed at its end.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --durations=20

# The documentation site into build/site/ (warnings, broken links and unknown generated blocks
# fail it; docs/hooks.py generates the reference, validation and performance parts).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# ruff (configured in pyproject.toml) and mypy on the public API (through tools/pkgtree.py's tree).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python tools/pkgtree.py build/pkgtree >/dev/null
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/pstopt bench

clean:
	rm -rf $(VENV) results build *.egg-info
