"""The JAX backend's rows of ``scripts/benchmark.py --jax``, in one run beside the numba
vector env and Reacher-v5 (the yardstick):

- env-steps/s of ``jax.jit(jax.vmap(env.step))`` (chunks of ``JAX_CHUNK`` steps in one
  ``lax.scan``, so that Python's dispatch is paid once per chunk) and of the numba native
  vector env, at each ``--sizes`` N, for the ideal id ``RRR3TrackAFCAIL-v0`` and the
  realistic id ``RRR3TrackAFCAILRealistic-v0`` (zero residual);
- the cold jit time of one env step (a fresh process on an empty persistent compilation
  cache) and the same with the cache warm (a second fresh process reading it):
  ``scripts/jax_compile_time.py``'s measure, each in its own subprocess;
- the gradient's cost: ``jax.grad`` of an episode's return w.r.t. a linear residual
  policy (:func:`rrr3_gym.jax.grad.episode_return`) against the forward episode alone, both
  jitted, compile excluded.

``--device gpu`` runs every JAX row on ``jax.devices("gpu")[0]`` (and the compile-time
subprocesses with ``JAX_PLATFORMS=cuda``); with no GPU visible it stops with a message.
Nothing here is CPU-specific: the device is chosen once and every array is put on it.
The machine's load (``os.getloadavg``) is printed at the start and the end.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

IDEAL_ID = "RRR3TrackAFCAIL-v0"
REALISTIC_ID = "RRR3TrackAFCAILRealistic-v0"
DEFAULT_SIZES = (1, 1024, 16384)
JAX_CHUNK = 10
"""Env steps per jitted call of the JAX rows (one ``lax.scan``)."""
JAX_MIN_SECONDS = 3.0
"""[s] timed wall time of a JAX row at least (and >= 3 chunks; ``--quick``: 1 s)."""
RACE_STEPS = 600_000
"""Env steps of each trainer in the PPO race row (``--race``)."""
RACE_EVAL_EVERY = 50_000
"""Env steps between the race's evaluations."""
GRAD_STEPS = 100
"""Agent steps of the episode of the gradient row (1 s of the paper's trajectory)."""

_PLATFORM = {"cpu": "cpu", "gpu": "cuda"}


def select_device(kind: str):
    """The JAX device of ``--device`` ``kind`` ("cpu" or "gpu"); SystemExit with a message
    naming the argument when JAX sees none of that kind."""
    import jax

    import rrr3_gym.jax  # noqa: F401  (before JAX's first backend: it sets XLA's CPU flag)

    try:
        devices = jax.devices(kind)
    except RuntimeError as exc:
        raise SystemExit(
            f"--device {kind}: JAX sees no {kind.upper()} device ({exc}); installed backends: "
            f"{[d.platform for d in jax.devices()]}. For a GPU install jax[cuda12] and do "
            f"not set JAX_PLATFORMS=cpu."
        ) from None
    return devices[0]


def load_line(label: str) -> str:
    """The machine's load average (1, 5, 15 min) and CPU count, for the rows' context."""
    one, five, fifteen = os.getloadavg()
    return f"{label}: load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def jax_env_rate(env_id: str, num_envs: int, device, min_seconds: float = JAX_MIN_SECONDS,
                 chunk: int = JAX_CHUNK) -> float:  # fmt: skip
    """Env-steps/s of ``num_envs`` JAX envs of ``env_id`` on ``device`` under a zero residual:
    ``jit(vmap(reset))`` with ``num_envs`` keys, then jitted chunks of ``chunk`` vmapped
    steps (the first chunk compiles, untimed), timed over at least 3 chunks and
    ``min_seconds``."""
    import jax
    import jax.numpy as jnp

    import rrr3_gym.jax as rj

    env = rj.make(env_id)
    with jax.default_device(device):
        keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
        state = jax.jit(jax.vmap(env.reset))(keys)
        zeros = jnp.zeros((num_envs, env.action_size))
        vstep = jax.vmap(env.step)

        @jax.jit
        def run(state):
            return jax.lax.scan(lambda s, _: (vstep(s, zeros), None), state, None,
                                length=chunk)[0]  # fmt: skip

        # compile (once: a stepped state has the reset state's types), untimed
        state = jax.block_until_ready(run(state))
        n_chunks, elapsed = 0, 0.0
        start = time.perf_counter()
        while n_chunks < 3 or elapsed < min_seconds:
            state = jax.block_until_ready(run(state))
            n_chunks += 1
            elapsed = time.perf_counter() - start
    return num_envs * chunk * n_chunks / elapsed


