"""agents.leaderboard / scripts/leaderboard.py: the statistics against a direct numpy
computation, and the files written for tiny run folders made by tiny trainings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

from agents.leaderboard import (
    build_leaderboard,
    find_runs,
    interval_estimates,
    iqm,
    time_to_threshold,
)
from rrr3_gym.errors import InvalidInputError

train = load_script("train.py")
leaderboard = load_script("scripts/leaderboard.py")


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_iqm_and_stratified_bootstrap_against_numpy():
    rng = np.random.default_rng(3)
    scores = rng.gamma(2.0, 1.0, size=(8, 3))  # 8 runs x 3 scenarios
    flat = np.sort(scores.ravel())
    by_hand = flat[6:18].mean()  # the middle 50 % of the 24 scores
    assert iqm(scores) == pytest.approx(by_hand, rel=1e-12)
    assert iqm([1.0, 2.0, 3.0, 100.0]) == pytest.approx(2.5)  # the outlier is trimmed
    assert iqm([1.0, 2.0, 3.0, math.inf]) == pytest.approx(2.5)
    assert math.isinf(iqm([1.0, math.inf, math.inf, math.inf]))
    est = interval_estimates({"a": scores}, reps=4000, seed=0)["a"]
    assert est["iqm"] == pytest.approx(by_hand, rel=1e-12)
    # stratified bootstrap by hand: runs resampled with replacement within each scenario
    boot = np.empty(4000)
    for b in range(4000):
        idx = rng.integers(0, 8, size=(8, 3))
        boot[b] = np.sort(np.take_along_axis(scores, idx, axis=0).ravel())[6:18].mean()
    low, high = np.percentile(boot, [2.5, 97.5])
    width = high - low
    assert est["ci"][0] == pytest.approx(low, abs=0.08 * width)
    assert est["ci"][1] == pytest.approx(high, abs=0.08 * width)
    assert est["ci"][0] < by_hand < est["ci"][1]
    with pytest.raises(InvalidInputError, match="must be a finite"):
        interval_estimates({"a": np.array([[1.0], [math.nan]])})


def test_time_to_threshold_is_the_first_evaluation_within_it():
    curve = {
        "timesteps": [0, 100, 200, 300],
        "rms_position_error_mm": [[2.2, 2.2], [1.5, 1.3], [1.0, 1.3], [0.9, 0.9]],
        "wall_seconds": [0.5, 3.0, 6.0, 9.0],
    }
    assert time_to_threshold(curve, 1.15) == {"steps": 200.0, "wall_seconds": 6.0}
    assert time_to_threshold(curve, 2.2) == {"steps": 0.0, "wall_seconds": 0.5}
    assert time_to_threshold(curve, 0.5) == {"steps": math.inf, "wall_seconds": math.inf}


def test_bad_inputs_are_rejected(tmp_path):
    with pytest.raises(InvalidInputError, match="scenarios must be names of"):
        build_leaderboard((), ("gale",))
    with pytest.raises(InvalidInputError, match="must include 'afcail'"):
        build_leaderboard((), ("paper",), baselines=("pid",))
    with pytest.raises(InvalidInputError, match="is not a folder"):
        find_runs([tmp_path / "missing"])


TINY = dict(total_timesteps=1024, n_envs=4, eval_freq=512, checkpoint_freq=10_000,
            eval_callback_episodes=1, eval_episodes=1, held_out=(), progress_bar=False,
            tensorboard=False, plots=False)  # fmt: skip


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    root = tmp_path_factory.mktemp("lb")
    # keep="last": a tiny run's best evaluation is its step-0 model, which the board marks as
    # learned nothing; the PPO entry here must be a learned one (the headroom's "learned")
    for seed in (0, 1):
        train.main(train.Args(out=str(root / "runs" / f"ppo_s{seed}"), seed=seed, **TINY, keep="last",
                              hyperparams={"n_steps": 128, "batch_size": 128, "n_epochs": 2}))  # fmt: skip
    train.main(train.Args(algo="sac", out=str(root / "runs" / "sac_s0"), **TINY,
                          hyperparams={"learning_starts": 256, "buffer_size": 2000,
                                       "policy_kwargs": "{net_arch: [32, 32]}"}))  # fmt: skip
    args = leaderboard.Args(runs=(str(root / "runs"),), out=str(root / "board"),
                            scenarios=("paper", "heldout_step"), episodes=1, reps=500)  # fmt: skip
    return root, leaderboard.main(args)


@pytest.mark.slow
def test_leaderboard_files_and_statistics(board):
    root, result = board
    out = root / "board"
    for name in ("leaderboard.md", "leaderboard.json", "performance_profile.png",
                 "probability_of_improvement.png", "learning_curves.png"):  # fmt: skip
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    data = json.loads((out / "leaderboard.json").read_text())
    policies = data["policies"]
    # every registered law is a baseline by default
    assert set(policies) == {"pid", "afc", "afcail", "ctc", "adrc", "ppo_residual", "sac_residual"}
    ppo = policies["ppo_residual"]
    assert ppo["seeds"] == [0, 1] and len(ppo["runs"]) == 2
    assert ppo["budget"]["total_timesteps"] == [1024, 1024]
    for s in ("paper", "heldout_step"):
        cell = ppo["scenarios"][s]["rms_position_error_mm"]
        assert len(cell["per_run"]) == 2
        # IQM of two runs trims nothing: their mean; the CI spans the two runs
        assert cell["iqm"] == pytest.approx(np.mean(cell["per_run"]), rel=1e-12)
        assert min(cell["per_run"]) - 1e-12 <= cell["ci"][0] <= cell["ci"][1] <= max(
            cell["per_run"]) + 1e-12  # fmt: skip
        assert ppo["scenarios"][s]["failures"] == 0 and ppo["scenarios"][s]["episodes"] == 2
    # the baselines: an independent prototype's measured facts, and AFCAIL normalizes to exactly 1
    paper = {n: policies[n]["scenarios"]["paper"]["rms_position_error_mm"]["iqm"] for n in policies}
    assert paper["pid"] == pytest.approx(14.9, abs=0.1)
    assert paper["afcail"] == pytest.approx(2.21, abs=0.02)
    assert policies["afcail"]["normalized_score"]["iqm"] == 1.0
    norm = np.array(ppo["normalized_score"]["per_run"])  # (runs, scenarios)
    rms = np.array([[ppo["scenarios"][s]["rms_position_error_mm"]["per_run"][i]
                     for s in ("paper", "heldout_step")] for i in range(2)])  # fmt: skip
    ref = np.array([policies["afcail"]["scenarios"][s]["rms_position_error_mm"]["iqm"]
                    for s in ("paper", "heldout_step")])  # fmt: skip
    np.testing.assert_allclose(norm, ref / rms, rtol=1e-12)
    # time to threshold: tiny trainings do not halve AFCAIL's error
    ttt = ppo["time_to_threshold"]
    assert (ttt["reached"], ttt["runs"], ttt["iqm_steps"]) == (0, 2, None)
    assert ttt["per_run"][0]["reference_rms_mm"] == pytest.approx(2.2127, abs=1e-3)
    curve = ppo["learning_curve"]
    assert curve["timesteps"] == [0, 512, 1024]
    # at step 0 both zero-initialized runs are AFCAIL alone: no spread
    assert curve["rms_position_error_mm"]["iqm"][0] == pytest.approx(2.2127, abs=1e-3)
    # learned nothing: every run's best evaluation (by return, the default --keep-metric)
    # at step 0, or AFCAIL's scores exactly (numpy on the logs here)
    assert not any(policies[b]["learned_nothing"] for b in ("pid", "afc", "afcail", "ctc", "adrc"))
    for name in ("ppo_residual", "sac_residual"):
        e = policies[name]
        logs = [np.load(Path(r) / "eval" / "evaluations.npz") for r in e["runs"]]
        keeps = [json.loads((Path(r) / "args.json").read_text()).get("keep") for r in e["runs"]]
        kept0 = all(k == "best" and log["timesteps"][np.argmax(log["results"].mean(axis=1))] == 0
                    for k, log in zip(keeps, logs))  # fmt: skip
        same = all(e["scenarios"][s][k]["per_run"] == [policies["afcail"]["scenarios"][s][k]["iqm"]] * len(logs)
                   for s in ("paper", "heldout_step") for k in ("rms_position_error_mm", "reward"))  # fmt: skip
        assert e["learned_nothing"] is (kept0 or same), name
    text = (out / "leaderboard.md").read_text()
    assert ("| ppo_residual | 2 |" in text) is not policies["ppo_residual"]["learned_nothing"]
    assert ("| sac_residual | 1 |" in text) is not policies["sac_residual"]["learned_nothing"]
    mark = " (learned nothing)" if policies["ppo_residual"]["learned_nothing"] else ""
    assert f"| ppo_residual{mark} | 0/2 | not reached | not reached |" in text


@pytest.mark.slow
def test_perfect_tracker_bounds_every_return(board):
    from agents.leaderboard import perfect_tracker_return
    from rrr3_gym.envs.configs import EnvConfig

    # without the effort term the bound is the tracking terms' maximum at all 500 steps
    free = EnvConfig.from_kwargs(reward={"effort_weight": 0.0})
    assert perfect_tracker_return(free) == pytest.approx(500.0)
    bound = perfect_tracker_return(EnvConfig())
    # the effort of the inverse-dynamics torque: mean (tau / 100 Nm)^2 is small but > 0
    assert 495.0 < bound < 500.0
    # a random disturbance: the mean over the evaluation's draws (seeds 5, 6), each its own
    random = EnvConfig.from_kwargs(disturbance="random")
    two = [perfect_tracker_return(random, 1, seed) for seed in (5, 6)]
    assert perfect_tracker_return(random, 2, 5) == pytest.approx(np.mean(two))
    assert two[0] != two[1] and 495.0 < min(two)
    _, result = board
    head = result["headroom"]["paper"]
    assert head["perfect_tracker_return"] == pytest.approx(bound, rel=1e-12)
    # the best return of the baselines: ADRC's 470.8 (AFC 462.7, AFCAIL 458.9, CTC 265.6)
    assert head["baseline"]["policy"] == "adrc"
    for kind in ("baseline", "learned"):
        assert head[kind]["reward_iqm"] < bound
    # the achievable reference (CTC + AFC on the exact model, ideal sensors) nearly reaches
    # the bound; the gap fractions are against both ceilings
    assert head["baseline"]["reward_iqm"] < head["achievable_return"] < bound
    assert head["achievable_gains"] in ([80.0, 100.0], [120.0, 100.0], [80.0, 300.0])
    for name, ceiling in (("perfect", bound), ("achievable", head["achievable_return"])):
        gained = head["learned"]["reward_iqm"] - head["baseline"]["reward_iqm"]
        assert head[f"gap_closed_{name}"] == pytest.approx(
            gained / (ceiling - head["baseline"]["reward_iqm"]), rel=1e-12)  # fmt: skip
    poi = result["policies"]["ppo_residual"]["probability_of_improvement"]
    assert set(poi) == {"pid", "afc", "afcail", "ctc", "adrc"}
    # every run of a tiny training beats PID's error in every scenario: P = 1
    assert poi["pid"]["point"] == 1.0 and poi["pid"]["ci"] == [1.0, 1.0]
    for cell in poi.values():
        assert 0.0 <= cell["ci"][0] <= cell["point"] <= cell["ci"][1] <= 1.0


def test_memory_policies_are_named_by_their_memory(tmp_path):
    from agents.leaderboard import group_runs

    runs = []
    for name, args in (("plain", {"algo": "ppo"}), ("hist", {"algo": "ppo", "history": 4}),
                       ("asym", {"algo": "ppo", "history": 4, "privileged_critic": True}),
                       ("lstm", {"algo": "recurrent_ppo"})):  # fmt: skip
        run = tmp_path / name
        run.mkdir()
        (run / "args.json").write_text(json.dumps(args))
        (run / "env_kwargs.json").write_text(json.dumps({"controller": "afc"}))
        runs.append(run)
    labels = [g.label for g in group_runs(runs)]
    assert labels == ["ppo_residual_afc", "ppo_history4_residual_afc",
                      "ppo_history4_asym_residual_afc", "recurrent_ppo_residual_afc"]  # fmt: skip


def test_a_per_base_task_gives_the_baselines_its_kwargs_without_its_controller():
    from agents.leaderboard import _registered_task

    # RRR3TrackAFCAIL-v0 registers task="afcail": the baselines replace the controller
    assert _registered_task("RRR3TrackAFCAIL-v0") == {}
    assert _registered_task("RRR3Track-v0") == {}


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_realism_scenarios_reach_the_env(monkeypatch):
    """The harsh scenario's motors (a limit drawn per episode in 40-60 Nm) clip AFCAIL's
    start-up torque, which peaks at 164 Nm on the ideal robot: each episode's peak sits just
    under the limit the env drew for that seed (the 5 ms motor lag approaches it from
    below); the realistic scenario is exactly the realistic id's options for a policy of
    either task."""
    import gymnasium as gym

    import agents.leaderboard as lb
    import rrr3_gym
    from agents.evaluation import evaluate
    from agents.policy import run_config
    from rrr3_gym.envs.configs import EnvConfig

    seen = []

    def spy(policy, config, **kw):
        seen.append((config, evaluate(policy, config, **kw)))
        return seen[-1][1]

    monkeypatch.setattr(lb, "evaluate", spy)
    board = lb.build_leaderboard((), ("paper", "harsh"), baselines=("afcail",), n_episodes=2,
                                 seed=3, reps=200)  # fmt: skip
    harsh_robot = EnvConfig.from_kwargs(**lb.SCENARIOS["harsh"]).robot
    (ideal,) = [r for c, r in seen if c.robot.realism.is_ideal]
    ((harsh_config, harsh),) = [(c, r) for c, r in seen if c.robot == harsh_robot]
    assert min(np.max(np.abs(e.torque)) for e in ideal.episodes) > 160.0
    limits = []
    for i, e in enumerate(harsh.episodes):
        env = gym.make("RRR3Track-v0", config=harsh_config)
        env.reset(seed=3 + i)
        episode = env.unwrapped.core.episode_realism[0]
        limits.append(episode.actuators.torque_limit[0])
        # the latencies drawn around the harsh preset's 3 ms / 2 ms, not the typical 0-2 ms
        assert 2e-3 - 1e-12 <= episode.sensors.latency <= 4e-3 + 1e-12
        assert 1e-3 - 1e-12 <= episode.actuators.latency <= 3e-3 + 1e-12
        assert 40.0 <= limits[i] <= 60.0
        assert 0.99 * limits[i] < np.max(np.abs(e.torque)) <= limits[i]
    assert limits[0] != limits[1]  # drawn per episode
    assert board["meta"]["scenarios"]["harsh"]["realism"] == "harsh"
    # AFCAIL on the harsh robot is the reference there: it normalizes to exactly 1
    assert board["policies"]["afcail"]["normalized_score"]["iqm"] == 1.0

    _, realistic = rrr3_gym.task_of(rrr3_gym.REALISTIC_TASKS["afcail"])
    ideal_kwargs = {"controller": "afcail", "residual_scale": 10.0, "disturbance": "paper"}
    trained_ideal = run_config(ideal_kwargs)
    trained_real = run_config({**ideal_kwargs, **realistic, "sensors": {"latency": 2e-3}})
    for task in (trained_ideal, trained_real):
        assert lb.scenario_config(task, "realistic") == run_config({**ideal_kwargs, **realistic})
        harsh = lb.scenario_config(task, "harsh")
        # the harsh robot alone: none of the task's own sensor latency carried over
        assert harsh.robot == harsh_robot and harsh.action == task.action
    # a disturbance scenario keeps the task's realism
    held = lb.scenario_config(trained_real, "heldout_step")
    assert held.robot == trained_real.robot and held.robot.realism.sensors.latency == 2e-3
    assert held.task.disturbance == "heldout_step"
    with pytest.raises(InvalidInputError, match="scenario must be one of"):
        lb.scenario_config(trained_ideal, "gale")
    with pytest.raises(InvalidInputError, match="config must be an EnvConfig"):
        lb.scenario_config(ideal_kwargs, "paper")


def test_list_scenarios(capsys):
    assert leaderboard.main(leaderboard.Args(list_scenarios=True)) is None
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| `")]
    from agents.leaderboard import DEFAULT_SUITE, SCENARIOS

    assert [r.split("`")[1] for r in rows] == list(SCENARIOS)
    assert {"realistic", "harsh"} <= set(DEFAULT_SUITE) and set(DEFAULT_SUITE) == set(SCENARIOS)
    assert "realism='realistic', randomize=True" in rows[list(SCENARIOS).index("realistic")]


def test_one_run_interval_is_rliables():
    """The one-run shortcut gives what rliable's bootstrap gives (every resampling is the
    run): the IQM over its scenarios, a zero-width interval."""
    from rliable import library as rly
    from rliable import metrics

    scores = np.array([[1.0, 4.0, 2.0, 8.0, 3.0]])
    point, ci = rly.get_interval_estimates(
        {"a": scores}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=300
    )
    est = interval_estimates({"a": scores}, reps=300)["a"]
    assert est["iqm"] == point["a"][0] == pytest.approx(np.mean([2.0, 3.0, 4.0]))
    assert est["ci"] == [ci["a"][0, 0], ci["a"][1, 0]] == [est["iqm"]] * 2


def test_the_script_rejects_a_bad_thread_count():
    with pytest.raises(InvalidInputError, match="--torch-threads must be a positive int"):
        leaderboard.main(leaderboard.Args(torch_threads=0))


def _eval_log(run, timesteps, results, lengths=None, rms=None) -> None:
    (run / "eval").mkdir(parents=True)
    results = np.asarray(results, dtype=float)
    np.savez(run / "eval" / "evaluations.npz", timesteps=np.asarray(timesteps),
             results=results, ep_lengths=np.full(results.shape, 500) if lengths is None else lengths,
             rms_position_error_mm=np.ones(results.shape) if rms is None else rms,
             wall_seconds=np.arange(len(timesteps), dtype=float))  # fmt: skip


def test_kept_initial_model_reads_the_eval_log(tmp_path):
    """The kept model is the first best evaluation under the run's --keep-metric: at step 0
    it is the initialization (later equal scores are not kept: the callback's strict >)."""
    from agents.leaderboard import kept_initial_model

    cases = {
        "initial_best": (
            [0, 512, 1024],
            [[458.9, 458.9], [443.0, 444.0], [455.0, 456.0]],
            {},
            True,
        ),
        "tie_later": ([0, 512], [[458.9], [458.9]], {}, True),
        "learned": ([0, 512], [[458.9], [459.0]], {}, False),
        "keep_last": ([0, 512], [[458.9], [400.0]], {"keep": "last"}, False),
    }
    for name, (steps, results, args, expected) in cases.items():
        run = tmp_path / name
        _eval_log(run, steps, results)
        assert kept_initial_model(run, args) is expected, name
    # by RMS: survival first, then the lowest error; the return plays no part
    run = tmp_path / "rms"
    _eval_log(run, [0, 512], [[500.0], [100.0]], lengths=np.array([[500], [500]]),
              rms=np.array([[2.2], [1.4]]))  # fmt: skip
    assert kept_initial_model(run, {"keep_metric": "rms_position_error"}) is False
    assert kept_initial_model(run, {}) is True  # by return the initial model is kept
    assert kept_initial_model(tmp_path / "no_log", {}) is False


def _cell(rms: list, ret: list) -> dict:
    return {"rms_position_error_mm": {"iqm": float(np.mean(rms)), "ci": [min(rms), max(rms)],
                                      "per_run": rms},
            "reward": {"iqm": float(np.mean(ret)), "ci": [min(ret), max(ret)], "per_run": ret},
            "failures": 0, "episodes": 10 * len(rms), "failure_reasons": {}}  # fmt: skip


def test_relabel_marks_and_drops_what_learned_nothing(tmp_path, monkeypatch):
    """A learned entry scoring exactly as its base's baseline entry in every scenario (or
    whose every run kept its initial model) is marked ``learned_nothing``; dropped, or kept
    and marked in every table, and never the headroom's best learned policy, even with the
    highest return."""
    from agents.leaderboard import leaderboard_markdown, relabel_board

    monkeypatch.chdir(tmp_path)
    for name, results in (("copy", [[418.4], [410.0]]), ("moved", [[400.0], [430.0]]),
                          ("stuck", [[420.0], [419.0]])):  # fmt: skip
        _eval_log(tmp_path / name / "seed0", [0, 512], results)
    scenarios = ("paper", "harsh")
    afc = {s: _cell([1.618], [418.4 - i]) for i, s in enumerate(scenarios)}
    learned = {
        "copy": afc,  # AFC's scores exactly
        "moved": {s: _cell([1.1, 1.2], [429.0 - i, 430.0]) for i, s in enumerate(scenarios)},
        "stuck": {s: _cell([1.5], [440.0]) for s in scenarios},  # kept its step-0 model
    }
    kwargs = {"controller": "afc", "realism": "realistic"}
    policies = {"afc": {"kind": "baseline", "algo": None, "env_kwargs": kwargs, "runs": [],
                        "seeds": [], "scenarios": afc,
                        "normalized_score": {"iqm": 1.3, "ci": [1.3, 1.3], "per_run": [[1.3, 1.2]]}}}  # fmt: skip
    for name, cells in learned.items():
        policies[f"ppo_{name}"] = {
            "kind": "learned", "algo": "ppo", "env_kwargs": {**kwargs, "residual_scale": 10.0},
            "runs": [f"{name}/seed0"], "seeds": [0], "scenarios": cells,
            "normalized_score": {"iqm": 1.0, "ci": [1.0, 1.0], "per_run": [[1.0, 1.0]]},
        }  # fmt: skip
    headroom = {s: {"perfect_tracker_return": 499.0, "achievable_return": 450.0,
                    "achievable_rms_position_error_mm": 0.8, "achievable_failures": 0,
                    "achievable_gains": [80.0, 100.0]} for s in scenarios}  # fmt: skip
    meta = {"scenarios": {s: {} for s in scenarios}, "n_episodes": 10, "seed": 1000,
            "bootstrap_reps": 200, "threshold": 0.5, "reference": "afcail",
            "normalized_score": "x"}  # fmt: skip
    board = {"meta": meta, "policies": policies, "headroom": headroom}
    marked = relabel_board(board, drop=False)
    flags = {n: e["learned_nothing"] for n, e in marked["policies"].items()}
    assert flags == {"afc": False, "ppo_copy": True, "ppo_moved": False, "ppo_stuck": True}
    assert marked["policies"]["ppo_copy"]["learned_nothing_reasons"] == [
        "every run kept its initial model (its best evaluation was at step 0)",
        "every run scores as afc alone in every scenario",
    ]
    # ppo_stuck has the highest return, but learned nothing: ppo_moved is the best learned
    assert marked["headroom"]["paper"]["learned"]["policy"] == "ppo_moved"
    gained = 429.0 + 0.5 - 418.4  # moved's return IQM over AFC's (the best baseline)
    assert marked["headroom"]["paper"]["gap_closed_perfect"] == pytest.approx(
        gained / (499.0 - 418.4), rel=1e-12)  # fmt: skip
    text = leaderboard_markdown(marked)
    assert "| ppo_copy (learned nothing) | 1 |" in text and "| ppo_moved | 1 |" in text
    assert "| ppo_stuck (learned nothing) | 1.000 [1.000, 1.000] |" in text
    dropped = relabel_board(board)
    assert set(dropped["policies"]) == {"afc", "ppo_moved"}
    assert "learned nothing" not in leaderboard_markdown(dropped)
    assert dropped["headroom"]["harsh"]["learned"]["policy"] == "ppo_moved"


def test_the_shipped_boards_hold_no_entry_that_learned_nothing():
    from conftest import ROOT

    for task in (
        "RRR3TrackAFCAIL-v0",
        "RRR3TrackAFCAILRealistic-v0",
        "RRR3TrackAFCAILSafeRealistic-v0",
    ):
        board = json.loads((ROOT / "leaderboard" / task / "leaderboard.json").read_text())
        assert all(e["learned_nothing"] is False for e in board["policies"].values()), task


def test_the_shipped_safe_board_is_feasible_by_its_cost_interval():
    """The safe realistic board's budget is the env's, and an entry is feasible exactly when
    its episode cost's upper CI is within it in every scenario."""
    import gymnasium as gym
    from conftest import ROOT

    task = "RRR3TrackAFCAILSafeRealistic-v0"
    board = json.loads((ROOT / "leaderboard" / task / "leaderboard.json").read_text())
    limit = board["meta"]["cost_limit"]
    assert limit == gym.spec(task).kwargs["constraints"]["cost_limit"]
    for name, e in board["policies"].items():
        uppers = [c["episode_cost"]["ci"][1] for c in e["scenarios"].values()]
        assert e["feasible"] == all(u <= limit for u in uppers), name
    pol = board["policies"]
    assert {n for n, e in pol.items() if e["feasible"]} == {"afc_safety_filter",
                                                            "ppo_lag_residual_afc"}  # fmt: skip
    # the constraints bind: unconstrained PPO breaks the budget (lower CI above it) where
    # PPO-Lagrangian keeps it, with a return whose lower CI beats every feasible baseline
    paper = {n: e["scenarios"]["paper"] for n, e in pol.items()}
    assert paper["ppo_residual_afc"]["episode_cost"]["ci"][0] > limit
    best_classical = max(paper[n]["reward"]["iqm"] for n, e in pol.items()
                         if e["kind"] == "baseline" and e["feasible"])  # fmt: skip
    assert paper["ppo_lag_residual_afc"]["reward"]["ci"][0] > best_classical
    # the safety-filtered bases are rows, and every learned entry has 10 seeds
    assert {"afc_safety_filter", "afcail_safety_filter"} <= set(board["policies"])
    learned = {n: e for n, e in board["policies"].items() if e["kind"] == "learned"}
    assert learned and all(len(set(e["seeds"])) == 10 for e in learned.values()), learned.keys()


def test_learning_curves_need_two_evaluations():
    """learning_curves.png draws only entries evaluated at two or more common steps: the
    shipped safe board's runs were evaluated at step 0 alone (--eval-freq past the budget),
    the ideal board's PPO at 21 steps."""
    from conftest import ROOT

    from agents._leaderboard_report import curve_policies

    def learned(task):
        board = json.loads((ROOT / "leaderboard" / task / "leaderboard.json").read_text())
        names = [n for n, e in board["policies"].items() if e["kind"] == "learned"]
        return board["policies"], names

    assert curve_policies(*learned("RRR3TrackAFCAILSafeRealistic-v0")) == []
    policies, names = learned("RRR3TrackAFCAIL-v0")
    assert "ppo_residual" in curve_policies(policies, names)
    one = {"p": {"learning_curve": {"timesteps": [0]}}, "q": {"learning_curve": None}}
    assert curve_policies(one, ["p", "q"]) == []
