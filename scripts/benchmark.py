"""Speed and memory of rrr3-gym beside Gymnasium's own environments, all in one run.

    python scripts/benchmark.py [--quick] [--repeats 3] [--skip-ppo]
    python scripts/benchmark.py --jax [--device cpu|gpu] [--sizes 1 1024 16384] [--race]

``--jax`` prints only the JAX backend's rows (``rrr3_gym.jax``, the ``[jax]`` extra) beside
the numba vector env and Reacher-v5 in the same run (``scripts/benchmark_jax.py``: what
they are; ``docs/jax_baselines.md``: how to run them on a CPU or a GPU machine).

Rows (median of the repeats; these machines are shared and noisy, so compare the rows of
one run, not numbers across runs):

- yardsticks: Pendulum-v1 and Reacher-v5 (MuJoCo) ``env.step`` through ``gym.make``;
  MuJoCo ``mj_step`` of the same 3-RRR (``rrr3_gym.validation.mujoco_model``);
- physics: one RK4 step of 1 ms of one robot through ``Simulator.step`` (target <= 10 us)
  and per robot in batches of N = 16, 256, 1024 (target <= 1 us per robot at 1024);
- kernels (the profile): ns per robot of the NOC dynamics (one robot, and in SIMD lanes),
  of FK Newton and of one RK4 step in lanes, timed inside compiled loops;
- environment: ``RRR3Track-v0`` through ``gym.make`` (residual on AFCAIL, default
  ``frame_skip`` = 10 physics steps per env step; target >= 1x Reacher-v5), the same with
  a Python controller object as its base (``controller=<object>``, called at every physics
  step: the Python-speed path of the controller contract), and the native
  vector env at N = 1, 16, 256, 1024, each timed over at least ``VECTOR_MIN_STEPS`` steps
  (target >= 10x Reacher-v5 at 1024; at 1024 also with
  ``realism="realistic", randomize=True`` interleaved with the ideal env, target >= 0.8x
  of it), and at N = 256 on
  one core (the cost per robot and env step without threads);
- PPO end to end: env-steps/s of SB3 PPO training on RRR3Track (native batch through
  ``agents.sb3_vec_env``) and on Pendulum-v1 (``DummyVecEnv``), same PPO settings, run in
  interleaved pairs (target >= 0.9x Pendulum's: the median of the pairs' ratios);
- cold start: an N = 1024 AFCAIL vector env in a fresh process on an empty numba cache:
  the first step (compilation included), the second, and the mean of the next 100;
  ``--cold-compile [ID ...]`` prints only the compile rows: ``gym.make`` + ``reset`` + the
  first step of each given id alone (target <= 15 s) and of every registered id in one
  process (target <= 60 s in total), and the kernels compiled after the first steps
  (target: none);
- rendering: ``render()`` frames/s (rgb_array);
- memory: peak resident memory of a process stepping the N = 1024 vector env, minus the
  same process without it.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time

import numpy as np

START = np.array([0.5, 0.3, -np.pi / 2])
PPO_SETTINGS = dict(n_steps=256, batch_size=256, n_epochs=4, learning_rate=3e-4, gamma=0.99)
"""The PPO hyperparameters of both end-to-end rows (8 envs, MlpPolicy, torch 1 thread)."""
PPO_ENVS = 8
VECTOR_MIN_STEPS = 100
"""Timed steps of a vector env row at least: two refills of the disturbance chunks
(``rrr3_gym.envs.core.CHUNK_FRAMES`` = 50 frames), so that a rate is a mean over steps
with their stalls included."""


def gym_env_rate(env_id: str, n_steps: int, **kwargs) -> float:
    """Steps/s of ``gym.make(env_id, **kwargs)`` (wrappers and resets included) under seeded
    random actions (zero residual for RRR3Track-v0 with a base controller)."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    scale = 0.0 if kwargs.get("controller") else 1.0
    actions = [env.action_space.sample() * scale for _ in range(n_steps)]
    for a in actions[:50]:  # compile / warm up
        if any(env.step(a)[2:4]):
            env.reset()
    start = time.perf_counter()
    for a in actions:
        if any(env.step(a)[2:4]):
            env.reset()
    rate = n_steps / (time.perf_counter() - start)
    env.close()
    return rate


