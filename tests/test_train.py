"""train.py: the command line, a smoke training, the run folder, resume, the comparison."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import textwrap
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pytest
from conftest import load_script

from agents.evaluation import METRICS
from agents.policy import load_policy
from agents.training import find_checkpoint, parse_args
from rrr3_gym.errors import InvalidInputError

train = load_script("train.py")

SMOKE = dict(
    total_timesteps=2048,
    n_envs=4,
    hyperparams={"n_steps": "128", "batch_size": 128, "n_epochs": 2},
    eval_freq=1024,
    checkpoint_freq=1024,
    eval_callback_episodes=1,
    eval_episodes=2,
    held_out=("heldout_step",),
    progress_bar=False,
    tensorboard=False,
)


# --- the command line ---------------------------------------------------------------------


@dataclass
class Toy:
    count: int = 3
    """how many"""
    rate: float = 0.5
    """a rate [1/s]"""
    flag: bool = True
    """switch it"""
    mode: Literal["a", "b"] = "a"
    """which mode"""
    path: str | None = None
    """where"""
    names: tuple[str, ...] = ("x",)
    """several names"""
    pairs: dict[str, str] = field(default_factory=dict)
    """key value pairs"""


def docstrings_under_fields(cls) -> dict[str, str]:
    """The string literal written under each field of dataclass ``cls`` (read from its
    source with ast: the test's own reading, independent of tyro's)."""
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def help_words(cls, capsys) -> str:
    """``--help`` of ``cls`` as one line of words (tyro draws boxes and wraps lines)."""
    with pytest.raises(SystemExit) as exit_:
        parse_args(cls, ["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    return " ".join(text.translate({ord(c): " " for c in "│╭╮╰╯─"}).split())


def test_field_docstrings_are_the_help_text(capsys):
    text = help_words(Toy, capsys)
    for flag, doc in (("--count", "how many"), ("--no-flag", "switch it"),
                      ("--mode", "which mode"), ("--pairs", "key value pairs")):  # fmt: skip
        assert flag in text and doc in text
    # every field of train.Args is documented and its whole documentation reaches --help
    docs = docstrings_under_fields(train.Args)
    assert set(docs) == {f.name for f in dataclasses.fields(train.Args)}
    text = help_words(train.Args, capsys)
    for name, doc in docs.items():
        assert "--" + name.replace("_", "-") in text, name
        assert doc in text, name


def test_parse_args_types():
    args = parse_args(Toy, ["--count", "7", "--no-flag", "--mode", "b", "--path", "None",
                            "--names", "p", "q", "--rate", "2e-3", "--pairs", "a", "1"])  # fmt: skip
    assert args == Toy(count=7, rate=0.002, flag=False, mode="b", path=None, names=("p", "q"),
                       pairs={"a": "1"})  # fmt: skip
    assert parse_args(Toy, []) == Toy()
    with pytest.raises(SystemExit):
        parse_args(Toy, ["--mode", "c"])
    with pytest.raises(SystemExit):
        parse_args(Toy, ["--count", "many"])
    defaults = parse_args(train.Args, [])
    assert defaults == train.Args()


def test_bad_arguments_are_rejected_by_name(tmp_path):
    with pytest.raises(InvalidInputError, match="--total-timesteps must be a positive int"):
        train.main(train.Args(total_timesteps=0, out=str(tmp_path)))
    with pytest.raises(InvalidInputError, match="--held-out must be in"):
        train.main(train.Args(held_out=("gale",), out=str(tmp_path)))
    with pytest.raises(InvalidInputError, match="resume must be a run folder or a checkpoint"):
        find_checkpoint(tmp_path / "nothing.zip")


# --- a smoke training ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    comparison = train.main(train.Args(out=str(out), **SMOKE))
    return out, comparison


def test_run_folder_contents(smoke_run):
    out, _ = smoke_run
    for name in ("model.zip", "vecnormalize.pkl", "args.json", "env_kwargs.json",
                 "comparison.json", "comparison.md", "learning_curve.png", "trajectory.png",
                 "errors.png", "eval/evaluations.npz"):  # fmt: skip
        assert (out / name).is_file(), name
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "ppo_1024_steps.zip", "ppo_2048_steps.zip",
        "ppo_vecnormalize_1024_steps.pkl", "ppo_vecnormalize_2048_steps.pkl",
    ]  # fmt: skip
    assert json.loads((out / "env_kwargs.json").read_text()) == {
        "controller": "afcail", "residual_scale": 10.0, "disturbance": "paper"
    }  # fmt: skip
    args = json.loads((out / "args.json").read_text())
    assert args["total_timesteps"] == 2048 and args["base"] == "task" and args["algo"] == "ppo"


def test_comparison_schema(smoke_run):
    out, comparison = smoke_run
    on_disk = json.loads((out / "comparison.json").read_text())
    # every registered law is a baseline (agents.evaluation.baselines): the paper's three,
    # computed torque and ADRC
    laws = ("pid", "afc", "afcail", "ctc", "adrc")
    assert set(on_disk) == {*laws, "ppo_residual", "held_out", "meta"}
    for name in (*laws, "ppo_residual"):
        entry = on_disk[name]
        for metric in METRICS:
            assert np.isfinite(entry[f"{metric}_mean"]) and entry[f"{metric}_std"] >= 0.0
            assert len(entry["per_episode"][metric]) == 2
        assert entry["n_episodes"] == 2 and entry["seeds"] == [1000, 1001]
    assert set(on_disk["held_out"]) == {"heldout_step"}
    assert set(on_disk["held_out"]["heldout_step"]) == {*laws, "ppo_residual"}
    # an independent prototype's measured facts come out of the same evaluation loop
    assert on_disk["pid"]["rms_position_error_mm_mean"] == pytest.approx(14.9, abs=0.1)
    assert on_disk["afcail"]["rms_position_error_mm_mean"] == pytest.approx(2.21, abs=0.02)
    text = (out / "comparison.md").read_text()
    assert "| afcail |" in text and "Held-out disturbance 'heldout_step'" in text


def test_training_starts_at_afcail(smoke_run):
    out, comparison = smoke_run
    curve = np.load(out / "eval" / "evaluations.npz")
    assert list(curve["timesteps"]) == [0, 1024, 2048]
    # the zero-initialized residual is exactly AFCAIL at step 0 (same reward)
    assert curve["results"][0][0] == pytest.approx(comparison["afcail"]["reward_mean"], abs=1e-4)


def test_load_policy_round_trip(smoke_run):
    out, comparison = smoke_run
    policy = load_policy(out)
    assert policy.env_kwargs == {"controller": "afcail", "residual_scale": 10.0,
                                 "disturbance": "paper"}  # fmt: skip
    from agents.evaluation import evaluate

    assert policy.config.action.residual_scale == 10.0
    again = evaluate(policy, policy.config, n_episodes=1, seed=1000).summary()
    assert again["reward_mean"] == pytest.approx(
        comparison["ppo_residual"]["reward_mean"], abs=1e-9
    )


def test_resume_continues_the_run(smoke_run, tmp_path):
    out, _ = smoke_run
    model_path, norm_path = find_checkpoint(out)
    assert model_path.name == "ppo_2048_steps.zip" and norm_path.is_file()
    args = train.Args(out=str(out), resume=str(out), **{**SMOKE, "total_timesteps": 3072,
                      "checkpoint_freq": 10_000, "plots": False})  # fmt: skip
    comparison = train.main(args)
    assert comparison["meta"]["total_timesteps"] == 3072
    curve = np.load(out / "eval" / "evaluations.npz")
    assert list(curve["timesteps"]) == [0, 1024, 2048, 3072]


def test_scratch_ablation_joins_the_comparison(smoke_run, tmp_path):
    out, _ = smoke_run
    scratch = train.main(train.Args(out=str(tmp_path / "scratch"), base="none",
                                    **{**SMOKE, "held_out": (), "plots": False}))  # fmt: skip
    assert "ppo_scratch" in scratch and "ppo_residual" not in scratch
    assert json.loads((tmp_path / "scratch" / "env_kwargs.json").read_text())["controller"] is None
    both = train.main(train.Args(out=str(out), resume=str(out), compare_runs=(str(tmp_path / "scratch"),),
                                 **{**SMOKE, "total_timesteps": 1024, "held_out": (), "plots": False}))  # fmt: skip
    assert {"ppo_residual", "ppo_scratch"} <= set(both)


@pytest.mark.slow
def test_batched_and_dummy_vec_envs_train_the_same_policy(tmp_path):
    """train.py's default SB3 VecEnv (one batched env) and DummyVecEnv of gym.make envs
    give the same rollouts, hence the same PPO updates and parameters."""
    small = {**SMOKE, "total_timesteps": 1024, "eval_freq": 512, "held_out": (), "plots": False,
             "eval_episodes": 1}  # fmt: skip
    runs = {}
    for vec_env in ("batched", "dummy"):
        train.main(train.Args(out=str(tmp_path / vec_env), vec_env=vec_env, keep="last", **small))
        runs[vec_env] = load_policy(tmp_path / vec_env)
    params = [p.model.policy.state_dict() for p in runs.values()]
    for key in params[0]:
        np.testing.assert_allclose(params[0][key].numpy(), params[1][key].numpy(), rtol=0,
                                   atol=1e-6, err_msg=key)  # fmt: skip
    np.testing.assert_allclose(runs["batched"].obs_rms.mean, runs["dummy"].obs_rms.mean, atol=1e-9)
    curves = [np.load(tmp_path / v / "eval" / "evaluations.npz")["results"] for v in runs]
    np.testing.assert_allclose(curves[0], curves[1], atol=1e-4)


# --- algorithms, tasks, hyperparameter files ----------------------------------------------

TINY_OFF_POLICY = {"learning_starts": 100, "buffer_size": 2000, "batch_size": 64,
                   "policy_kwargs": "{net_arch: [32, 32]}"}  # fmt: skip


def test_task_and_base_combine():
    from agents.training import env_kwargs_of

    assert env_kwargs_of(train.Args()) == {"controller": "afcail", "residual_scale": 10.0,
                                           "disturbance": "paper"}  # fmt: skip
    scratch = {"controller": None, "action_scale": 100.0, "disturbance": "paper"}
    assert env_kwargs_of(train.Args(base="none")) == scratch
    assert env_kwargs_of(train.Args(env_id="RRR3Track-v0")) == scratch
    pid = env_kwargs_of(train.Args(env_id="RRR3TrackPID-v0"))
    assert pid["controller"] == "pid"
    assert env_kwargs_of(train.Args(env_id="RRR3TrackAFCAIL-v0", base="pid")) == pid
    with pytest.raises(InvalidInputError, match="--env-id must be a registered task"):
        env_kwargs_of(train.Args(env_id="RRR3Track-v9"))
    with pytest.raises(InvalidInputError, match="--env-id must be an rrr3_gym task"):
        env_kwargs_of(train.Args(env_id="Pendulum-v1"))
    with pytest.raises(InvalidInputError, match="--base must be 'task', 'none' or one of"):
        env_kwargs_of(train.Args(base="lqr"))


def test_hyperparameter_files_and_overrides(tmp_path):
    from agents.training import load_hyperparams

    ppo = load_hyperparams("ppo", "RRR3TrackAFCAIL-v0")

    assert (ppo["n_timesteps"], ppo["n_envs"], ppo["learning_rate"], ppo["n_steps"]) == (
        1e6, 8, 3e-4, 256)  # fmt: skip
    assert ppo["policy_kwargs"] == {"log_std_init": -1.5,
                                    "net_arch": {"pi": [64, 64], "vf": [64, 64]}}  # fmt: skip
    over = load_hyperparams("sac", "RRR3TrackPID-v0", overrides={
        "learning_rate": "1e-4", "gradient_steps": "4", "ent_coef": "auto", "x": 2.5})  # fmt: skip
    assert (over["learning_rate"], over["gradient_steps"], over["ent_coef"], over["x"]) == (
        1e-4, 4, "auto", 2.5)  # fmt: skip
    with pytest.raises(InvalidInputError, match="has no entry for --env-id 'Foo-v0'"):
        load_hyperparams("td3", "Foo-v0")
    (tmp_path / "d.yml").write_text("default: {n_timesteps: 10}\n")
    assert load_hyperparams("td3", "Foo-v0", tmp_path / "d.yml") == {"n_timesteps": 10}
    with pytest.raises(InvalidInputError, match="are not arguments of PPO"):
        train.main(train.Args(out=str(tmp_path / "bad"), hyperparams={"n_stepz": "3"}, **{
            k: v for k, v in SMOKE.items() if k != "hyperparams"}))  # fmt: skip


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_zero_init_starts_off_policy_residuals_at_the_base(algo):
    from agents.policy import ALGOS
    from agents.training import make_training_env, zero_residual_init

    venv = make_training_env({"controller": "afcail"}, 2, seed=0)
    model = ALGOS[algo]("MlpPolicy", venv, learning_starts=0, buffer_size=100, seed=0,
                        policy_kwargs={"net_arch": [16]}, device="cpu")  # fmt: skip
    obs = np.random.default_rng(0).normal(size=(5, venv.observation_space.shape[0]))
    assert np.abs(model.predict(obs, deterministic=True)[0]).max() > 1e-3
    zero_residual_init(model)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)
    if algo == "sac":  # exploration std exp(log_std_init) = exp(-3) (SB3's default) everywhere
        import torch

        _, log_std, _ = model.actor.get_action_dist_params(torch.as_tensor(obs).float())
        np.testing.assert_allclose(log_std.detach().numpy(), -3.0)
    else:  # the target actor too (it computes the critics' targets)
        import torch

        target = model.actor_target(torch.as_tensor(obs).float()).detach().numpy()
        np.testing.assert_array_equal(target, 0.0)


def afcail_agent_rate_rms_mm(seed: int) -> float:
    """RMS of info["tracking_error"] over one episode of AFCAIL alone (gym.make, zero
    residual): the independent reference of the EvalCallback's log."""
    import gymnasium as gym

    env = gym.make("RRR3TrackAFCAIL-v0")
    env.reset(seed=seed)
    errors, done = [], False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        errors.append(info["tracking_error"])
        done = terminated or truncated
    return 1e3 * float(np.sqrt(np.mean(np.square(errors))))


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_training_run(algo, tmp_path):
    out = tmp_path / algo
    comparison = train.main(train.Args(
        algo=algo, out=str(out), total_timesteps=400, n_envs=2, eval_freq=200,
        checkpoint_freq=400, eval_callback_episodes=1, eval_episodes=1, held_out=(),
        hyperparams=TINY_OFF_POLICY, progress_bar=False, tensorboard=False, plots=False,
    ))  # fmt: skip
    name = f"{algo}_residual"
    assert set(comparison) == {"pid", "afc", "afcail", "ctc", "adrc", name, "held_out", "meta"}
    curve = np.load(out / "eval" / "evaluations.npz")
    assert list(curve["timesteps"]) == [0, 200, 400]
    # zero-initialized: the first evaluation is AFCAIL alone (reward and RMS error)
    assert curve["results"][0][0] == pytest.approx(comparison["afcail"]["reward_mean"], abs=1e-4)
    assert curve["rms_position_error_mm"][0][0] == pytest.approx(afcail_agent_rate_rms_mm(1000),
                                                                 rel=1e-9)  # fmt: skip
    assert np.all(np.diff(curve["wall_seconds"]) > 0)
    policy = load_policy(out)
    assert policy.algo == algo and type(policy.model).__name__ == algo.upper()
    assert (out / "checkpoints" / f"{algo}_replay_buffer_400_steps.pkl").is_file()
    args = json.loads((out / "args.json").read_text())
    assert args["algo"] == algo and args["resolved_hyperparams"]["buffer_size"] == 2000


