# Quick start: `make demo` (set-up + the main job) and `make test` (set-up + the full test suite).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo demo-architectures test bench setup clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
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

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/pstopt bench

clean:
	rm -rf $(VENV) results build *.egg-info
