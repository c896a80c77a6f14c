"""agents.sweep / scripts/sweep.py: the config's checks, a 2-trial sweep on the embedded Ray
and on a two-node cluster on this machine, a worker killed mid-trial, a driver killed
mid-sweep (tiny budgets: 4 k steps, an evaluation every 1 k, one comparison episode).

Ray runs on the loopback only: Ray's own switch for a local-only Ray (read when ray is
imported) puts every node of the embedded Ray and of the test cluster on 127.0.0.1."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402
from conftest import ROOT, load_script  # noqa: E402

from agents.sweep import load_config, read_log, run_sweep, trial_args  # noqa: E402
from agents.training import resolve_hyperparams  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402

train = load_script("train.py")

TINY_FIELDS = dict(total_timesteps=4096, n_envs=4, eval_freq=1024, checkpoint_freq=1024,
                   eval_callback_episodes=1, eval_episodes=1, held_out=[], tensorboard=False,
                   plots=False)  # fmt: skip
TINY_PPO = dict(n_steps=128, batch_size=128, n_epochs=2)  # hyperparameters (hyperparams/ppo.yml)
TINY = {**TINY_FIELDS, **TINY_PPO}  # a sweep config's args: fields and hyperparameters alike
EVALUATIONS = [0, 1024, 2048, 3072, 4096]  # EvalCallbackFromStart: at 0, then every eval_freq


def write_config(folder: Path, name: str, **sections) -> Path:
    config = {"name": name, "storage_path": str(folder / "store"), "cpus_per_trial": 1,
              "args": TINY, **sections}  # fmt: skip
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def results_of(trial_dir: Path) -> list[dict]:
    """Tune's result.json of a trial: one line per report."""
    path = trial_dir / "result.json"
    if not path.is_file():
        return []
    lines = path.read_text().splitlines()
    return [json.loads(line) for line in lines if line.endswith("}")]  # a line may be half-written


def events(run_dir: Path) -> list[str]:
    return [e["event"] for e in read_log(run_dir)]


def check_finished_run(run_dir: Path, seed: int) -> None:
    """An ordinary run folder of train.py whose evaluation log covers the whole budget."""
    for name in ("model.zip", "vecnormalize.pkl", "args.json", "env_kwargs.json",
                 "comparison.json", "eval/evaluations.npz"):  # fmt: skip
        assert (run_dir / name).is_file(), (run_dir, name)
    args = json.loads((run_dir / "args.json").read_text())
    assert args["seed"] == seed and args["total_timesteps"] == 4096
    assert args["out"] == str(run_dir) and args["torch_threads"] == 1
    with np.load(run_dir / "eval" / "evaluations.npz") as saved:
        assert saved["timesteps"].tolist() == EVALUATIONS


# --- the config (no Ray) --------------------------------------------------------------------