@pytest.mark.slow
def test_rl_zoo3_trains_with_the_hyperparameter_file(tmp_path):
    """rl-zoo3 reads hyperparams/sac.yml: the start-up gate and the zero-initialized residual
    come through its vec_env_wrapper and callback (no update before learning_starts, so the
    saved model's deterministic residual is still exactly 0)."""
    import subprocess
    import sys

    from stable_baselines3 import SAC

    root = train.__file__.rsplit("/", 1)[0]
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", "RRR3TrackAFCAIL-v0",
           "--gym-packages", "rrr3_gym", "--conf-file", f"{root}/hyperparams/sac.yml",
           "-n", "64", "--eval-freq", "-1", "-f", str(tmp_path), "--seed", "0",
           "--hyperparams", "n_envs:2", "learning_starts:1000", "buffer_size:1000"]  # fmt: skip
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    run = tmp_path / "sac" / "RRR3TrackAFCAIL-v0_1"
    assert (run / "RRR3TrackAFCAIL-v0" / "vecnormalize.pkl").is_file()
    model = SAC.load(run / "RRR3TrackAFCAIL-v0.zip", device="cpu")
    obs = np.random.default_rng(1).normal(size=(4, model.observation_space.shape[0]))
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)


# --- run folders: resume in place, never overwrite unasked --------------------------------


