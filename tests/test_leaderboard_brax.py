"""Brax run folders (``scripts/train_brax.py``) on the leaderboard beside SB3 ones: found,
grouped by their entry folder, budgeted by their record, refused on another task (jax-free:
the record alone), and scored as :func:`agents.brax_policy.score_runs` and
:func:`agents.evaluation.evaluate` score them (a tiny brax training: jax, slow)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from conftest import load_script

from agents._leaderboard_runs import _budget, check_board_task, run_format
from agents.leaderboard import build_leaderboard, find_runs, group_runs
from rrr3_gym.errors import InvalidInputError


def _brax_run(folder: Path, seed: int, env_id: str = "RRR3TrackAFCAIL-v0", **extra) -> Path:
    """A folder with a ``brax_run.json`` of scripts/train_brax.py's keys (its parameters a
    placeholder: nothing here loads them)."""
    folder.mkdir(parents=True)
    record = {"algo": "ppo", "env_id": env_id, "seed": seed, "num_timesteps": 2048,
              "env_steps": 2048 + seed, "wall_s": 10.5 + seed, "hidden": [8],
              "network": {}, "settings": {"num_envs": 8}, "device": "cpu", **extra}  # fmt: skip
    (folder / "brax_run.json").write_text(json.dumps(record))
    (folder / "params.pkl").write_bytes(b"not read")
    return folder


def _sb3_run(folder: Path) -> Path:
    folder.mkdir(parents=True)
    (folder / "model.zip").write_bytes(b"not read")
    (folder / "args.json").write_text(json.dumps({"algo": "ppo", "seed": 0}))
    (folder / "env_kwargs.json").write_text(json.dumps({"controller": "afcail"}))
    return folder


def test_brax_runs_are_found_and_grouped_by_their_entry_folder_beside_sb3_runs(tmp_path):
    sb3 = _sb3_run(tmp_path / "trained" / "ppo_residual" / "seed0")
    a0 = _brax_run(tmp_path / "brax" / "ppo-afcail" / "seed0", 0)
    a1 = _brax_run(tmp_path / "brax" / "ppo-afcail" / "seed1", 1, wall_s=99.0)
    other = _brax_run(tmp_path / "brax" / "ppo-long" / "seed0", 0)
    # two roots, as scripts/leaderboard.py's positional runs take them
    runs = find_runs([tmp_path / "trained", tmp_path / "brax"])
    assert runs == [sb3, a0, a1, other]
    assert [run_format(r).trainer for r in runs] == ["train.py"] + ["scripts/train_brax.py"] * 3
    groups = {g.label: g for g in group_runs(runs)}
    assert list(groups) == ["ppo_residual", "brax_ppo-afcail", "brax_ppo-long"]
    g = groups["brax_ppo-afcail"]
    assert g.algo == "brax_ppo" and g.runs == [a0, a1] and g.env_id == "RRR3TrackAFCAIL-v0"
    # the registered task's kwargs, as the baselines' (AFCAIL's baseline entry: the same)
    assert g.env_kwargs == {"controller": "afcail"}
    assert g.config.action.controller == "afcail"
    assert [a["seed"] for a in g.args] == [0, 1]
    # the budget columns: the recorded env steps and wall time of each seed
    assert _budget(g) == {"total_timesteps": [2048, 2049], "train_seconds": [10.5, 99.0]}
    assert groups["ppo_residual"].env_id is None
    check_board_task(list(groups.values()), "RRR3TrackAFCAIL-v0")  # the same task: no error


def test_brax_runs_of_other_settings_or_an_entry_named_brax_stay_apart(tmp_path):
    _brax_run(tmp_path / "brax_apg" / "seed0", 0, algo="apg")
    _brax_run(tmp_path / "brax_apg" / "seed1", 1, algo="apg", hidden=[16])
    groups = group_runs(find_runs([tmp_path]))
    # a name starting with brax is kept; different hidden layers: another policy, suffixed
    assert [(g.label, g.algo, len(g.runs)) for g in groups] == [
        ("brax_apg", "brax_apg", 1), ("brax_apg_2", "brax_apg", 1)]  # fmt: skip


def test_a_brax_run_of_another_task_is_refused_before_any_evaluation(tmp_path):
    _brax_run(tmp_path / "brax" / "ppo-real" / "seed0", 0, env_id="RRR3TrackAFCAILRealistic-v0")
    with pytest.raises(InvalidInputError, match="board's task 'RRR3TrackAFCAIL-v0'.*"
                       "RRR3TrackAFCAILRealistic-v0.*ppo-real"):  # fmt: skip
        build_leaderboard([tmp_path], ("paper",), baselines=("afcail",),
                          baseline_task="RRR3TrackAFCAIL-v0", n_episodes=1, reps=10)  # fmt: skip
    # the safe board's task differs from the realistic one by its constraints alone: accepted
    groups = group_runs(find_runs([tmp_path]))
    check_board_task(groups, "RRR3TrackAFCAILSafeRealistic-v0")
    with pytest.raises(InvalidInputError, match="board's task 'RRR3TrackAFCAIL-v0'"):
        check_board_task(groups, "RRR3TrackAFCAIL-v0")


def test_a_brax_record_without_its_keys_or_of_an_unknown_task_is_named(tmp_path):
    run = tmp_path / "bad" / "seed0"
    run.mkdir(parents=True)
    (run / "brax_run.json").write_text(json.dumps({"algo": "ppo", "env_id": "RRR3Track-v0"}))
    (run / "params.pkl").write_bytes(b"")
    with pytest.raises(InvalidInputError, match=r"brax_run.json must record .*lacks \['seed'"):
        group_runs([run])
    unknown = _brax_run(tmp_path / "unknown" / "seed0", 0, env_id="Nope-v0")
    with pytest.raises(InvalidInputError, match="env_id must be a registered task id"):
        group_runs([unknown])


@pytest.mark.slow  # a fresh interpreter's imports (~10 s); the fast tier checks its own
def test_the_leaderboard_reads_brax_records_without_jax(tmp_path):
    import os
    import subprocess

    _brax_run(tmp_path / "brax" / "e" / "seed0", 0)
    code = ("import sys; from agents.leaderboard import find_runs, group_runs; "
            f"g = group_runs(find_runs([{str(tmp_path)!r}])); "
            "print(g[0].label, 'jax' in sys.modules)")  # fmt: skip
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
                         check=True)  # fmt: skip
    assert out.stdout.split() == ["brax_e", "False"]


@pytest.fixture(scope="module")
def tiny_brax_root(tmp_path_factory):
    """``<root>/tiny/seed0``: a PPO run on the ideal AFCAIL residual task, a few hundred env
    steps (scripts/train_brax.py, hidden (8,))."""
    tb = load_script("scripts/train_brax.py")
    small = dict(num_envs=8, unroll_length=8, batch_size=8, num_minibatches=4,
                 num_updates_per_batch=1)  # fmt: skip
    params, record = tb.train("ppo", "RRR3TrackAFCAIL-v0", seed=0, num_timesteps=512,
                              hidden=(8,), overrides=small)  # fmt: skip
    root = tmp_path_factory.mktemp("brax")
    tb.save_run(root / "tiny" / "seed0", params, record)
    return root


@pytest.mark.jax
@pytest.mark.slow
def test_a_board_scores_a_brax_run_as_score_runs_and_evaluate_do(tiny_brax_root, tmp_path):
    from agents import leaderboard as LB
    from agents.brax_policy import load_brax_policy, score_runs
    from agents.evaluation import evaluate

    run = tiny_brax_root / "tiny" / "seed0"
    record = json.loads((run / "brax_run.json").read_text())
    n, seed, reps = 2, 1000, 200
    board = build_leaderboard([tiny_brax_root], ("paper", "heldout_step"),
                              baselines=("afcail",), baseline_task="RRR3TrackAFCAIL-v0",
                              n_episodes=n, seed=seed, reps=reps,
                              achievable_candidates=((40.0, 100.0),))  # fmt: skip
    assert list(board["policies"]) == ["afcail", "brax_tiny"]
    e = board["policies"]["brax_tiny"]
    assert e["kind"] == "learned" and e["algo"] == "brax_ppo" and e["seeds"] == [0]
    assert e["runs"] == [str(run)] and e["env_kwargs"] == {"controller": "afcail"}
    assert e["budget"] == {"total_timesteps": [record["env_steps"]],
                           "train_seconds": [record["wall_s"]]}  # fmt: skip
    assert record["env_steps"] > 0 and record["wall_s"] > 0
    assert e["time_to_threshold"]["runs"] == 0 and e["learning_curve"] is None
    assert isinstance(e["learned_nothing"], bool)
    ref = score_runs([run], ("paper", "heldout_step"), n_episodes=n, seed=seed, reps=reps)
    policy = load_brax_policy(run)
    for s in ("paper", "heldout_step"):
        cell, theirs = e["scenarios"][s], ref["scenarios"][s]
        for key in ("rms_position_error_mm", "reward"):
            assert cell[key] == theirs[key]  # the same episodes, the same statistics
        summary = evaluate(policy, LB.scenario_config(policy.config, s), n_episodes=n,
                           seed=seed).summary()  # fmt: skip
        assert cell["rms_position_error_mm"]["per_run"] == [summary["rms_position_error_mm_mean"]]
        assert cell["reward"]["per_run"] == [summary["reward_mean"]]
        # the normalized score: AFCAIL's error over the run's, AFCAIL's measured as score_runs'
        afcail = board["policies"]["afcail"]["scenarios"][s]["rms_position_error_mm"]["iqm"]
        assert afcail == theirs["afcail_rms_position_error_mm"]
    # the files: its row with its budget and wall time
    LB.write_leaderboard(board, tmp_path / "board")
    md = (tmp_path / "board" / "leaderboard.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| brax_tiny"))
    assert f"| {record['env_steps']} | {record['wall_s']:.0f} |" in row


def _mean_layer(params: dict) -> dict:
    """The layer (``kernel``, ``bias``) whose first 3 outputs are a brax PPO policy's mean:
    the ``Dense_0`` head of :data:`agents.brax_policy.PPO_NETWORK` (its MLP and std beside
    it), else the MLP's last layer (brax's default, its outputs split as (loc, scale))."""
    if "Dense_0" in params:
        return params["Dense_0"]
    layers = {k: v for k, v in params.items() if k.startswith("hidden_")}
    return layers[max(layers, key=lambda name: int(name.split("_")[-1]))]


@pytest.mark.jax
@pytest.mark.slow
def test_a_brax_run_that_acts_as_its_base_learned_nothing(tiny_brax_root, tmp_path):
    import pickle
    import shutil

    # the tiny run with its mean's last layer zeroed: its action is 0, i.e. AFCAIL alone
    run = tmp_path / "zeroed" / "seed0"
    shutil.copytree(tiny_brax_root / "tiny" / "seed0", run)
    with open(run / "params.pkl", "rb") as f:
        normalizer, policy = pickle.load(f)
    last = _mean_layer(policy["params"])
    last["kernel"][:, :3] = 0.0
    last["bias"][:3] = 0.0
    with open(run / "params.pkl", "wb") as f:
        pickle.dump((normalizer, policy), f)
    board = build_leaderboard([tmp_path], ("paper",), baselines=("afcail",),
                              baseline_task="RRR3TrackAFCAIL-v0", n_episodes=1, reps=50,
                              achievable_candidates=((40.0, 100.0),))  # fmt: skip
    e = board["policies"]["brax_zeroed"]
    # no evaluation log: never "kept its initial model"; the base criterion alone applies
    assert e["learned_nothing"] is True
    assert e["learned_nothing_reasons"] == ["every run scores as afcail alone in every scenario"]
    # and the board without re-evaluating agrees (relabel_board: the entry is dropped)
    from agents.leaderboard import relabel_board

    assert list(relabel_board(board)["policies"]) == ["afcail"]