def test_config_builds_train_args_generically(tmp_path):
    path = write_config(tmp_path, "grid", grid={"seed": [0, 1], "base": ["afcail", "pid"]},
                        args={**TINY, "learning_rate": "3e-4", "eval_seed": "7"})  # fmt: skip
    config = load_config(path)
    assert len(config.trials) == 4 and config.swept == ("seed", "base")
    assert {(t["seed"], t["base"]) for t in config.trials} == {(0, "afcail"), (0, "pid"),
                                                                (1, "afcail"), (1, "pid")}  # fmt: skip
    args = trial_args(train, config.trials[3], tmp_path / "run", cpus=2)
    # train.Args fields get their types back (YAML's lists are lists); the other keys are
    # PPO's hyperparameters, given to train.Args as hyperparams (in YAML, as the file's)
    expected = train.Args(**{**TINY_FIELDS, "held_out": (), "seed": 1, "base": "pid",
                             "eval_seed": 7, "out": str(tmp_path / "run"), "torch_threads": 2,
                             "progress_bar": False},
                          hyperparams={**TINY_PPO, "learning_rate": "3e-4"})  # fmt: skip
    assert args == expected
    hp, budget, n_envs = resolve_hyperparams(args)
    assert (hp["learning_rate"], hp["n_steps"], hp["gamma"], budget, n_envs) == (3e-4, 128, 0.99, 4096, 4)  # fmt: skip
    assert config.experiment_path == str(tmp_path / "store" / "grid")
    listed = load_config(write_config(tmp_path, "list", trials=[{"seed": 5}, {"seed": 6, "gamma": 0.95}]))  # fmt: skip
    assert [t["seed"] for t in listed.trials] == [5, 6] and listed.trials[1]["gamma"] == 0.95
    assert listed.swept == ("seed", "gamma")
    assert trial_args(train, listed.trials[1], "x").hyperparams == {**TINY_PPO, "gamma": 0.95}
    # a grid over the algorithm: each trial's hyperparameters are judged with its own
    # algorithm, so a PPO-only key is named for the SAC trial; one for both algorithms is fine
    common = {**TINY_FIELDS, "batch_size": 64, "hyperparams": {"learning_rate": 1e-4}}
    algos = load_config(write_config(tmp_path, "algos", args=common, grid={"algo": ["ppo", "sac"]}))  # fmt: skip
    assert [trial_args(train, t, "x").hyperparams for t in algos.trials] == [
        {"learning_rate": 1e-4, "batch_size": 64}] * 2  # fmt: skip
    with pytest.raises(InvalidInputError, match=r"trial 1 \(algo 'sac'.*\['n_epochs'\] are not arguments of SAC"):  # fmt: skip
        load_config(write_config(tmp_path, "algos", args=TINY, grid={"algo": ["ppo", "sac"]}))
    # per-algorithm hyperparameters: a list of trials
    per_algo = load_config(write_config(tmp_path, "algos", args=TINY_FIELDS, trials=[
        {"algo": "ppo", "n_steps": 128}, {"algo": "sac", "learning_starts": 100}]))  # fmt: skip
    assert per_algo.swept == ("algo", "n_steps", "learning_starts")


@pytest.mark.slow  # needs Ray (the [sweep] extra): the search spaces are Tune domains
@pytest.mark.parametrize(
    "sections, match",
    [
        ({"grid": {"lr": [1e-3]}}, r"hyperparameters \['lr'\] are not arguments of PPO"),
        ({"grid": {"out": ["x"]}}, "'out' is set by the sweep"),
        ({"grid": {"base": ["mpc"]}}, "--base must be 'task', 'none' or one of"),
        ({"grid": {"algo": ["dqn"]}}, "'algo' must be one of"),
        ({"grid": {"seed": [2.5]}}, "'seed' expects <class 'int'>"),
        ({"grid": {"normalize": ["sometimes"]}}, "hyperparameter normalize must be"),
        ({"args": {**TINY, "hyperparams": {"n_steps": 64}}}, "'n_steps' is both a key of its own"),
        ({"args": {**TINY, "hyperparams": "n_steps 64"}}, "'hyperparams' must be a mapping"),
        ({"grid": {"held_out": [["gale"]]}}, "--held-out must be in"),
        ({"grid": {"seed": [0, 0]}}, "two trials have the same arguments"),
        ({"grid": {"seed": [0]}, "trials": [{"seed": 1}]}, "'seed' is both in 'grid'"),
        ({"colour": "red"}, "unknown key 'colour'"),
        ({"cpus_per_trial": 0}, "'cpus_per_trial' must be an int >= 1"),
        ({"args": {**TINY, "torch_threads": 2}}, "torch_threads=2 exceeds cpus_per_trial=1"),
        ({"search": {"space": {"gamma": {"uniform": [0.99, 0.9]}}}}, "low < high"),
        ({"search": {"space": {"gamma": {"normal": [0.9, 0.1]}}}}, "form in"),
        ({"search": {"space": {"gamma": {"uniform": [0.9, 0.99]}}, "seed": "x"}},
         "'seed' must be an int >= 0"),
        ({"search": {"space": {"seed": {"uniform": [1, 9]}}}}, "use randint"),
        ({"search": {"space": {"gamma": {"randint": [0, 1]}}}}, "use uniform/loguniform"),
        ({"search": {"space": {"lr": {"uniform": [0.1, 0.2]}}}}, r"\['lr'\] are not arguments"),
        ({"search": {"space": {"algo": {"choice": ["ppo", "sac"]}}}},
         r"point 1: \{'algo': 'sac'\}.*\['n_epochs'\] are not arguments of SAC"),
        ({"search": {"space": {"n_epochs": {"randint": [1, 9]}}}}, "'n_epochs' is both in 'args'"),
        ({"search": {"space": {"policy_kwargs": {"choice": [{"net_arch": [64]}, {}]}}}}, "choice takes scalars"),
        ({"search": {"space": {"gamma": {"uniform": [0.9, 0.99]}}}, "grid": {"seed": [0]}},
         "'search' excludes"),
        ({"search": {"space": {"gamma": {"uniform": [0.9, 0.99]}}}, "metric": "reward"},
         "reported at every evaluation"),
        ({"search": {"space": {"gamma": {"uniform": [0.9, 0.99]}},
                     "asha": {"grace_period": 8192}}}, "exceeds max_t 4096"),
    ],
)  # fmt: skip
def test_bad_configs_are_rejected_by_name(tmp_path, sections, match):
    with pytest.raises(InvalidInputError, match=match):
        load_config(write_config(tmp_path, "bad", **sections))


