"""The same PPO seeds trained one after another and as a sweep (agents.sweep, the embedded
Ray): wall-clock, CPU utilisation, and the k-machine estimate (README "Sweeps").

    python scripts/sweep_benchmark.py                          # 8 seeds x 200 k steps (long)
    python scripts/sweep_benchmark.py --seeds 4 --timesteps 20000 --out runs/sweep_bench

Both sides run train.main with the same train.Args (``algo="ppo"`` with
hyperparams/ppo.yml, the defaults otherwise, ``--timesteps``, one torch and one numba
thread per run, as a trial with ``cpus_per_trial: 1``): the sequential side in this
process, the sweep side as ``--seeds`` trials of a grid. CPU utilisation is
CPU time / (wall-clock x cores): of the runs themselves (this process for the sequential
side, the trials' worker processes for the sweep) and, for context, of the whole machine
(/proc/stat: other users' load included).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from agents.sweep import import_train, run_sweep, trial_args  # noqa: E402


def machine_busy() -> tuple[float, float]:
    """(busy, total) CPU seconds of the whole machine since boot (/proc/stat, all cores)."""
    fields = [float(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    tick = os.sysconf("SC_CLK_TCK")
    return (sum(fields) - idle) / tick, sum(fields) / tick


def process_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def measure(run) -> dict:
    """Wall-clock [s] of ``run()``, the machine's busy share and this process's CPU [s]."""
    busy0, total0 = machine_busy()
    cpu0, start = process_cpu(), time.perf_counter()
    result = run()
    wall = time.perf_counter() - start
    busy1, total1 = machine_busy()
    return {"wall_s": wall, "own_cpu_s": process_cpu() - cpu0,
            "machine_busy": (busy1 - busy0) / (total1 - total0), "result": result}  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=8, help="PPO seeds 0 .. N-1")
    parser.add_argument("--timesteps", type=int, default=200_000, help="env steps per run")
    parser.add_argument("--out", default="runs/sweep_benchmark", help="folder of both sides' runs")
    parser.add_argument("--skip-sequential", action="store_true",
                        help="only the sweep (e.g. on a cluster, with --address)")  # fmt: skip
    parser.add_argument("--address", default=None, help="a Ray cluster to run the sweep on")
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    if out.exists():
        raise SystemExit(f"--out {str(out)!r} exists: give a new folder")
    cores = os.cpu_count()
    fields = {"algo": "ppo", "total_timesteps": args.timesteps}
    report: dict = {"seeds": args.seeds, "timesteps": args.timesteps, "cores": cores}

    if not args.skip_sequential:
        train = import_train()

        def sequential():
            return [train.main(trial_args(train, {**fields, "seed": s}, out / "sequential" / f"seed{s}", cpus=1))
                    for s in range(args.seeds)]  # fmt: skip

        seq = measure(sequential)
        per_run = [c["meta"]["total_seconds"] for c in seq.pop("result")]
        report["sequential"] = {**seq, "utilisation": seq["own_cpu_s"] / (seq["wall_s"] * cores),
                                "per_run_wall_s": per_run}  # fmt: skip

    import yaml

    config = out / "sweep.yaml"
    config.parent.mkdir(parents=True, exist_ok=True)
    config.write_text(yaml.safe_dump({"name": "sweep", "storage_path": str(out), "cpus_per_trial": 1,
                                      "args": fields, "grid": {"seed": list(range(args.seeds))}}))  # fmt: skip
    swept = measure(lambda: run_sweep(config, address=args.address, verbose=0))
    rows = swept.pop("result")
    trial_cpu = sum(r["cpu_s"] or 0.0 for r in rows)
    per_trial = [r["wall_s"] for r in rows if r["wall_s"] is not None]
    slots = cores  # one CPU per trial
    report["sweep"] = {**swept, "trials_cpu_s": trial_cpu,
                       "utilisation": trial_cpu / (swept["wall_s"] * cores),
                       "per_trial_wall_s": per_trial,
                       "finished": sum(r["status"] == "finished" for r in rows)}  # fmt: skip
    # k machines of `slots` trial slots each: ceil(trials / (k slots)) rounds of one trial
    t_trial = sum(per_trial) / len(per_trial)
    report["k_machines_s"] = {k: math.ceil(args.seeds / (k * slots)) * t_trial for k in (1, 2, 4, 8)}  # fmt: skip

    print(f"{args.seeds} PPO seeds x {args.timesteps} steps on {cores} cores")
    if "sequential" in report:
        s = report["sequential"]
        print(f"  one after another: {s['wall_s']:7.1f} s wall, CPU utilisation {s['utilisation']:.0%} "
              f"(machine busy {s['machine_busy']:.0%}), per run {min(s['per_run_wall_s']):.1f}-{max(s['per_run_wall_s']):.1f} s")  # fmt: skip
    s = report["sweep"]
    print(f"  sweep (Ray Tune):  {s['wall_s']:7.1f} s wall, CPU utilisation {s['utilisation']:.0%} "
          f"(machine busy {s['machine_busy']:.0%}), per trial {min(per_trial):.1f}-{max(per_trial):.1f} s, "
          f"{s['finished']}/{args.seeds} finished")  # fmt: skip
    if "sequential" in report:
        print(f"  speed-up {report['sequential']['wall_s'] / s['wall_s']:.2f}x")
    print(
        f"  k machines x {slots} slots, {t_trial:.0f} s per trial: "
        + ", ".join(f"k={k}: {v:.0f} s" for k, v in report["k_machines_s"].items())
    )
    (out / "benchmark.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
