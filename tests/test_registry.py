"""The controller registry: a law is one module plus one ``register``;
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
from controllers import PID, Controller, PIDGains, registry
from controllers.registry import token_of, update_batch
from rrr3_gym.closed_loop import run_closed_loop, wrap_angle
from rrr3_gym.errors import InvalidInputError, InvalidParameterError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def example():
    yield registry.register("pexample", law_example)
    registry.unregister("pexample")  # the other tests see the built-in laws only


def test_registered_names_are_the_env_controllers_and_the_gym_ids():
    assert registry.names()[:3] == ["pid", "afc", "afcail"]
    assert {k: rrr3_gym.TASKS[k] for k in (None, "pid", "afc", "afcail")} == {
        None: "RRR3Track-v0", "pid": "RRR3TrackPID-v0", "afc": "RRR3TrackAFC-v0",
        "afcail": "RRR3TrackAFCAIL-v0",
    }  # fmt: skip
    assert list(rrr3_gym.TASKS) == [None, *registry.names()]  # one id per registered law
    assert all(rrr3_gym.TASKS[k] in gym.registry for k in rrr3_gym.TASKS)
    assert rrr3_gym.task_id("ctc") == "RRR3TrackCTC-v0"
    assert rrr3_gym.task_id("adrc") == "RRR3TrackADRC-v0"


@pytest.mark.slow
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
    update_batch(token_of(law_example), cfg, state, np.zeros(2), (th, z, z, z, z), (th_d, z, z),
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


@pytest.mark.slow
def test_kernels_are_cached_per_law_and_nothing_compiles_after_the_first_step():
    """Two fresh processes on the package's cache folder: the built-in laws share one
    compiled frame kernel (one specialization for both), the second process loads it from
    the cache (numba's cache hit, no miss), and neither compiles anything after the first
    step (the signatures stay those of the first step)."""
    script = textwrap.dedent(
        """
        import json, sys
        import numpy as np
        import gymnasium as gym
        import rrr3_gym
        from rrr3_gym.envs import _frame_kernel as FK
        out = {}
        for name in ("pid", "afcail"):  # two built-in laws: one compiled kernel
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
    assert first["pid"][0] == first["afcail"][0] == 1  # the second law compiled nothing
    assert first["hits"] + first["misses"] == 1  # one specialization for both laws
    assert second["hits"] == 1 and second["misses"] == 0  # loaded from the cache


class PythonProportional(Controller):
    """A user's controller in plain numpy (the contract, no numba): tau = kp wrap(e)."""

    def __init__(self, kp: float, num_robots=None) -> None:
        self.kp, self.num_robots, self.calls = kp, num_robots, 0

    def reset(self, mask=None) -> None:
        self.calls = 0

    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
                 theta_ddot_d, *, position_error=None, pose=None):  # fmt: skip
        self.calls += 1
        return self.kp * wrap_angle(np.asarray(theta_d) - np.asarray(theta))


@pytest.mark.slow  # the fast tier's budget: CI runs it in the full tier
def test_a_python_controller_runs_as_the_envs_base_and_matches_the_compiled_law(example):
    """controller=<object> runs at Python speed (one call per physics step) and gives the
    compiled law's trajectory (to round-off: the torque is formed in numpy)."""
    obj = PythonProportional(80.0)
    env = gym.make("RRR3Track-v0", controller=obj)
    compiled = gym.make(
        "RRR3TrackPEXAMPLE-v0", pexample_config=law_example.ProportionalConfig(kp=80.0)
    )
    obs, _ = env.reset(seed=2)
    want, _ = compiled.reset(seed=2)
    np.testing.assert_array_equal(obs, want[:23])
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-1, 1, 3)
        obs, r, term, _, info = env.step(a)
        want, r_want, _, _, info_want = compiled.step(a)
        assert not term
        np.testing.assert_allclose(obs, want[:23], rtol=0, atol=1e-9)
        np.testing.assert_allclose(info["base_torque"], info_want["base_torque"], atol=1e-9)
        assert r == pytest.approx(r_want, abs=1e-12)
    assert obj.calls == 20 * 10  # once per physics step
    # the closed-loop runner takes it too, and equals PID with ki = kd = 0 there
    a = run_closed_loop(None, PythonProportional(80.0), duration=0.2)
    b = run_closed_loop(None, PID(PIDGains(kp=80.0, ki=0.0, kd=0.0)), duration=0.2)
    np.testing.assert_allclose(a["theta"], b["theta"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["tau"], b["tau"], rtol=0, atol=1e-9)
    with pytest.raises(InvalidInputError, match="num_robots must be 4"):
        gym.make_vec("RRR3Track-v0", num_envs=4, vectorization_mode="vector_entry_point",
                     controller=PythonProportional(1.0))  # fmt: skip


def test_a_registered_law_joins_the_reproduction_and_the_comparison(example):
    """Beside PID/AFC/AFCAIL: its cases in the reproduction's table, its baseline entry."""
    from agents.evaluation import baselines, policy_entries
    from studies import reproduction

    laws = ("ctc", "adrc", "pexample")  # the shipped laws beyond the paper's, then this one
    assert list(reproduction.law_cases()) == [f"{n}_{d}" for n in laws for d in ("none", "paper")]
    results = reproduction.simulate(["pexample_paper", "pid_paper"])
    rows = {r["case"]: r for r in reproduction.metrics_table(results)}
    assert rows["pexample_paper"]["controller"] == "PEXAMPLE"
    # a P law with kp = 100 tracks worse than the paper's PID (no integral, no damping)
    assert rows["pexample_paper"]["rms_joint_mrad"] > rows["pid_paper"]["rms_joint_mrad"]
    assert "pexample" in baselines() and "pexample" in policy_entries()