def vector_env_rate(num_envs: int, n_steps: int, **kwargs) -> float:
    """Env-steps/s (robots x steps per second) of the native vector env, zero residual."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401

    env = gym.make_vec(
        "RRR3Track-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )
    env.reset(seed=0)
    actions = np.zeros((num_envs, 3))
    for _ in range(8):  # compile, and let parallel=None probe threads against one core
        env.step(actions)
    start = time.perf_counter()
    for _ in range(n_steps):
        env.step(actions)
    rate = num_envs * n_steps / (time.perf_counter() - start)
    env.close()
    return rate


class NumpyPID:
    """The paper's PID written in plain numpy against the controller contract
    (``controllers.Controller``): what a user brings as ``controller=<object>``."""

    num_robots = None

    def __init__(self, kp=100.0, ki=20.0, kd=40.0) -> None:
        self.gains = (kp, ki, kd)
        self.reset()

    def reset(self, mask=None) -> None:
        self.integral, self.t_prev = np.zeros(3), None

    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
                 theta_ddot_d, *, position_error=None, pose=None):  # fmt: skip
        e = (theta_d - theta + np.pi) % (2 * np.pi) - np.pi
        self.integral += e * (0.0 if self.t_prev is None else t - self.t_prev)
        self.t_prev = t
        kp, ki, kd = self.gains
        return kp * e + ki * self.integral + kd * (theta_dot_d - theta_dot)


def cold_start(num_envs: int = 1024) -> tuple[float, float, float]:
    """[s] first step, second step and mean of the next 100 steps of an AFCAIL vector env
    of ``num_envs`` robots in a fresh process on an empty numba cache."""
    import os
    import tempfile

    script = (
        "import time, numpy as np, gymnasium as gym, rrr3_gym\n"
        f"env = gym.make_vec('RRR3TrackAFCAIL-v0', num_envs={num_envs}, "
        "vectorization_mode='vector_entry_point')\n"
        "env.reset(seed=0); a = np.zeros((env.num_envs, 3)); t = []\n"
        "for _ in range(102):\n"
        "    s = time.perf_counter(); env.step(a); t.append(time.perf_counter() - s)\n"
        "print(t[0], t[1], sum(t[2:]) / 100)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                             text=True, check=True)  # fmt: skip
    first, second, rest = (float(v) for v in out.stdout.split()[-3:])
    return first, second, rest


_COLD_CHILD = """
import json, sys, time
from numba.core import event
compiles = []
class Count(event.Listener):
    def on_start(self, ev):
        compiles.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Count())
t0, c0 = time.perf_counter(), time.process_time()
import numpy as np, gymnasium as gym, rrr3_gym
ids = sys.argv[1:]
out = {"import": time.perf_counter() - t0, "first": {}, "first_cpu": {}}
envs = []
for env_id in ids:
    s, c = time.perf_counter(), time.process_time()
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(np.zeros(3))
    out["first"][env_id] = time.perf_counter() - s
    out["first_cpu"][env_id] = time.process_time() - c
    envs.append(env)
before = len(compiles)
for env in envs:  # later steps, a reset and an episode's worth: nothing may compile
    for _ in range(3):
        env.step(np.zeros(3))
    env.reset(seed=1)
    env.step(np.zeros(3))