@pytest.mark.slow  # needs Ray (the [sweep] extra)
@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.yaml")), ids=lambda p: p.name)
def test_the_shipped_configs_load(path):
    config = load_config(path)
    expected = {
        "ppo_seeds.yaml": 8,
        "bases_seeds.yaml": 12,
        "ppo_search.yaml": None,
        "ppo_afc_realistic_search.yaml": None,
        "ppo_afcail_realistic_search.yaml": None,
        "sac_afc_realistic_search.yaml": None,
        "td3_afc_realistic_search.yaml": None,
        "sac_afcail_realistic_search.yaml": None,
        "td3_afcail_realistic_search.yaml": None,
        "ppo_realistic_best_seeds.yaml": 19,
        "ppo_afcail_realistic_best_seeds.yaml": 10,
        "sac_afc_realistic_best_seeds.yaml": 2,
    }
    assert (None if config.trials is None else len(config.trials)) == expected[path.name]


def test_the_script_names_a_bad_config(tmp_path):
    script = load_script("scripts/sweep.py")
    with pytest.raises(InvalidInputError, match=r"hyperparameters \['lr'\] are not arguments"):
        script.main([str(write_config(tmp_path, "bad", grid={"lr": [1e-3]}))])
    with pytest.raises(InvalidInputError, match="sweep config: no file"):
        script.main([str(tmp_path / "missing.yaml")])


@pytest.mark.slow
def test_a_search_config(tmp_path):
    path = write_config(tmp_path, "search", search={
        "num_samples": 3, "space": {"learning_rate": {"loguniform": ["1e-5", 1e-3]},
                                    "seed": {"randint": [0, 100]}},
        "asha": {"grace_period": 1024}})  # fmt: skip
    config = load_config(path)
    assert config.trials is None and config.swept == ("learning_rate", "seed")
    assert config.search["asha"] == {"grace_period": 1024, "reduction_factor": 2, "max_t": 4096}


# --- sweeps on Ray --------------------------------------------------------------------------


def kill_when(condition, kill, timeout: float = 1800.0) -> dict:
    """A thread that calls ``kill(found)`` once ``condition()`` returns something; the dict
    returned says what it found (``{}`` if it timed out). The timeout is generous: on a
    loaded machine a trial can take minutes to reach its checkpoint, and the thread only
    watches (a daemon; the test's own assertion reports a trial that was never caught)."""
    state: dict = {}

    def watch():
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = condition()
            if found:
                state.update(found)
                kill(found)
                return
            time.sleep(0.05)

    threading.Thread(target=watch, daemon=True).start()
    return state


