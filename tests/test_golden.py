"""Bitwise identity of the default outputs across refactors: SHA-256 digests of

- ``RRR3Track-v0`` rollouts of every registered task (seeded random actions, resets on
  termination), and of the native vector env with autoresets;
- :func:`rrr3_gym.closed_loop.run_closed_loop` runs of PID, AFC and AFCAIL;
- the shipped policy's comparison against the paper's controllers (one seeded episode each
  under the paper's disturbance, the ``agents.evaluation`` path of ``make demo``).

The digests were recorded from the code before the controllers' refactor (the compiled
laws moved into ``controllers/``): a change of any bit of these outputs fails here.
``tests/test_reproduction.py`` holds the digest of ``claims.json``.
"""

from __future__ import annotations

import hashlib
import json

import gymnasium as gym
import numpy as np
import pytest

import rrr3_gym
from controllers import AFC, AFCAIL, PID
from rrr3_gym.closed_loop import run_closed_loop

STEPS = 120


def digest_arrays(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def digest_json(payload) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _rollout(env_id: str) -> str:
    env = gym.make(env_id)
    rng = np.random.default_rng(7)
    scale = 1.0 if env_id == "RRR3Track-v0" else 0.5
    obs, _ = env.reset(seed=3)
    rows = [obs]
    for _ in range(STEPS):
        obs, reward, terminated, truncated, info = env.step(scale * rng.uniform(-1, 1, 3))
        rows += [obs, [reward, terminated, truncated], info["tracking_error"], info["torque"]]
        if "IN" in info:
            rows += [info["IN"], [info["learning"]]]
        if terminated or truncated:
            obs, _ = env.reset()
            rows.append(obs)
    env.close()
    return digest_arrays(rows)


ROLLOUTS = {
    "RRR3Track-v0": "f9f79ea6857fc2bdb8fb3ff33f48e4f01e4a679ff386f062486152d6e9b0a9fa",
    "RRR3TrackPID-v0": "ca112beb3c86ea0d57e96db56e70c6d34fae458028e56ed659f91b9ecf5caeae",
    "RRR3TrackAFC-v0": "3d72a47d42a0f8bc03c5da02911996b35d31e52dce8305608f001ecdde39cc10",
    "RRR3TrackAFCAIL-v0": "b10f3d7e10f2fb22cb164071ba1d1deb3d07b67d98f410a1ee86969f4aad0856",
}


@pytest.mark.parametrize("env_id", sorted(ROLLOUTS))
def test_v0_rollouts_are_bitwise_unchanged(env_id):
    assert env_id in rrr3_gym.TASKS.values()
    assert _rollout(env_id) == ROLLOUTS[env_id]


VECTOR = "e3eccd2054a375ed4843a16e6b80ee7a77a2cd8469c4e9b60a0c215c8a6e4c65"


def test_vector_env_rollout_is_bitwise_unchanged():
    env = gym.make_vec(
        "RRR3TrackAFCAIL-v0", num_envs=3, vectorization_mode="vector_entry_point",
        disturbance="random", initial_inertia="random", max_episode_steps=25,
    )  # fmt: skip
    rng = np.random.default_rng(5)
    obs, _ = env.reset(seed=11)
    rows = [obs]
    for _ in range(60):
        obs, reward, terminated, truncated, info = env.step(0.5 * rng.uniform(-1, 1, (3, 3)))
        rows += [obs, reward, terminated, truncated, info["IN"], info["torque"]]
    env.close()
    assert digest_arrays(rows) == VECTOR


CLOSED_LOOP = {
    "pid": "cfcca006b549589d8ffdbdd0c115288ee08e6d8d0b64716a4ee59883509b52a1",
    "afc": "1770246a8daaae4dec111945980b5f1acef3054ed4e547a672441cf23db189df",
    "afcail": "49c5e44898f0e854e4bbe098e412510df08c1459be1ff9238235fc3d79f8e602",
}


@pytest.mark.parametrize("name", sorted(CLOSED_LOOP))
def test_closed_loop_runs_are_bitwise_unchanged(name):
    controller = {"pid": PID, "afc": AFC, "afcail": lambda: AFCAIL(num_robots=2)}[name]()
    r = run_closed_loop(None, controller, "paper", "paper", duration=0.6)
    keys = ("t", "theta", "theta_dot", "theta_ddot", "pose", "tau", "position_error")
    extra = ("IN", "learning") if name == "afcail" else ()
    assert digest_arrays([r[k] for k in keys + extra]) == CLOSED_LOOP[name]


COMPARISON = "e7103daf26a08517480cc74749bb0c9f8bab04ba98665ab7b5fb4f740f127284"
"""The whole comparison before the controllers' refactor (it held PID, AFC, AFCAIL and the policy only)."""


def test_shipped_comparison_is_bitwise_unchanged():
    from agents.evaluation import run_comparison
    from agents.policy import load_policy

    policy = load_policy(rrr3_gym_root() / "agents" / "pretrained" / "ppo" / "RRR3TrackAFCAIL-v0")
    comparison, _ = run_comparison(
        {"ppo_residual": policy}, n_episodes=1, seed=1000, reference="ppo_residual"
    )
    assert digest_json(paper_entries(comparison)) == COMPARISON


PAPER = ("pid", "afc", "afcail", "ppo_residual")


def paper_entries(comparison: dict) -> dict:
    """The comparison's entries of the paper's controllers and the policy (a law registered
    later adds its own entries beside them)."""
    meta = dict(comparison["meta"])
    meta["env_kwargs"] = {k: v for k, v in meta["env_kwargs"].items() if k in PAPER}
    held = {d: {k: t[k] for k in PAPER} for d, t in comparison["held_out"].items()}
    return {**{k: comparison[k] for k in PAPER}, "held_out": held, "meta": meta}


def rrr3_gym_root():
    from pathlib import Path

    return Path(__file__).resolve().parents[1]