out["compiled_after_first_steps"] = compiles[before:]
out["total"] = time.perf_counter() - t0
out["total_cpu"] = time.process_time() - c0
print(json.dumps(out))
"""


def cold_compile(env_ids, every) -> dict:
    """[s] on an empty numba cache, each in a fresh process: ``gym.make(id)``, ``reset``
    and the first step (compilation included) of each id of ``env_ids`` alone, then of all
    the ids ``every`` in one process (its total, and the kernels compiled after the first
    steps)."""
    import os
    import tempfile

    def run(ids):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            out = subprocess.run([sys.executable, "-c", _COLD_CHILD, *ids], env=env,
                                 capture_output=True, text=True, check=True)  # fmt: skip
        return json.loads(out.stdout.strip().splitlines()[-1])

    alone = {}
    for env_id in env_ids:
        res = run([env_id])
        alone[env_id] = (res["first"][env_id], res["first_cpu"][env_id])
    together = run(list(every))
    return {"alone": alone, "together": together}


def simulator_rate(num_robots: int | None, n_steps: int, parallel: bool | None = None) -> float:
    """Robot-steps/s of ``Simulator.step`` (one RK4 step of 1 ms per call) from the paper's
    start pose under small random torques, in chunks of 0.5 s (reset untimed) so that no
    robot drifts into a singularity."""
    from rrr3_gym import RRR3Params
    from rrr3_gym.simulator import Simulator

    n = 1 if num_robots is None else num_robots
    sim = Simulator(RRR3Params(), num_robots=num_robots, parallel=parallel)
    rng = np.random.default_rng(0)
    poses = START + rng.uniform(-0.02, 0.02, (n, 3))
    tau = rng.normal(0.0, 0.3, (n, 3))
    if num_robots is None:
        poses, tau = poses[0], tau[0]
    sim.reset(pose=poses)
    sim.step(tau)  # compile / warm up
    elapsed, done = 0.0, 0
    while done < n_steps:
        chunk = min(500, n_steps - done)
        sim.reset(pose=poses)
        start = time.perf_counter()
        for _ in range(chunk):
            sim.step(tau)
        elapsed += time.perf_counter() - start
        done += chunk
    return n * n_steps / elapsed


def kernel_costs(n_calls: int) -> dict[str, float]:
    """ns per robot of the physics kernels, timed inside compiled loops (no Python in
    between): the NOC dynamics of one robot (``accel_fast``) and in lanes of LANES robots
    (``accel_lanes``), FK Newton in lanes from a converged guess, and one RK4 step in lanes
    (measurement + warm step, as in the env; the plant kernels with the ideal path's zero
    flags), from the paper's start pose."""
    from numba import njit

    from rrr3_gym import RRR3Params
    from rrr3_gym import _kernels as K
    from rrr3_gym.kinematics import inverse_kinematics

    p = RRR3Params()
    pk, L = p.packed(), K.LANES
    rng = np.random.default_rng(0)
    poses = START + rng.uniform(-0.02, 0.02, (L, 3))
    th = inverse_kinematics(p, poses)
    thd = rng.normal(0.0, 0.5, (L, 3))
    idx = np.arange(L)
    W = np.zeros(K.LANES_WS_SIZE)

    @njit
    def run(which, n, pk, W, th, thd, poses, idx):
        # the plant flags of the ideal path, values (a constant would compile another copy)
        ideal, no = np.int64(0), np.bool_(False)
        J = np.empty((3, 3))
        out = np.empty(3)
        tau = np.zeros(3)
        for k in range(n):
            if k % 200 == 0:  # back to the start: stay away from singularities
                K.load_plant_lanes(pk, W, th, thd, poses, idx, L, no)
            if which == 0:
                K.accel_fast(pk, th[0], thd[0], poses[0], tau, out, J)
            elif which == 1:
                K.accel_lanes(pk, W, L)
            elif which == 2:
                K.measure_plant_lanes(pk, W, L, ideal)  # also sets the FK inputs
                K.fk_plant_lanes(pk, W, L, K.FK_MAX_JUMP, no)
            else:
                K.measure_plant_lanes(pk, W, L, ideal)
                K.rk4_plant_lanes(pk, W, L, 1e-3, True, ideal)

    costs = {}
    for which, (name, robots) in enumerate(
        [
            ("NOC dynamics, one robot (accel_fast)", 1),
            (f"NOC dynamics in lanes ({L} robots, accel_lanes)", L),
            ("measurement + FK Newton in lanes (converged guess)", L),
            ("measurement + RK4 step in lanes (as in the env)", L),
        ]
    ):
        args = (pk, W, th, thd, poses, idx)
        run(which, 10, *args)  # compile
        best = math.inf
        for _ in range(3):
            start = time.perf_counter()
            run(which, n_calls, *args)
            best = min(best, time.perf_counter() - start)
        costs[name] = best / (n_calls * robots) * 1e9
    return costs


def render_rate(n_frames: int) -> float:
    """Frames/s of ``RRR3Track-v0``'s ``render()`` (rgb_array, 480 x 480, matplotlib Agg)."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401

    env = gym.make("RRR3Track-v0", controller="afcail", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(3))
    env.render()  # first frame builds the figure
    start = time.perf_counter()
    for _ in range(n_frames):
        env.step(np.zeros(3))
        env.render()
    rate = n_frames / (time.perf_counter() - start)
    env.close()
    return rate


def ppo_rate(env: str, total_timesteps: int) -> float:
    """Env-steps/s of ``PPO("MlpPolicy", venv, **PPO_SETTINGS).learn(total_timesteps)``
    with PPO_ENVS envs behind SB3's ``VecMonitor`` (as in training), wall time including
    the gradient updates."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    torch.set_num_threads(1)
    if env == "RRR3Track":
        from agents.sb3_vec_env import make_sb3_vec_env

        venv = make_sb3_vec_env(PPO_ENVS, controller="afcail", info_keys=())  # as train.py
    else:
        venv = VecMonitor(DummyVecEnv([lambda: gym.make("Pendulum-v1")] * PPO_ENVS))
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **PPO_SETTINGS)
    model.learn(PPO_SETTINGS["n_steps"] * PPO_ENVS)  # warm up (compile, allocate)
    start = time.perf_counter()
    model.learn(total_timesteps, reset_num_timesteps=False)
    rate = total_timesteps / (time.perf_counter() - start)
    venv.close()
    return rate