def compile_times(env_id: str, device_kind: str) -> dict:
    """{"cold": ..., "warm": ...}: ``scripts/jax_compile_time.py``'s rows of one id (the jit
    of one env step in a fresh process on an empty persistent cache, then in a second fresh
    process on that cache), run on ``device_kind``'s platform."""
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "jax_compile_time.py")
    command = [sys.executable, script, "--child", env_id, "--cache-dir"]
    env = {**os.environ, "JAX_PLATFORMS": _PLATFORM[device_kind]}
    out = {}
    with tempfile.TemporaryDirectory(prefix="jax-cache-") as cache:
        for run in ("cold", "warm"):
            res = subprocess.run(
                [*command, cache], capture_output=True, text=True, env=env, check=False,
            )  # fmt: skip
            if res.returncode != 0:
                raise RuntimeError(f"{env_id} {run}: the timing subprocess failed:\n"
                                   f"{res.stderr[-3000:]}")  # fmt: skip
            out[run] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def gradient_cost(device, steps: int = GRAD_STEPS, repeats: int = 3) -> dict:
    """[s] of one ``steps``-step episode of the ideal AFCAIL task under a linear residual
    policy: forward (``episode_return``) and ``jax.grad`` of its return w.r.t. the policy's
    parameters, both jitted (compile excluded, its time reported), best of ``repeats``."""
    import jax

    import rrr3_gym.jax as rj
    from rrr3_gym.jax import grad as G

    env = rj.make(IDEAL_ID)
    policy = G.linear_policy(env.observation_size)
    with jax.default_device(device):
        params = policy.init(jax.random.PRNGKey(0))

        def ret(p):
            return G.episode_return(env, policy.apply, p, steps=steps)[0]

        out = {"steps": steps}
        for name, fn in (("forward", jax.jit(ret)), ("grad", jax.jit(jax.grad(ret)))):
            t = time.perf_counter()
            jax.block_until_ready(fn(params))
            out[f"{name}_compile_s"] = time.perf_counter() - t
            best = float("inf")
            for _ in range(repeats):
                t = time.perf_counter()
                jax.block_until_ready(fn(params))
                best = min(best, time.perf_counter() - t)
            out[f"{name}_s"] = best
    out["ratio"] = out["grad_s"] / out["forward_s"]
    return out


def best_classical_return() -> tuple[str, float]:
    """(law, return) of the registered law with the highest return on the ideal AFCAIL
    task's deterministic episode (:func:`agents.evaluation.evaluate` of the zero residual,
    seed 0, the task run by each law of :func:`agents.evaluation.baselines`)."""
    from agents.evaluation import ZeroResidualPolicy, baselines, evaluate, task_config

    returns = {
        law: evaluate(ZeroResidualPolicy(), task_config(IDEAL_ID, controller=law),
                      n_episodes=1, seed=0).summary()["reward_mean"]
        for law in baselines()
    }  # fmt: skip
    law = max(returns, key=returns.get)
    return law, float(returns[law])


def _first_reaching(points, threshold: float):
    """(env steps, wall s) of the first (steps, return, wall) point with return >= threshold;
    None if none."""
    for steps, ret, wall in points:
        if ret >= threshold:
            return steps, wall
    return None


