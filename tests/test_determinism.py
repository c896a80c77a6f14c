"""Determinism across processes: the same seed and actions give the same
rollout, bit for bit,

- in the native vector env in this process and in Gymnasium's ``AsyncVectorEnv`` of
  ``gym.make`` envs, each in its own freshly spawned interpreter (seed s -> env i gets s + i
  in both), through truncations, terminations and NEXT_STEP autoresets;
- in a single env here and in a fresh ``python`` subprocess (arrays saved and compared).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)

ROOT = Path(__file__).resolve().parents[1]
N = 3
SEED = 11
NUMERIC_INFO = (
    "tracking_error", "orientation_error", "joint_error", "torque", "disturbance",
    "base_torque", "IN", "learning", "reward_position", "reward_orientation", "reward_effort", "t",
)  # fmt: skip
SCENARIOS = {
    # AFCAIL residual, random disturbance and initial IN drawn per env, truncation at 40
    "afcail_random_truncating": dict(
        controller="afcail", disturbance="random", initial_inertia="random", max_episode_steps=40
    ),
    # full-scale random torques: every env fails (singular / assembly) and is autoreset
    "torque_failing": dict(disturbance="random"),
}
STEPS = 120


def _actions(n_envs: int) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1.0, 1.0, (STEPS, n_envs, 3))


def _rollout(env, actions, seed) -> dict:
    """Observations, rewards, flags and the numeric info of every step, stacked."""
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "reward": [], "terminated": [], "truncated": [], "reason": []}
    infos = {k: [] for k in NUMERIC_INFO if k in info}
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        for key, value in zip(
            ("obs", "reward", "terminated", "truncated"), (obs, reward, terminated, truncated)
        ):
            out[key].append(value)
        reason = info.get("termination_reason")  # only on a step where a robot terminated
        if reason is not None and "_termination_reason" in info:
            # Gymnasium's vector infos: where the mask is False the entry means nothing
            # (the native env writes "", AsyncVectorEnv leaves None)
            reason = np.where(info["_termination_reason"], reason, "")
        out["reason"].append(reason)
        for k in infos:
            infos[k].append(info[k])
    result = {k: np.array(v) for k, v in out.items() if k != "reason"}
    result.update({f"info_{k}": np.array(v) for k, v in infos.items()})
    result["reason"] = [[str(r) for r in np.atleast_1d(step)] for step in out["reason"]]
    return result


def _assert_bitwise_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if key == "reason":
            assert a[key] == b[key]
        else:
            # array_equal on float64 is bitwise here: NaN would fail it, and none is allowed
            assert a[key].dtype == b[key].dtype, key
            np.testing.assert_array_equal(a[key], b[key], err_msg=key, strict=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_native_vector_env_equals_async_subprocess_envs(name):
    kw = SCENARIOS[name]
    actions = _actions(N)
    native = gym.make_vec("RRR3Track-v0", num_envs=N, vectorization_mode="vector_entry_point", **kw)
    here = _rollout(native, actions, SEED)
    async_env = gym.make_vec(
        "RRR3Track-v0",
        num_envs=N,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},  # fresh interpreters, not forks of this one
        **kw,
    )
    try:
        there = _rollout(async_env, actions, SEED)
    finally:
        async_env.close()
    _assert_bitwise_equal(here, there)
    ended = here["terminated"] | here["truncated"]
    assert ended.sum() >= N  # the comparison ran through episode ends and autoresets
    # and the comparison is sensitive: another seed gives another rollout
    other = _rollout(
        gym.make_vec("RRR3Track-v0", num_envs=N, vectorization_mode="vector_entry_point", **kw),
        actions,
        SEED + 100,
    )
    assert not np.array_equal(here["obs"], other["obs"])


CHILD = textwrap.dedent(
    """
    import json, sys
    import gymnasium as gym
    import numpy as np
    import rrr3_gym  # noqa: F401
    from tests.test_determinism import _rollout

    kw, seed, path = json.loads(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    actions = np.load(path + ".actions.npy")
    out = _rollout(gym.make("RRR3Track-v0", **kw), actions, seed)
    np.savez(path, reason=np.array(json.dumps(out.pop("reason"))), **out)
    """
)


def test_single_env_equals_a_fresh_python_process(tmp_path):
    kw = dict(controller="afcail", disturbance="random", initial_inertia="random")
    actions = _actions(1)[:, 0]
    path = str(tmp_path / "rollout")
    np.save(path + ".actions.npy", actions)
    run = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(kw), str(SEED), path],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    with np.load(path + ".npz") as saved:
        there = {k: saved[k] for k in saved.files}
    there["reason"] = json.loads(str(there["reason"]))
    here = _rollout(gym.make("RRR3Track-v0", **kw), actions, SEED)
    _assert_bitwise_equal(here, there)