def sweep_with_a_worker_killed(path: Path, trial: str) -> tuple[list[dict], int]:
    """Run the sweep of ``path`` and SIGKILL the worker process of ``trial`` once it stored
    its second checkpoint (1024, 2048 steps): the driver has had the first for a while
    (Tune's result files reach the storage only every ~10 s; checkpoints at once). Returns
    the summary rows and the killed process id."""
    config = yaml.safe_load(path.read_text())
    experiment = Path(config["storage_path"]) / config["name"]

    def checkpointed():
        stored = list((experiment / trial).glob("checkpoint_*/sweep_result.json"))
        log = read_log(experiment / "runs" / trial)
        return {"pid": log[0]["pid"]} if len(stored) >= 2 and log else None

    killed = kill_when(checkpointed, lambda found: os.kill(found["pid"], signal.SIGKILL))
    rows = run_sweep(path, verbose=0)
    assert killed, f"{trial} finished before its worker could be killed"
    return rows, killed["pid"]


@pytest.mark.slow
def test_two_trial_sweep_on_the_embedded_ray_with_a_worker_killed_mid_trial(tmp_path):
    # one sweep for both (Ray's start-up dominates): trial 0's worker process is killed
    # once its first checkpoint is stored; trial 1 runs undisturbed
    path = write_config(tmp_path, "seeds", grid={"seed": [0, 1]})
    experiment = tmp_path / "store" / "seeds"

    rows, killed = sweep_with_a_worker_killed(path, "00000_seed=0")
    assert sorted((r["trial"], r["status"], r["attempts"]) for r in rows) == [
        ("00000_seed=0", "finished", 2), ("00001_seed=1", "finished", 1)]  # fmt: skip
    summary = (experiment / "summary.csv").read_text().splitlines()
    assert summary[0].startswith(
        "trial,status,seed,timesteps,eval_reward_mean,eval_rms_position_error_mm_mean,reward,"
    )
    assert len(summary) == 3
    for row in rows:
        run_dir = experiment / row["run"]
        check_finished_run(run_dir, int(row["seed"]))
        comparison = json.loads((run_dir / "comparison.json").read_text())
        reports = results_of(experiment / row["trial"])
        assert reports[-1]["reward"] == comparison["ppo_residual"]["reward_mean"] == row["reward"]
        assert {(r["torch_threads"], r["numba_threads"]) for r in reports[:-1]} == {(1, 1)}

    # the killed trial started once from scratch, was restored once by a new worker process
    # from a checkpoint at >= 1024 steps (its learning curve continued), finished once
    log = read_log(experiment / "runs" / "00000_seed=0")
    assert [e["event"] for e in log] == ["start", "restore", "finish"]
    assert log[0]["pid"] == killed != log[1]["pid"]
    assert log[1]["timesteps"] >= 1024

    # the undisturbed trial: every evaluation reached Tune with the numbers EvalCallback
    # wrote, then the final report
    run_dir = experiment / "runs" / "00001_seed=1"
    assert events(run_dir) == ["start", "finish"]
    reports = results_of(experiment / "00001_seed=1")
    with np.load(run_dir / "eval" / "evaluations.npz") as saved:
        means = saved["results"].mean(axis=1).tolist()
    # (the last evaluation, at the budget, with the final report)
    assert [r["timesteps"] for r in reports] == EVALUATIONS
    assert [r["eval_reward_mean"] for r in reports] == means
    # and it is train.main itself: the same arguments outside Ray give the same policy
    direct = train.main(train.Args(**{**TINY_FIELDS, "held_out": (), "seed": 1,
                                      "progress_bar": False, "out": str(tmp_path / "direct")},
                                   hyperparams=TINY_PPO))  # fmt: skip
    swept = json.loads((run_dir / "comparison.json").read_text())
    for key in ("reward_mean", "rms_position_error_mm_mean", "peak_torque_nm_mean"):
        assert direct["ppo_residual"][key] == swept["ppo_residual"][key]
    with pytest.raises(InvalidInputError, match="exists: continue it with --resume"):
        run_sweep(path, verbose=0)


