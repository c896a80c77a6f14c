# Entry points for a fresh clone (see README): `make demo`, `make test`, `make test-all`.
# Each creates the virtual environment on first use with what it needs, torch pinned to the
# CPU build by constraints.txt: the demo the package and its learning stack (the [rl] extra);
# the tests add the test tools ([test]); test-all adds Ray Tune ([sweep]), the docs site
# ([docs]) and the JAX backend ([jax]).
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# --no-compile: pip would byte-compile every file of torch (~50 s here); Python compiles on
# first import only the modules a command uses
PIP := $(BIN)/pip install -q --no-compile -c constraints.txt
STAMP := $(VENV)/.installed
STAMP_TOOLS := $(VENV)/.installed-tools
STAMP_TEST := $(VENV)/.installed-test
STAMP_ALL := $(VENV)/.installed-all

.PHONY: demo test test-all train leaderboard runs gif reproduce bench soak lint docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(STAMP): pyproject.toml constraints.txt | $(BIN)/python
	$(PIP) -e ".[rl]"
	touch $(STAMP)

$(STAMP_TOOLS): $(STAMP)
	$(PIP) -e ".[tools]"
	touch $(STAMP_TOOLS)

$(STAMP_TEST): $(STAMP_TOOLS)
	$(PIP) -e ".[test]"
	touch $(STAMP_TEST)

$(STAMP_ALL): $(STAMP_TEST)
	$(PIP) -e ".[test,sweep,docs,jax]"
	touch $(STAMP_ALL)

demo: $(STAMP)  ## the main job on its embedded default: every controller and the shipped residuals, ideal and realistic
	$(BIN)/python scripts/demo.py

train: $(STAMP)  ## train the PPO residual policy on AFCAIL with the defaults (~3-4 min here)
	$(BIN)/python train.py

leaderboard: $(STAMP_TOOLS)  ## baselines and the run folders under runs/ x the scenario suite
	$(BIN)/python scripts/leaderboard.py runs --out leaderboard

# The multi-seed runs of one task (hours on 2 cores): PPO residual over PPO_SEEDS, SAC residual
# over SAC_SEEDS, PPO and SAC from scratch at the same budget, then their leaderboard.
# A finished run (comparison.json present) is skipped; a killed one stops the target:
# continue it with `python train.py --resume DIR` and run `make runs` again. TRAIN_ARGS and
# LEADERBOARD_ARGS pass more options (e.g. TRAIN_ARGS="--total-timesteps 2048" for a smoke run).
TASK ?= RRR3TrackAFCAIL-v0
PPO_SEEDS ?= 0 1 2 3 4
SAC_SEEDS ?= 0 1 2
TRAIN_ARGS ?=
LEADERBOARD_ARGS ?=
RUNS_DIR := runs/$(TASK)
runs: $(STAMP_TOOLS)  ## multi-seed runs on TASK and their leaderboard (make runs TASK=<registered id>)
	@set -e; \
	train() { out=$$1; shift; \
	  if [ -f $$out/comparison.json ]; then echo "$$out: done"; \
	  else $(BIN)/python train.py --env-id $(TASK) --out $$out --no-progress-bar "$$@" $(TRAIN_ARGS); fi; }; \
	for s in $(PPO_SEEDS); do train $(RUNS_DIR)/ppo_residual/seed$$s --algo ppo --seed $$s; done; \
	for s in $(SAC_SEEDS); do train $(RUNS_DIR)/sac_residual/seed$$s --algo sac --seed $$s; done; \
	train $(RUNS_DIR)/ppo_scratch/seed0 --algo ppo --base none; \
	train $(RUNS_DIR)/sac_scratch/seed0 --algo sac --base none; \
	$(BIN)/python scripts/leaderboard.py $(RUNS_DIR) --task $(TASK) --out leaderboard/$(TASK) $(LEADERBOARD_ARGS)

RUN ?= agents/pretrained/ppo/RRR3TrackAFCAIL-v0
gif: $(STAMP_TOOLS)  ## one episode as episode.gif: the base controller alone beside RUN's residual policy
	$(BIN)/python scripts/make_video.py --env-id $(TASK) --run $(RUN) --out episode.gif

# --tier fast: the tests not marked slow or jax (tests/tiers.py), then a check that they
# imported nothing the [test] extra does not install
test: $(STAMP_TEST)  ## the fast tier: no trainings past a smoke step, no Ray, rl-zoo3, MuJoCo or JAX
	$(BIN)/python -m pytest -q --tier fast

# TEST_ALL_ARGS narrows the run (.ci/run: -m "slow or jax", after `make test` ran the rest)
TEST_ALL_ARGS ?=
test-all: $(STAMP_ALL)  ## every test (what CI runs)
	$(BIN)/python -m pytest -q $(TEST_ALL_ARGS)

reproduce: $(STAMP)  ## the paper's figures and claims table
	$(BIN)/python scripts/reproduce.py --out results

bench: $(STAMP)  ## speed beside Gymnasium's own envs
	$(BIN)/python scripts/benchmark.py

soak: $(STAMP)  ## 10^6 random full-scale env steps (not part of CI)
	$(BIN)/python scripts/soak.py

docs: $(STAMP_ALL)  ## the documentation site into site/ (mkdocs serve: the same, live)
	$(BIN)/python -m mkdocs build --strict

lint: $(STAMP_TEST)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) results runs site .pytest_cache
