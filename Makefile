# Two entry points for a fresh clone (see README): `make demo` and `make test`.
# Each creates the virtual environment on first use (torch pinned to the CPU build).
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test reproduce bench lint clean

$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)  ## the main job on its embedded default
	$(BIN)/python scripts/demo.py

test: $(STAMP)  ## the test suite (what CI runs)
	$(BIN)/python -m pytest -q

reproduce: $(STAMP)  ## the paper's figures and claims table
	$(BIN)/python scripts/reproduce.py --out results

bench: $(STAMP)  ## speed beside Gymnasium's own envs
	$(BIN)/python scripts/benchmark.py

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) results runs .pytest_cache