@pytest.mark.slow
def test_a_search_with_optuna_and_asha(tmp_path):
    path = write_config(tmp_path, "search", args={**TINY, "total_timesteps": 3072}, search={
        "num_samples": 2, "seed": 0, "space": {"learning_rate": {"loguniform": [1.0e-5, 1.0e-3]}},
        "asha": {"grace_period": 1024}})  # fmt: skip
    rows = run_sweep(path, verbose=0)
    experiment = tmp_path / "store" / "search"
    assert len(rows) == 2 and len({r["learning_rate"] for r in rows}) == 2
    assert rows[0]["status"] == "finished"  # ASHA passes the first trial at each rung
    for row in rows:
        assert 1e-5 <= float(row["learning_rate"]) <= 1e-3
        params = json.loads((experiment / row["trial"] / "params.json").read_text())["args"]
        assert params["learning_rate"] == pytest.approx(float(row["learning_rate"]), rel=1e-3)
        if row["status"] == "finished":
            assert row["timesteps"] == 3072 and (experiment / row["run"] / "model.zip").is_file()
        else:  # stopped at a rung (1024, 2048 env steps), no comparison
            assert row["status"] == "stopped" and row["timesteps"] in (1024, 2048)
            assert row["reward"] is None and row["run"] == ""


@pytest.mark.slow
def test_a_grid_over_the_algorithm_with_the_sac_worker_killed(tmp_path):
    from stable_baselines3.common.save_util import load_from_pkl

    # PPO and SAC side by side: each trains with its own file's hyperparameters
    # (hyperparams/<algo>.yml) and the sweep's learning_rate and batch_size, both of which
    # either algorithm takes (a key only one takes belongs in a list of trials); the SAC
    # trial's worker is killed once its second checkpoint is stored (1024, 2048 steps)
    args = {**TINY_FIELDS, "total_timesteps": 3072, "checkpoint_freq": 3072,
            "learning_rate": 1e-4, "batch_size": 64}  # fmt: skip
    path = write_config(tmp_path, "algos", args=args, grid={"algo": ["ppo", "sac"]})
    experiment = tmp_path / "store" / "algos"

    rows, killed = sweep_with_a_worker_killed(path, "00001_algo=sac")
    assert sorted((r["trial"], r["status"], r["attempts"]) for r in rows) == [
        ("00000_algo=ppo", "finished", 1), ("00001_algo=sac", "finished", 2)]  # fmt: skip
    curves = {}
    for row in rows:
        run_dir = experiment / row["run"]
        saved = json.loads((run_dir / "args.json").read_text())
        hp = saved["resolved_hyperparams"]
        assert saved["algo"] == row["algo"]
        assert (hp["learning_rate"], hp["batch_size"]) == (1e-4, 64)
        comparison = json.loads((run_dir / "comparison.json").read_text())
        trained = f"{row['algo']}_residual"
        assert comparison["meta"]["trained"] == trained
        assert row["reward"] == comparison[trained]["reward_mean"]
        assert {f.name.split("_")[0] for f in (run_dir / "checkpoints").iterdir()} == {row["algo"]}
        with np.load(run_dir / "eval" / "evaluations.npz") as evaluations:
            assert evaluations["timesteps"].tolist() == [0, 1024, 2048, 3072]
            curves[row["algo"]] = evaluations["results"].mean(axis=1).tolist()
    # SAC is still in its warm-up (learning_starts 5000 in hyperparams/sac.yml): no update,
    # its zeroed actor adds no torque, so every evaluation is the first one, AFCAIL alone
    # (the comparison's model is then the initial policy: it tracks exactly as AFCAIL);
    # PPO updates after its first rollout of 4 x 256 steps (the evaluation at 1024 comes
    # at the rollout's last step, before the update; the later ones after it)
    assert curves["sac"] == [curves["sac"][0]] * 4
    assert curves["ppo"][0] == curves["ppo"][1] == curves["sac"][0] != curves["ppo"][2]
    sac = json.loads((experiment / "runs" / "00001_algo=sac" / "comparison.json").read_text())
    assert sac["sac_residual"]["rms_position_error_mm_mean"] == sac["afcail"]["rms_position_error_mm_mean"]  # fmt: skip
    # the SAC trial was restored by a new worker from a checkpoint that holds its replay
    # buffer: 4 robots x (steps / 4 - 1) vector steps (SB3 calls the callbacks of a vector
    # step before it stores its transitions, so the checkpoint's own step is not in it, as
    # with SB3's CheckpointCallback)
    log = read_log(experiment / "runs" / "00001_algo=sac")
    assert [e["event"] for e in log] == ["start", "restore", "finish"]
    restored = log[1]["timesteps"]
    assert log[0]["pid"] == killed != log[1]["pid"] and restored in (1024, 2048)
    (buffer_file,) = experiment.glob(f"00001_algo=sac/checkpoint_*/checkpoints/sac_replay_buffer_{restored}_steps.pkl")  # fmt: skip
    buffer = load_from_pkl(buffer_file)
    assert (buffer.n_envs, buffer.pos, buffer.full) == (4, restored // 4 - 1, False)


@pytest.mark.slow
def test_two_trial_sweep_on_a_two_node_cluster(tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        worker = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        nodes = {cluster.head_node.node_id, worker.node_id}
        assert {cluster.head_node.node_ip_address, worker.node_ip_address} == {"127.0.0.1"}
        path = write_config(tmp_path, "cluster", grid={"seed": [0, 1]})
        rows = run_sweep(path, address=cluster.address, verbose=0)
    finally:
        cluster.shutdown()
    assert [r["status"] for r in rows] == ["finished", "finished"]
    # one CPU per node and per trial: the two trials ran on the two nodes at once
    assert {r["node_id"] for r in rows} == nodes
    experiment = tmp_path / "store" / "cluster"
    for row in rows:
        check_finished_run(experiment / row["run"], int(row["seed"]))
        assert {r["node_id"] for r in results_of(experiment / row["trial"])} == {row["node_id"]}


@pytest.mark.slow
def test_a_killed_driver_resumes_without_rerunning_finished_trials(tmp_path):
    from ray.tune import ExperimentAnalysis

    # a short and a long trial side by side: kill the driver (and its embedded Ray) once it
    # has recorded the short one as finished and a checkpoint of the long one
    path = write_config(tmp_path, "driver", trials=[
        {"seed": 0, "total_timesteps": 2048}, {"seed": 1, "total_timesteps": 8192}])  # fmt: skip
    experiment = tmp_path / "store" / "driver"
    short, long = (experiment / "runs" / n for n in ("00000_seed=0_total_timesteps=2048",
                                                     "00001_seed=1_total_timesteps=8192"))  # fmt: skip
    # Tune's own knob: its state is saved every second (auto: every 10 s or more)
    env = {**os.environ, "TUNE_GLOBAL_CHECKPOINT_S": "1"}
    driver = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "sweep.py"), str(path),
                               "--verbose", "0"], start_new_session=True, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip

    def midway():  # what the driver saved: the short trial done, a checkpoint of the long one
        try:
            trials = {t.trial_id[-1]: t for t in ExperimentAnalysis(str(experiment)).trials}
        except Exception:  # not written yet
            return None
        if len(trials) < 2 or trials["0"].status != "TERMINATED" or trials["1"].checkpoint is None:  # fmt: skip
            return None
        if "finish" in events(long):
            return None
        return {"timesteps": trials["1"].last_result["timesteps"]}

    killed = kill_when(midway, lambda _: os.killpg(driver.pid, signal.SIGKILL))
    driver.wait(timeout=1800)
    assert killed, "the sweep ended before its driver could be killed"
    assert "finish" not in events(long)
    changed = write_config(tmp_path, "driver", trials=[{"seed": 0}, {"seed": 1}])
    with pytest.raises(InvalidInputError, match="differs from the config the sweep started with"):
        run_sweep(changed, resume=True, verbose=0)
    path.write_text((experiment / "sweep.yaml").read_text())
    rows = {r["trial"]: r for r in run_sweep(path, resume=True, verbose=0)}
    assert [r["status"] for r in rows.values()] == ["finished", "finished"]
    assert events(short) == ["start", "finish"]  # not handed out again
    log = read_log(long)
    assert [e["event"] for e in log] == ["start", "restore", "finish"]
    assert log[1]["timesteps"] >= 1024 and log[1]["pid"] != log[0]["pid"]
    with np.load(long / "eval" / "evaluations.npz") as saved:
        assert saved["timesteps"].tolist() == list(range(0, 8193, 1024))
    assert json.loads((long / "args.json").read_text())["resume"] == str(long)