def ppo_race(budget: int = RACE_STEPS, every: int = RACE_EVAL_EVERY) -> dict:
    """SB3 PPO (``train.py``'s residual run on ``RRR3TrackAFCAIL-v0``: hyperparams/ppo.yml,
    the batched numba env, 8 robots, torch 1 thread) and brax PPO (``scripts/train_brax.py``
    on the JAX env), ``budget`` env steps each, seed 0, one after the other in this process,
    each evaluated deterministically every ``every`` steps; the wall time (from the
    trainer's call: setup, compile and evaluations included) and env steps at which each
    first reaches the best classical law's return. Both start from the zero residual, i.e.
    at the base AFCAIL's return; the threshold is therefore the best registered law's."""
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.training import main as sb3_main
    from agents.training_args import Args

    law, threshold = best_classical_return()

    class Clock(BaseCallback):
        """(env steps, wall s) after every step of the training."""

        def __init__(self, t0):
            super().__init__()
            self.t0, self.marks = t0, []

        def _on_step(self) -> bool:
            self.marks.append((self.num_timesteps, time.perf_counter() - self.t0))
            return True

    out = {"threshold_law": law, "threshold": threshold, "budget": budget}
    with tempfile.TemporaryDirectory(prefix="race-sb3-") as tmp:
        t0 = time.perf_counter()
        clock = Clock(t0)
        args = Args(algo="ppo", env_id=IDEAL_ID, total_timesteps=budget, seed=0, out=tmp,
                    overwrite=True, eval_freq=every, progress_bar=False, tensorboard=False,
                    plots=False, eval_episodes=1, held_out=())  # fmt: skip
        sb3_main(args, callbacks=[clock])
        wall = time.perf_counter() - t0
        ev = np.load(os.path.join(tmp, "eval", "evaluations.npz"))
        marks = clock.marks
        points = []
        for steps, results in zip(ev["timesteps"], ev["results"]):
            after = next((w for s, w in marks if s > steps), wall)  # the evaluation included
            points.append((int(steps), float(np.mean(results)), after))
    out["sb3"] = {"wall_s": wall, "points": points, "reached": _first_reaching(points, threshold)}
    tb = _train_brax_module()
    t0 = time.perf_counter()
    _, record = tb.train("ppo", IDEAL_ID, 0, budget, num_evals=budget // every + 1)
    wall = time.perf_counter() - t0
    points = [(s, m["eval/episode_reward"], m["wall_s"]) for s, m in record["progress"]]
    out["brax"] = {"wall_s": wall, "points": points, "reached": _first_reaching(points, threshold)}
    return out


def _train_brax_module():
    import importlib.util

    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "train_brax.py")
    spec = importlib.util.spec_from_file_location("train_brax", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _row(name: str, value: float, unit: str, note: str = "") -> None:
    print(f"{name:<58s} {value:>12,.2f} {unit:<14s} {note}", flush=True)


def run_jax_rows(args, parser) -> None:
    """``benchmark.py --jax``: the rows above for ``args.sizes`` on ``args.device``
    (median of ``args.repeats``; ``--quick``: one repeat)."""
    from benchmark import gym_env_rate, vector_env_rate

    sizes = tuple(args.sizes) if args.sizes else DEFAULT_SIZES
    if any(n < 1 for n in sizes):
        parser.error(f"--sizes must be positive ints, got {list(sizes)}")
    if args.device == "cpu" and os.environ.get("JAX_PLATFORMS", "cpu") not in ("cpu", ""):
        os.environ["JAX_PLATFORMS"] = "cpu"
    os.environ.setdefault("JAX_PLATFORMS", _PLATFORM[args.device])
    reps = 1 if args.quick else args.repeats
    device = select_device(args.device)
    import jax

    import rrr3_gym

    print(load_line("start"))
    print(f"JAX {jax.__version__}, device {device} ({device.platform}), numba beside it on "
          f"the host CPUs; median of {reps} repeat(s)", flush=True)  # fmt: skip
    reacher = statistics.median(gym_env_rate("Reacher-v5", 2000 if args.quick else 10000)
                                for _ in range(reps))  # fmt: skip
    _row("Reacher-v5 env.step (MuJoCo, gym.make): the yardstick", reacher, "steps/s")
    for env_id in (IDEAL_ID, REALISTIC_ID):
        base, options = rrr3_gym.task_of(env_id)
        for n in sizes:
            steps = max(100, 20000 // n)  # benchmark.py's vector rows (VECTOR_MIN_STEPS)
            numba = statistics.median(vector_env_rate(n, steps, controller=base, **options)
                                      for _ in range(reps))  # fmt: skip
            jx = statistics.median(
                jax_env_rate(env_id, n, device, 1.0 if args.quick else JAX_MIN_SECONDS)
                for _ in range(reps)
            )
            _row(f"{env_id} N={n}: numba native vector env", numba, "env-steps/s",
                 f"{numba / reacher:.2f}x Reacher-v5")  # fmt: skip
            _row(f"{env_id} N={n}: JAX jit(vmap(step)) on {device.platform}", jx,
                 "env-steps/s", f"{jx / numba:.2f}x numba")  # fmt: skip
    for env_id in (IDEAL_ID, REALISTIC_ID):
        times = compile_times(env_id, args.device)
        for run in ("cold", "warm"):
            r = times[run]
            target = 15.0 if run == "cold" else 1.0
            _row(f"{env_id}: jit of one step, persistent cache {run}", r["step_jit_s"], "s",
                 f"(CPU {r['step_jit_cpu_s']:.1f} s; trace+lower {r['step_trace_lower_s']:.2f} s, "
                 f"compile {r['step_compile_s']:.2f} s) target <= {target:g} s")  # fmt: skip
    g = gradient_cost(device)
    _row(f"{IDEAL_ID}: forward episode ({g['steps']} steps, linear policy)", g["forward_s"],
         "s", f"(jit {g['forward_compile_s']:.1f} s)")  # fmt: skip
    _row("  jax.grad of its return w.r.t. the policy", g["grad_s"], "s",
         f"(jit {g['grad_compile_s']:.1f} s)")  # fmt: skip
    _row("  gradient / forward", g["ratio"], "x")
    if args.race:
        r = ppo_race()
        print(f"PPO race on {IDEAL_ID}, {r['budget']:,} env steps each, seed 0: to the best "
              f"classical law's return ({r['threshold_law']}, {r['threshold']:.1f})")  # fmt: skip
        label = {"sb3": "SB3 PPO (numba env, 8 robots)", "brax": "brax PPO (JAX env, 64)"}
        for name in ("sb3", "brax"):
            side = r[name]
            reached = side["reached"]
            best = max(p[1] for p in side["points"])
            if reached is None:
                _row(f"  {label[name]}: not reached", side["wall_s"], "s",
                     f"(whole run; best evaluation return {best:.1f})")  # fmt: skip
            else:
                _row(f"  {label[name]}: reached at {reached[0]:,} steps", reached[1], "s",
                     f"(whole run {side['wall_s']:.0f} s; best return {best:.1f})")  # fmt: skip
        print("  evaluations (steps, return, wall s): " + json.dumps(
            {k: [[s, round(v, 2), round(w, 1)] for s, v, w in r[k]["points"]]
             for k in ("sb3", "brax")}))  # fmt: skip
    print(load_line("end"))
