# Two commands on a fresh machine:  make demo  |  make test
# Each creates .venv when missing and installs everything into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hrc-ompl-installed

.PHONY: setup demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch first, pinned: a local CPU build here; a bare "torch" would pull CUDA.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/hrc-ompl demo

test: $(STAMP)
	$(BIN)/ruff check hrc_ompl tests
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	for s in kernels risk planners perception forecast twin; do $(BIN)/hrc-ompl bench $$s || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache
