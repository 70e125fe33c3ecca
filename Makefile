# dynagen: `make` derives, runs the course's experiments and writes out/report.md;
# `make test` runs the tests. Both bootstrap .venv from pyproject.toml on first use.

PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    := out
# Deterministic derivations regardless of the caller's environment.
export PYTHONHASHSEED := 0

.DEFAULT_GOAL := all
.PHONY: all venv derive derive-scripts check-derive experiments report test bench clean distclean

all: experiments

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@touch $(STAMP)

venv: $(STAMP)

# Every script in these folders with a build() is derived; an up-to-date one is not even imported.
DERIVATIONS := derivations derivations/examples derivations/arms
DERIVE      := $(BIN)/dynagen derive $(DERIVATIONS) --out generated --regenerate "make derive"

derive-scripts: $(STAMP)
	$(DERIVE)

# The errata collect the derivations' findings (and the experiments' last recorded ones) into generated/errata.md.
derive: derive-scripts
	$(BIN)/dynagen errata --generated generated

check-derive: $(STAMP)
	$(DERIVE) --check
	$(BIN)/dynagen errata --generated generated --check

# --errata records the experiments' findings in generated/ and rewrites the errata (course settings only), so the
# errata are written once, after the experiments, rather than also before them.
experiments: derive-scripts
	$(BIN)/dynagen run --all --out $(OUT) --errata generated

report: $(STAMP)
	$(BIN)/dynagen report --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -n 2

bench: derive
	$(BIN)/python benchmarks/run.py --output BENCHMARKS.md

clean:
	rm -rf $(OUT) .pytest_cache build *.egg-info src/*.egg-info

distclean: clean
	rm -rf $(VENV)