@pytest.mark.slow
def test_resume_finishes_in_its_own_folder_and_nothing_is_overwritten(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default --out runs/ppo_residual lies here
    small = {**SMOKE, "total_timesteps": 1024, "eval_freq": 512, "checkpoint_freq": 512,
             "held_out": (), "plots": False, "eval_episodes": 1}  # fmt: skip
    train.main(train.Args(out="killed", **small))
    for f in ("model.zip", "comparison.json", "comparison.md"):  # as if killed mid-training
        (tmp_path / "killed" / f).unlink()
    resumed = train.main(train.Args(resume="killed", **{**small, "total_timesteps": 1536}))
    assert resumed["meta"]["total_timesteps"] == 1536
    assert (tmp_path / "killed" / "model.zip").is_file()
    assert (tmp_path / "killed" / "comparison.json").is_file()
    assert not (tmp_path / "runs").exists()
    assert json.loads((tmp_path / "killed" / "args.json").read_text())["out"] == "killed"
    # a checkpoint file resumes its own run folder as well
    checkpoint = "killed/checkpoints/ppo_1024_steps.zip"
    with pytest.raises(InvalidInputError, match="finishes in its own folder 'killed'"):
        train.main(train.Args(resume=checkpoint, out="elsewhere", **small))
    with pytest.raises(InvalidInputError, match="the resumed run 'killed' is 'ppo'"):
        train.main(train.Args(resume="killed", algo="sac", **small))
    with pytest.raises(InvalidInputError, match="trained in"):
        train.main(train.Args(resume="killed", base="pid", **small))
    # a new run never replaces a run folder unasked ...
    before = (tmp_path / "killed" / "model.zip").read_bytes()
    with pytest.raises(InvalidInputError, match="already holds a run: pass --overwrite"):
        train.main(train.Args(out="killed", **small))
    assert (tmp_path / "killed" / "model.zip").read_bytes() == before
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("x")
    with pytest.raises(InvalidInputError, match="already holds other files"):
        train.main(train.Args(out="notes", **small))
    with pytest.raises(InvalidInputError, match="replaces only run folders"):
        train.main(train.Args(out="notes", overwrite=True, **small))
    # ... and with --overwrite starts afresh (no stale checkpoints of the old run)
    train.main(train.Args(out="killed", overwrite=True, **{**small, "checkpoint_freq": 10_000}))
    assert list((tmp_path / "killed" / "checkpoints").iterdir()) == []
    assert list(np.load(tmp_path / "killed" / "eval" / "evaluations.npz")["timesteps"]) == [
        0, 512, 1024]  # fmt: skip
