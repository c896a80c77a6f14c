# Two entry points for a fresh clone (see README): `make demo` and `make test`.
# Each creates the virtual environment on first use (torch pinned to the CPU build).
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test train reproduce bench soak lint clean

$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[test,sweep]"
	touch $(STAMP)

demo: $(STAMP)  ## the main job on its embedded default: the shipped policy vs PID/AFC/AFCAIL
	$(BIN)/python scripts/evaluate_pretrained.py

train: $(STAMP)  ## train the PPO residual policy on AFCAIL with the defaults (~3-4 min here)
	$(BIN)/python train.py

test: $(STAMP)  ## the test suite (what CI runs)
	$(BIN)/python -m pytest -q

reproduce: $(STAMP)  ## the paper's figures and claims table
	$(BIN)/python scripts/reproduce.py --out results

bench: $(STAMP)  ## speed beside Gymnasium's own envs
	$(BIN)/python scripts/benchmark.py

soak: $(STAMP)  ## 10^6 random full-scale env steps (not part of CI)
	$(BIN)/python scripts/soak.py

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) results runs .pytest_cache
