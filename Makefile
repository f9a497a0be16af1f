# Quickstart targets: `make reproduce` (the paper's experiments) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= results

.PHONY: reproduce test test-slow test-all install clean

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

# one BLAS thread: the matrices are tiny, and threads only contend on a small machine;
# one pytest worker per core (pytest-xdist; every test is seeded, so the results do not
# depend on the workers). `make test` leaves out the end-to-end runs marked slow, which
# `make test-slow` runs (CI runs both: .ci/run); `make test-all` runs everything at once.
# the tests that run real-time processes (xdist_group "realtime") one at a time
PYTEST := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n auto --dist loadgroup

test: install
	$(PYTEST) -m "not slow"

test-slow: install
	$(PYTEST) -m slow

test-all: install
	$(PYTEST)

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache build src/*.egg-info