@pytest.mark.slow
def test_a_trial_finished_after_tunes_last_save_is_not_trained_again(tmp_path):
    # Tune saves its state at the start only (TUNE_GLOBAL_CHECKPOINT_S: an hour); the driver
    # dies once the short trial finished: the resumed sweep hands it out again, and the trial
    # finds its finished run folder and reports it instead of training
    path = write_config(tmp_path, "stale", trials=[
        {"seed": 0, "total_timesteps": 1024}, {"seed": 1, "total_timesteps": 4096}])  # fmt: skip
    short = tmp_path / "store" / "stale" / "runs" / "00000_seed=0_total_timesteps=1024"
    env = {**os.environ, "TUNE_GLOBAL_CHECKPOINT_S": "3600"}
    driver = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "sweep.py"), str(path),
                               "--verbose", "0"], start_new_session=True, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    killed = kill_when(lambda: (short / "sweep_result.json").is_file() and {"done": True},
                       lambda _: os.killpg(driver.pid, signal.SIGKILL))  # fmt: skip
    driver.wait(timeout=1800)
    assert killed, "the sweep ended before its driver could be killed"
    before = json.loads((short / "sweep_result.json").read_text())
    rows = {r["trial"]: r for r in run_sweep(path, resume=True, verbose=0)}
    assert [r["status"] for r in rows.values()] == ["finished", "finished"]
    assert events(short) == ["start", "finish", "already_finished"]
    assert rows[short.name]["reward"] == before["reward"] and rows[short.name]["attempts"] == 1
    check = json.loads((short / "comparison.json").read_text())["meta"]["total_timesteps"]
    assert check == 1024


