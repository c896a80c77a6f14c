"""train.py: the command line, a smoke training, the run folder, resume, the comparison."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pytest
from conftest import load_script

from agents.evaluation import METRICS
from agents.policy import load_policy
from agents.training import build_parser, field_docs, find_checkpoint, parse_args
from rrr3_gym.errors import InvalidInputError

train = load_script("train.py")

SMOKE = dict(
    total_timesteps=2048,
    n_envs=4,
    n_steps=128,
    batch_size=128,
    n_epochs=2,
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


def test_field_docstrings_are_the_help_text():
    assert field_docs(Toy)["rate"] == "a rate [1/s]"
    text = build_parser(Toy).format_help()
    for flag, doc in (
        ("--count", "how many"),
        ("--no-flag", "switch it"),
        ("--mode", "which mode"),
    ):
        assert flag in text and doc in text
    # every field of train.Args is documented and reaches --help
    docs = field_docs(train.Args)
    assert set(docs) == {f.name for f in dataclasses.fields(train.Args)}
    help_text = " ".join(build_parser(train.Args).format_help().split())
    assert (
        "--total-timesteps" in help_text and " ".join(docs["residual_scale"].split()) in help_text
    )


def test_parse_args_types():
    args = parse_args(Toy, ["--count", "7", "--no-flag", "--mode", "b", "--path", "None",
                            "--names", "p", "q", "--rate", "2e-3"])  # fmt: skip
    assert args == Toy(count=7, rate=0.002, flag=False, mode="b", path=None, names=("p", "q"))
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
    assert args["total_timesteps"] == 2048 and args["base"] == "afcail"


def test_comparison_schema(smoke_run):
    out, comparison = smoke_run
    on_disk = json.loads((out / "comparison.json").read_text())
    assert set(on_disk) == {"pid", "afc", "afcail", "ppo_residual", "held_out", "meta"}
    for name in ("pid", "afc", "afcail", "ppo_residual"):
        entry = on_disk[name]
        for metric in METRICS:
            assert np.isfinite(entry[f"{metric}_mean"]) and entry[f"{metric}_std"] >= 0.0
            assert len(entry["per_episode"][metric]) == 2
        assert entry["n_episodes"] == 2 and entry["seeds"] == [1000, 1001]
    assert set(on_disk["held_out"]) == {"heldout_step"}
    assert set(on_disk["held_out"]["heldout_step"]) == {"pid", "afc", "afcail", "ppo_residual"}
    # the measured facts of SPEC §4 come out of the same evaluation loop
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

    again = evaluate(policy, policy.env_kwargs, n_episodes=1, seed=1000).summary()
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
