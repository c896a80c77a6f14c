"""The controller registry (issue 12, item 4): a law is one module plus one ``register``;
the env, its gym id and the batched update then run it; the kernels are cached per law."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import law_example
import numpy as np
import pytest

import rrr3_gym
from controllers import PIDGains, registry
from controllers.registry import token_of, update_batch
from rrr3_gym.errors import InvalidInputError, InvalidParameterError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def example():
    return registry.register("pexample", law_example)


def test_registered_names_are_the_env_controllers_and_the_gym_ids():
    assert registry.names()[:3] == ["pid", "afc", "afcail"]
    assert rrr3_gym.TASKS == {
        None: "RRR3Track-v0", "pid": "RRR3TrackPID-v0", "afc": "RRR3TrackAFC-v0",
        "afcail": "RRR3TrackAFCAIL-v0", **({"pexample": "RRR3TrackPEXAMPLE-v0"}
                                          if "pexample" in registry.names() else {}),
    }  # fmt: skip
    assert rrr3_gym.task_id("ctc") == "RRR3TrackCTC-v0"
    assert rrr3_gym.task_id("adrc") == "RRR3TrackADRC-v0"


def test_a_user_law_is_one_module_and_one_registration(example):
    """The example P law in the env equals PID with ki = kd = 0 (same torques, same
    trajectory), through its own gym id, with its config keyword and observation entry."""
    assert example.options == {"pexample_config": law_example.ProportionalConfig}
    assert rrr3_gym.TASKS["pexample"] == "RRR3TrackPEXAMPLE-v0"
    env = gym.make("RRR3TrackPEXAMPLE-v0", pexample_config=law_example.ProportionalConfig(kp=80.0))
    pid = gym.make("RRR3TrackPID-v0", pid_gains=PIDGains(kp=80.0, ki=0.0, kd=0.0))
    obs, _ = env.reset(seed=1)
    want, _ = pid.reset(seed=1)
    assert obs.shape == (24,) and want.shape == (26,)
    rng = np.random.default_rng(0)
    for k in range(30):
        a = rng.uniform(-1, 1, 3)
        obs, r, _, _, info = env.step(a)
        want, r_want, _, _, info_want = pid.step(a)
        np.testing.assert_array_equal(obs[:23], want[:23])
        np.testing.assert_array_equal(info["base_torque"], info_want["base_torque"])
        assert r == r_want
        # the law's own observation entry: its call count / 100 (10 physics steps per step)
        assert obs[23] == pytest.approx((k + 1) * 10 / 100.0)
    with pytest.raises(InvalidInputError, match="pid_gains is only used with controller in"):
        gym.make("RRR3TrackPEXAMPLE-v0", pid_gains=PIDGains())


def test_the_batched_update_of_a_registered_law(example):
    cfg = law_example.pack(law_example.ProportionalConfig(kp=2.0))
    state = np.zeros((2, law_example.STATE_SIZE))
    th = np.array([[0.1, 0.2, 0.3], [3.0, -3.0, 0.0]])
    th_d = np.array([[0.0, 0.0, 0.0], [-3.0, 3.0, 1.0]])
    z = np.zeros((2, 3))
    out = np.zeros((2, 3))
    status = np.ones(2, dtype=np.int64)
    update_batch(token_of(law_example), cfg, state, np.zeros(2), th, z, z, z, z, th_d, z, z,
                 np.zeros(2), out, status)  # fmt: skip
    wrapped = (th_d - th + np.pi) % (2 * np.pi) - np.pi  # 6 rad apart is 0.28 rad the other way
    np.testing.assert_allclose(out, 2.0 * wrapped, rtol=0, atol=1e-15)
    assert np.all(status == 0) and np.all(state[:, 0] == 1.0)


def test_registration_errors():
    with pytest.raises(
        InvalidParameterError, match=r"lacks \['STATE_SIZE', 'pack', 'reset', 'update'\]"
    ):
        registry.register("broken", type(sys)("broken_law_module"))
    with pytest.raises(InvalidParameterError, match="lower-case identifier"):
        registry.register("Not A Name", law_example)
    with pytest.raises(InvalidInputError, match=r"controller must be one of \[None, 'pid'"):
        gym.make("RRR3Track-v0", controller="nonesuch")


def test_kernels_are_cached_per_law_and_nothing_compiles_after_the_first_step():
    """Two fresh processes on the package's cache folder: the second loads the frame kernel
    of each law from the cache (numba's cache hits, no miss), and neither compiles anything
    after the first step (the signatures stay those of the first step)."""
    script = textwrap.dedent(
        """
        import json, sys
        import numpy as np
        import gymnasium as gym
        import rrr3_gym
        from rrr3_gym.envs import _frame_kernel as FK
        out = {}
        for name in ("pid", "afcail"):  # two laws: two specializations of one kernel
            env = gym.make_vec(rrr3_gym.TASKS[name], num_envs=2,
                               vectorization_mode="vector_entry_point", parallel=False)
            env.reset(seed=0)
            env.step(np.zeros((2, 3)))
            before = len(FK.frame_batch.signatures)
            for _ in range(60):  # past a chunk refill (50 frames)
                env.step(np.zeros((2, 3)))
            out[name] = [before, len(FK.frame_batch.signatures)]
        out["hits"] = sum(FK.frame_batch.stats.cache_hits.values())
        out["misses"] = sum(FK.frame_batch.stats.cache_misses.values())
        print(json.dumps(out))
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    runs = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=600)  # fmt: skip
        assert done.returncode == 0, done.stderr
        runs.append(__import__("json").loads(done.stdout.strip().splitlines()[-1]))
    first, second = runs
    for name in ("pid", "afcail"):
        assert first[name][0] == first[name][1] and second[name][0] == second[name][1]
    assert first["hits"] + first["misses"] == 2  # one specialization per law
    assert second["hits"] == 2 and second["misses"] == 0  # both loaded from the cache
