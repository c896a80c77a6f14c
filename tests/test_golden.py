"""Identity of the default outputs across refactors: SHA-256 digests of

- ``RRR3Track-v0`` rollouts of every registered task (seeded random actions, resets on
  termination), and of the native vector env with autoresets;
- :func:`rrr3_gym.closed_loop.run_closed_loop` runs of PID, AFC and AFCAIL;
- the classical entries of the shipped policy's comparison against the paper's controllers
  (one seeded episode each under the paper's disturbance, the ``agents.evaluation`` path of
  ``make demo``); the policy's own entries go through torch and are held to a tolerance.

What is bitwise: everything computed by the numba kernels, compiled without fast-math, so
LLVM keeps IEEE operations in program order (no reassociation, no FMA contraction) on any
x86-64 CPU. What is not: torch's float32 matrix products (MKL picks its sgemm kernel by CPU
vendor and ISA). The rollout digests were recorded on an AVX2 machine and hold on AVX-512.
``tests/test_reproduction.py`` holds the digest of ``claims.json``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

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


# --- the shipped policy's comparison -----------------------------------------------------
# Its classical entries come from the numba kernels alone (no fast-math: IEEE operations in
# program order, the same bits on every x86-64 CPU) and keep a digest. The policy's entries
# go through torch's float32 MLP, whose matrix products run in MKL's sgemm: MKL picks its
# kernel by the CPU's vendor and ISA at run time, so the last bits of every action, and
# through the closed loop every metric, differ between machines. They are compared with a
# stated tolerance against values recorded on one machine.

POLICY = "ppo_residual"
COMPARISON_CLASSICAL = "c1ae4b77cefee88eaad9a5e518c8063669dea27333094539f27f85055aa79959"
"""PID, AFC and AFCAIL entries, held-out entries and meta, without what the policy sets."""

POLICY_REFERENCE = Path(__file__).parent / "data" / "shipped_comparison_policy.json"
"""The policy's entries, recorded on an AMD EPYC (AVX-512) with MKL's default code path."""

POLICY_RTOL = 1e-5
"""Across MKL's code paths on one machine (MKL_CBWR=COMPATIBLE, AVX2, AVX512, default) and
torch thread counts the policy's metrics moved by at most 1.3e-7 relative (peak torque after
start-up; RMS errors 6e-9): 1e-5 leaves a margin of ~80 for other CPUs while a change of the
env, the laws or the policy (>= 1e-4 on these metrics) still fails."""


def shipped_comparison() -> dict:
    from agents.evaluation import run_comparison
    from agents.policy import load_policy

    policy = load_policy(rrr3_gym_root() / "agents" / "pretrained" / "ppo" / "RRR3TrackAFCAIL-v0")
    comparison, _ = run_comparison({POLICY: policy}, n_episodes=1, seed=1000, reference=POLICY)
    return paper_entries(comparison)


def split_policy_part(entries: dict) -> tuple[dict, dict]:
    """(classical, policy): the entries that torch never touches, and those it does (the
    policy's metrics and the meta fields computed from them)."""
    classical = json.loads(json.dumps(entries))
    policy = {POLICY: classical.pop(POLICY)}
    meta = classical["meta"]
    for key in [
        k for k in meta if k.startswith(("ratio_", "held_out_ratio_", "peak_torque_minus_"))
    ]:
        policy["meta/" + key] = meta.pop(key)
    for name, table in classical["held_out"].items():
        policy[f"held_out/{name}"] = table.pop(POLICY)
    return classical, policy


def assert_close_tree(actual, expected, path="", rtol=POLICY_RTOL, atol=1e-9):
    """Floats within rtol (atol for zeros), everything else equal, the same keys."""
    if isinstance(expected, dict):
        assert isinstance(actual, dict) and sorted(actual) == sorted(expected), path
        for k in expected:
            assert_close_tree(actual[k], expected[k], f"{path}/{k}", rtol, atol)
    elif isinstance(expected, list):
        assert isinstance(actual, list) and len(actual) == len(expected), path
        for i, (a, e) in enumerate(zip(actual, expected)):
            assert_close_tree(a, e, f"{path}[{i}]", rtol, atol)
    elif isinstance(expected, float):
        assert actual == pytest.approx(expected, rel=rtol, abs=atol), path
    else:
        assert actual == expected, path


def test_shipped_comparison_classical_entries_are_bitwise_unchanged():
    classical, _ = split_policy_part(shipped_comparison())
    assert digest_json(classical) == COMPARISON_CLASSICAL


def test_shipped_comparison_policy_entries_within_tolerance():
    _, policy = split_policy_part(shipped_comparison())
    assert_close_tree(policy, json.loads(POLICY_REFERENCE.read_text()))


def test_tolerance_check_fails_on_a_real_change():
    """The tolerance is not so loose that a changed metric passes."""
    expected = json.loads(POLICY_REFERENCE.read_text())
    changed = json.loads(json.dumps(expected))
    changed[POLICY]["rms_position_error_mm_mean"] *= 1 + 1e-4
    with pytest.raises(AssertionError, match="rms_position_error_mm_mean"):
        assert_close_tree(changed, expected)


_SUBPROCESS = """
import json, sys
sys.path.insert(0, {tests!r})
import test_golden as g
print("RESULT " + json.dumps(g.split_policy_part(g.shipped_comparison())[1]))
"""


@pytest.mark.slow
@pytest.mark.parametrize(
    "setting",
    [{"MKL_CBWR": "COMPATIBLE"}, {"MKL_CBWR": "AVX2"}, {"OMP_NUM_THREADS": "1"}],
    ids=lambda s: "-".join(f"{k}={v}" for k, v in s.items()),
)
def test_policy_entries_hold_on_every_mkl_code_path(setting):
    """What caught the CPU dependence: MKL_CBWR makes MKL take another sgemm kernel, as
    another CPU would. A digest of the policy's entries fails here (its bits change), the
    stated tolerance holds."""
    import os
    import subprocess
    import sys

    env = {**os.environ, **setting}
    code = _SUBPROCESS.format(tests=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, cwd=rrr3_gym_root()).stdout  # fmt: skip
    line = next(row for row in out.splitlines() if row.startswith("RESULT "))
    assert_close_tree(json.loads(line[len("RESULT ") :]), json.loads(POLICY_REFERENCE.read_text()))


PAPER = ("pid", "afc", "afcail", POLICY)


def paper_entries(comparison: dict) -> dict:
    """The comparison's entries of the paper's controllers and the policy (a law registered
    later adds its own entries beside them)."""
    meta = dict(comparison["meta"])
    meta["env_kwargs"] = {k: v for k, v in meta["env_kwargs"].items() if k in PAPER}
    held = {d: {k: t[k] for k in PAPER} for d, t in comparison["held_out"].items()}
    return {**{k: comparison[k] for k in PAPER}, "held_out": held, "meta": meta}


def rrr3_gym_root():
    return Path(__file__).resolve().parents[1]