_MEMORY_PROBE = """
import json, sys, tracemalloc
import numpy as np, gymnasium as gym, rrr3_gym
n = int(sys.argv[1])
traced = 0
if n:
    # Compile and load the kernels first, so the traced peak is the batch's own memory.
    warm = gym.make_vec("RRR3Track-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        controller="afcail")
    warm.reset(seed=0)
    warm.step(np.zeros((2, 3)))
    warm.close()
    tracemalloc.start()
    env = gym.make_vec("RRR3Track-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       controller="afcail")
    env.reset(seed=0)
    for _ in range(200):
        env.step(np.zeros((n, 3)))
    traced = tracemalloc.get_traced_memory()[1]
# VmHWM, not ru_maxrss: a forked child's ru_maxrss starts at its parent's footprint.
hwm = [int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:")][0]
print(json.dumps([hwm, traced]))
"""


def peak_memory_mib(num_envs: int) -> tuple[float, float, float]:
    """(peak RSS of a fresh process stepping the vector env, the same process without
    the env, peak of the Python/numpy allocations of creating and stepping it) [MiB]."""

    def run(n):
        out = subprocess.run(
            [sys.executable, "-c", _MEMORY_PROBE, str(n)],
            capture_output=True,
            text=True,
            check=True,
        )
        rss_kib, traced = json.loads(out.stdout.strip().splitlines()[-1])
        return rss_kib / 1024.0, traced / 2**20

    (with_env, traced), (without, _) = run(num_envs), run(0)
    return with_env, without, traced


def _parser() -> argparse.ArgumentParser:
    """The command line (the module docstring is its --help description)."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run, numbers rough)")
    ap.add_argument(
        "--repeats", type=int, default=3, help="repeats per row (the median is printed)"
    )
    ap.add_argument("--skip-ppo", action="store_true", help="leave out the PPO end-to-end rows")
    ap.add_argument(
        "--cold-compile", nargs="*", metavar="ID", default=None,
        help="only the cold-compile rows: the first step of each ID alone (default: every "
        "registered id) on an empty numba cache, then of every registered id in one process",
    )  # fmt: skip
    ap.add_argument(
        "--jax",
        action="store_true",
        help="only the JAX backend's rows beside the numba vector env (scripts/benchmark_jax.py)",
    )
    ap.add_argument(
        "--device",
        choices=("cpu", "gpu"),
        default="cpu",
        help="with --jax: the JAX device (gpu: jax.devices('gpu'), an error if none)",
    )
    ap.add_argument(
        "--race",
        action="store_true",
        help="with --jax: also the PPO race, SB3 PPO and brax PPO to the best classical "
        "law's return on the ideal AFCAIL task (about 5 min on 2 idle cores)",
    )
    ap.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=None,
        metavar="N",
        help="with --jax: the batch sizes (default 1 1024 16384)",
    )
    return ap


class _Rows:
    """The rows of one run: medians of ``reps`` repeats of ``scale`` x the timed steps."""

    def __init__(self, reps: int, scale: float) -> None:
        self.reps, self.scale = reps, scale

    def steps_of(self, num_envs: int) -> int:
        """Timed steps of a vector env row of ``num_envs`` robots."""
        return max(VECTOR_MIN_STEPS, int(20000 * self.scale) // num_envs)

    def row(self, name: str, fn, unit: str = "steps/s", note: str = "") -> float:
        """Print and return the median of ``fn()`` over the repeats."""
        rate = statistics.median(fn() for _ in range(self.reps))
        print(f"{name:<52s} {rate:>12,.0f} {unit:<16s} {note}", flush=True)
        return rate


def _derived(value: float, text: str) -> None:
    """A line under a row: a number computed from it (a cost, a ratio) and its target."""
    print(f"{'':<52s} {value:>12.2f} {text}")


def _yardstick_rows(rows: _Rows) -> float:
    """Pendulum-v1, Reacher-v5 (its steps/s returned) and MuJoCo's ``mj_step`` of the 3-RRR."""
    scale = rows.scale
    rows.row("Pendulum-v1 env.step", lambda: gym_env_rate("Pendulum-v1", int(20000 * scale)))
    reacher = rows.row(
        "Reacher-v5 env.step (MuJoCo)", lambda: gym_env_rate("Reacher-v5", int(10000 * scale))
    )
    from rrr3_gym.validation.agreement import mujoco_step_rate

    rows.row(
        "MuJoCo mj_step, the same 3-RRR (RK4, 1 ms)",
        lambda: mujoco_step_rate(n_steps=int(20000 * scale)),
    )
    return reacher


