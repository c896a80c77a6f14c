"""The first-use cost of the JAX backend: the jit time of one env step per registered ideal id,
cold (a fresh process, an empty persistent compilation cache) and warm (a second fresh
process reading that cache), each in its own subprocess so that nothing compiled before is
in memory.

    JAX_PLATFORMS=cpu python scripts/jax_compile_time.py              # every ideal id
    python scripts/jax_compile_time.py --ids RRR3TrackAFCAIL-v0 --json out.json

Wall times depend on the machine's load (the script prints the load average); the step
jit's CPU time of the process (all its threads) is printed beside it.

Per id and run: ``make`` (the numba env that validates the arguments and builds the tables:
numba's own compile is cached on disk per machine and not counted), then the first call of
``jax.jit(env.step)`` split into trace + lower (Python: tracing the frame, a StableHLO
module) and compile (XLA, or a persistent-cache read), and the first call of
``jax.jit(env.reset)``. JAX's persistent cache is on with
``jax_persistent_cache_min_compile_time_secs = 0`` and ``..._min_entry_size_bytes = 0`` (so
every executable is written). The targets: step cold <= 15 s, warm <= 1 s (2-core CPU).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

COLD_TARGET_S = 15.0
WARM_TARGET_S = 1.0


def _child(env_id: str, cache_dir: str) -> dict:
    """Runs in the subprocess: the timings of one id (a dict, printed as JSON)."""
    import jax

    jax.config.update("jax_compilation_cache_dir", cache_dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    import jax.numpy as jnp

    import rrr3_gym.jax as rj

    t = time.perf_counter()
    env = rj.make(env_id)
    make_s = time.perf_counter() - t

    t = time.perf_counter()
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    jax.block_until_ready(state)
    reset_s = time.perf_counter() - t

    action = jnp.zeros(env.action_size)
    t, c = time.perf_counter(), time.process_time()
    lowered = jax.jit(env.step).lower(state, action)
    lower_s, lower_cpu = time.perf_counter() - t, time.process_time() - c
    t, c = time.perf_counter(), time.process_time()
    compiled = lowered.compile()
    compile_s, compile_cpu = time.perf_counter() - t, time.process_time() - c
    jax.block_until_ready(compiled(state, action))  # it runs
    t = time.perf_counter()
    for _ in range(10):
        state = compiled(state, action)
    jax.block_until_ready(state)
    run_ms = (time.perf_counter() - t) / 10 * 1e3
    return {
        "env_id": env_id,
        "make_s": make_s,
        "reset_jit_s": reset_s,
        "step_trace_lower_s": lower_s,
        "step_compile_s": compile_s,
        "step_jit_s": lower_s + compile_s,
        "step_jit_cpu_s": lower_cpu + compile_cpu,
        "step_ms": run_ms,
        "backend": jax.default_backend(),
    }


def _run(env_id: str, cache_dir: str) -> dict:
    env = dict(os.environ)
    env.setdefault("JAX_PLATFORMS", "cpu")
    out = subprocess.run(
        [sys.executable, __file__, "--child", env_id, "--cache-dir", cache_dir],
        capture_output=True, text=True, env=env, check=False,
    )  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"{env_id}: the timing subprocess failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ids", nargs="+", help="gym ids (default: every registered ideal id)")
    parser.add_argument("--json", help="write the rows to this file")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--cache-dir", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.cache_dir)))
        return 0
    import rrr3_gym

    ids = args.ids or list(rrr3_gym.TASKS.values())
    rows = []
    print(f"{'id':28s} {'run':5s} {'trace+lower':>11s} {'compile':>8s} {'step jit':>9s} "
          f"{'(CPU)':>8s} {'reset jit':>9s} {'step':>8s}")  # fmt: skip
    for env_id in ids:
        with tempfile.TemporaryDirectory(prefix="jax-cache-") as cache:
            for run in ("cold", "warm"):
                r = _run(env_id, cache)
                r["run"] = run
                if run == "cold":
                    r["cache_files"] = len(os.listdir(cache))
                rows.append(r)
                print(f"{env_id:28s} {run:5s} {r['step_trace_lower_s']:10.2f}s "
                      f"{r['step_compile_s']:7.2f}s {r['step_jit_s']:8.2f}s {r['step_jit_cpu_s']:7.2f}s "
                      f"{r['reset_jit_s']:8.2f}s {r['step_ms']:6.2f}ms", flush=True)  # fmt: skip
    cold = max(r["step_jit_s"] for r in rows if r["run"] == "cold")
    warm = max(r["step_jit_s"] for r in rows if r["run"] == "warm")
    print(f"worst step jit: cold {cold:.2f} s (target {COLD_TARGET_S:g} s: "
          f"{'met' if cold <= COLD_TARGET_S else 'MISSED'}), warm {warm:.2f} s (target "
          f"{WARM_TARGET_S:g} s: {'met' if warm <= WARM_TARGET_S else 'MISSED'}); "
          f"backend {rows[0]['backend']}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
