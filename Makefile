# Quickstart targets: `make reproduce` (the paper's experiments) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= results

.PHONY: reproduce test test-fast install clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)

# constraints.txt: the versions the tests and the documented numbers were run with
$(VENV)/.installed: pyproject.toml constraints.txt | $(BIN)/activate
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,analysis]'
	touch $@

install: $(VENV)/.installed

reproduce: install
	$(BIN)/flexarm reproduce all --out $(OUT)

# one BLAS thread: the matrices are tiny, and threads only contend on a small machine
test: install
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(BIN)/python -m pytest

test-fast: install
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(BIN)/python -m pytest -m "not slow"

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache build src/*.egg-info