def _physics_rows(rows: _Rows) -> None:
    """``Simulator.step`` of one robot and of batches, then the kernels (best of 3, once)."""
    scale = rows.scale
    single = rows.row(
        "Simulator.step, one robot (one RK4 step)", lambda: simulator_rate(None, int(20000 * scale))
    )
    _derived(1e6 / single, "us/step          target <= 10")
    for n in (16, 256, 1024):
        for parallel in (False, True):
            steps = max(20, int(20000 * scale) // n)
            label = "threads" if parallel else "serial"
            r = rows.row(
                f"Simulator batch N={n} ({label})",
                lambda n=n, p=parallel, s=steps: simulator_rate(n, s, p),
                "robot-steps/s",
            )
            if n == 1024:
                _derived(1e6 / r, "us/robot-step    target <= 1")
    for name, ns in kernel_costs(int(200000 * scale)).items():
        print(f"{name:<52s} {ns:>12.0f} ns/robot (best of 3)", flush=True)


def _env_rows(rows: _Rows, reacher: float) -> None:
    """RRR3Track-v0 by ``gym.make`` and the native vector env (``reacher`` [steps/s]: the
    yardstick); at N = 1024 also with realism="realistic" (signal chain, friction, drawn
    plants) timed interleaved with the ideal env (A/B in turns)."""
    scale = rows.scale
    env_single = rows.row(
        "RRR3Track-v0 gym.make, residual on AFCAIL",
        lambda: gym_env_rate("RRR3Track-v0", int(5000 * scale), controller="afcail"),
        note="",
    )
    _derived(env_single / reacher, "x Reacher-v5     target >= 1")
    rows.row(
        "RRR3Track-v0 gym.make, a numpy PID object as base",
        lambda: gym_env_rate("RRR3Track-v0", int(1000 * scale) or 100, controller=NumpyPID()),
        note="(Python speed: one call per physics step)",
    )
    for n in (1, 16, 256, 1024):
        steps = rows.steps_of(n)
        r = rows.row(
            f"RRR3Track-v0 native vector env N={n}",
            lambda n=n, s=steps: vector_env_rate(n, s, controller="afcail"),
            "env-steps/s",
        )
        if n == 1024:
            _derived(r / reacher, "x Reacher-v5     target >= 10")
    steps = rows.steps_of(1024)
    pairs = [
        (vector_env_rate(1024, steps, controller="afcail"),
         vector_env_rate(1024, steps, controller="afcail", realism="realistic", randomize=True))
        for _ in range(rows.reps)
    ]  # fmt: skip
    ideal = statistics.median(a for a, _ in pairs)
    real = statistics.median(b for _, b in pairs)
    print(f"{'  the same, realism=realistic, randomize=True':<52s} {real:>12,.0f} env-steps/s "
          f"(ideal in the same turns: {ideal:,.0f})")  # fmt: skip
    _derived(real / ideal, "x the ideal env      target >= 0.8")


def _law_rows(rows: _Rows) -> None:
    """N = 256 on one core with AFCAIL and each other registered law as the base (computed
    torque evaluates rrr3_gym._model.mass_bias at each physics step); CTC, ADRC at 1024."""
    steps = rows.steps_of(256)
    r = rows.row(
        "native vector env N=256, one core (parallel=False)",
        lambda: vector_env_rate(256, steps, controller="afcail", parallel=False),
        "env-steps/s",
    )
    _derived(1e6 / r, "us per robot and env step")
    from controllers import registry as law_registry

    for law in (n for n in law_registry.names() if n != "afcail"):
        r = rows.row(
            f"  the same, base {law}",
            lambda law=law: vector_env_rate(256, steps, controller=law, parallel=False),
            "env-steps/s",
        )
        _derived(1e6 / r, "us per robot and env step")
    for law in ("ctc", "adrc"):
        rows.row(
            f"RRR3Track-v0 native vector env N=1024, base {law}",
            lambda law=law: vector_env_rate(1024, rows.steps_of(1024), controller=law),
            "env-steps/s",
        )


def _ppo_rows(rows: _Rows, quick: bool) -> None:
    """PPO end to end on Pendulum-v1 and RRR3Track-v0 [env-steps/s] and their ratio."""
    total = int(PPO_SETTINGS["n_steps"] * PPO_ENVS * (2 if quick else 8))
    # Interleaved (Pendulum, RRR3Track) pairs: each ratio compares two runs made back to
    # back, so a slow spell of the shared machine does not land on one side only.
    pairs = [(ppo_rate("Pendulum", total), ppo_rate("RRR3Track", total)) for _ in range(rows.reps)]
    for k, name in enumerate(
        ["PPO end to end, Pendulum-v1 (DummyVecEnv x8)",
         "PPO end to end, RRR3Track-v0 afcail (native x8)"]
    ):  # fmt: skip
        rate = statistics.median(p[k] for p in pairs)
        print(f"{name:<52s} {rate:>12,.0f} {'env-steps/s':<16s}", flush=True)
    ratio = statistics.median(b / a for a, b in pairs)
    _derived(ratio, "x Pendulum PPO    target >= 0.9 (median of pairs)")


def _memory_rows() -> None:
    """[MiB] peak resident memory and traced allocations of the N = 1024 vector env."""
    with_env, without, traced = peak_memory_mib(1024)
    print(
        f"{'peak RSS, process stepping the N=1024 vector env':<52s} {with_env:>12.0f} MiB "
        f"(the same imports alone: {without:.0f} MiB)"
    )
    print(f"{'peak traced allocations of the N=1024 vector env':<52s} {traced:>12.1f} MiB")


def main(argv=None) -> None:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.cold_compile is not None:
        print_cold_compile(args.cold_compile)
        return
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    if not args.jax and (args.device != "cpu" or args.sizes is not None or args.race):
        ap.error("--device, --sizes and --race go with --jax")
    if args.jax:
        import os

        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # run from anywhere
        from benchmark_jax import run_jax_rows

        run_jax_rows(args, ap)
        return
    rows = _Rows(1 if args.quick else args.repeats, 0.1 if args.quick else 1.0)
    print(f"{'':<52s} {'rate':>12s}")
    reacher = _yardstick_rows(rows)
    _physics_rows(rows)
    _env_rows(rows, reacher)
    _law_rows(rows)
    first, second, rest = cold_start()
    print(f"{'cold cache, N=1024 AFCAIL vector env: first step':<52s} {first:>12.2f} s")
    print(f"{'  second step / mean of the next 100':<52s} {second:>12.3f} s  {rest * 1e3:.1f} ms")
    rows.row(
        "RRR3Track-v0 render() rgb_array 480x480 (+ step)",
        lambda: render_rate(int(100 * rows.scale) or 10),
        "frames/s",
    )
    if not args.skip_ppo:
        _ppo_rows(rows, args.quick)
    _memory_rows()


def print_cold_compile(env_ids) -> None:
    import rrr3_gym

    every = list(rrr3_gym.TASKS.values()) + list(rrr3_gym.REALISTIC_TASKS.values())
    res = cold_compile(env_ids or every, every)
    # wall-clock and the process's CPU time (the load-robust number on a shared machine)
    for env_id, (seconds, cpu) in res["alone"].items():
        print(f"{'cold cache, first step of ' + env_id + ' alone':<52s} {seconds:>12.1f} s"
              f"  (CPU {cpu:.1f} s)  target <= 15", flush=True)  # fmt: skip
    together = res["together"]
    print(f"{f'cold cache, all {len(every)} ids in one process (total)':<52s} "
          f"{together['total']:>12.1f} s  (CPU {together['total_cpu']:.1f} s)  target <= 60")  # fmt: skip
    for env_id, seconds in together["first"].items():
        print(
            f"{'  first step of ' + env_id:<52s} {seconds:>12.1f} s"
            f"  (CPU {together['first_cpu'][env_id]:.1f} s)"
        )
    late = together["compiled_after_first_steps"]
    print(f"{'  compiled after the first steps':<52s} {len(late):>12d} {late}")


if __name__ == "__main__":
    main()