@pytest.mark.slow  # needs Ray (the [sweep] extra)
def test_resume_needs_the_same_config(tmp_path):
    path = write_config(tmp_path, "nothing", grid={"seed": [0]})
    with pytest.raises(InvalidInputError, match="--resume: no sweep to resume"):
        run_sweep(path, resume=True, verbose=0)
    store = tmp_path / "store" / "nothing"
    store.mkdir(parents=True)
    (store / "sweep.yaml").write_text(yaml.safe_dump({"name": "nothing"}))
    with pytest.raises(InvalidInputError, match="exists: continue it with --resume"):
        run_sweep(path, verbose=0)


def test_the_last_evaluation_reports_the_rms_error(tmp_path):
    from agents.sweep import EVAL_METRICS, _last_evaluation

    (tmp_path / "eval").mkdir()
    np.savez(tmp_path / "eval" / "evaluations.npz", timesteps=[0, 50], results=[[1.0, 3.0], [2.0, 6.0]],
             rms_position_error_mm=[[1.5, 1.7], [1.2, 1.0]])  # fmt: skip
    last = _last_evaluation(tmp_path)
    assert set(EVAL_METRICS) <= set(last) and last["timesteps"] == 50
    assert last["eval_reward_mean"] == 4.0 and last["eval_rms_position_error_mm_mean"] == 1.1
