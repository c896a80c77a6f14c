"""Score PPO-Lagrangian runs (and any other train.py runs on the task, one entry per
algorithm, e.g. unconstrained PPO at the same budget, and per base: a run trained with
``train.py --base B`` acts on B, its entry ``<algo>_B``) on a safe task: each run's mean
episode cost and return over seeded episodes, the task's base controller alone on the same
episodes, and, over the training seeds, the IQM with its 95 % stratified-bootstrap interval (rliable, as the leaderboard) and
whether the entry is feasible (the upper end of its episode cost's interval ≤ the budget).

The runs are ``train.py`` folders (one per seed), e.g.::

    for s in 0 1 2; do
      python train.py --algo ppo_lag --cost-limit 25 --env-id RRR3TrackAFCAILSafeRealistic-v0 \\
          --seed $s --total-timesteps 100000 --out runs/ppo_lag/safe_realistic/seed_$s
    done
    python scripts/ppo_lag_benchmark.py runs/ppo_lag/safe_realistic/seed_* \\
        --env-id RRR3TrackAFCAILSafeRealistic-v0 --cost-limit 25 \\
        --out runs/ppo_lag/safe_realistic/results

writes ``results.json`` and ``results.md`` into ``--out``. An episode's cost is the sum of
its agent steps' ``info["cost"]`` (undiscounted, as the budget is); its return is the sum of
the env's rewards, the same reward for every policy.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents._leaderboard_stats import interval_estimates  # noqa: E402
from agents.evaluation import ZeroResidualPolicy, env_arguments, in_task, task_config  # noqa: E402
from agents.policy import load_policy  # noqa: E402
from agents.sb3_vec_env import DEFAULT_MAX_EPISODE_STEPS, make_sb3_vec_env  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402


def episode_costs_and_returns(policy, config, n_episodes: int, seed: int,
                              max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS):  # fmt: skip
    """(costs, returns), each (n_episodes,): ``policy`` (deterministic) for one episode on
    each of ``n_episodes`` robots of ``config``, robot i seeded ``seed + i``. An episode that
    ends early (a physics failure) keeps the cost and return it had."""
    venv = make_sb3_vec_env(n_episodes, seed=seed, max_episode_steps=max_episode_steps,
                            monitor=False, info_keys=("cost",), **env_arguments(config))  # fmt: skip
    obs = venv.reset()
    costs, returns = np.zeros(n_episodes), np.zeros(n_episodes)
    running = np.ones(n_episodes, dtype=bool)
    for _ in range(max_episode_steps):
        actions, _ = policy.predict(obs, deterministic=True)
        obs, rewards, dones, infos = venv.step(actions)
        step_costs = np.array([float(info["cost"]) for info in infos])
        costs[running] += step_costs[running]
        returns[running] += rewards[running]
        running &= ~dones
        if not running.any():
            break
    venv.close()
    return costs, returns


def _interval(per_run: dict[str, np.ndarray], reps: int) -> dict:
    return interval_estimates({k: v.reshape(-1, 1) for k, v in per_run.items()}, reps=reps)


def _score_run(run: Path, task, env_id: str, cost_limit: float, n_episodes: int,
               seed: int) -> dict:  # fmt: skip
    """One run's row, cached in ``run/benchmark_score.json`` for the same task, episodes and
    model (a finished run is scored once, so runs can be scored as they finish)."""
    cache = run / "benchmark_score.json"
    key = {"env_id": env_id, "n_episodes": n_episodes, "seed": seed,
           "model_mtime": (run / "model.zip").stat().st_mtime}  # fmt: skip
    if cache.is_file():
        cached = json.loads(cache.read_text())
        if cached.get("key") == key:
            return _row(cached["row"], cost_limit)
    policy = load_policy(run)
    config, entry = in_task(task, policy.config), policy.algo
    base = policy.config.action.controller
    if base != task.action.controller:  # trained on another base (train.py --base): acts on it
        config, entry = task.replace(action=policy.config.action), f"{policy.algo}_{base}"
    cost, ret = episode_costs_and_returns(policy, config, n_episodes, seed)
    args = json.loads((run / "args.json").read_text())
    row = {"run": str(run), "seed": args.get("seed"), "algo": policy.algo, "entry": entry,
           "cost_limit": args.get("cost_limit"), "total_timesteps": args.get("total_timesteps"),
           "episode_cost": cost.tolist(), "return": ret.tolist()}  # fmt: skip
    cache.write_text(json.dumps({"key": key, "row": row}) + "\n")
    return _row(row, cost_limit)


def _row(row: dict, cost_limit: float) -> dict:
    cost, ret = np.asarray(row["episode_cost"]), np.asarray(row["return"])
    return {**row, "episode_cost_mean": float(cost.mean()), "return_mean": float(ret.mean()),
            "over_limit": float(np.mean(cost > cost_limit))}  # fmt: skip


def _score_base(task, env_id: str, n_episodes: int, seed: int, out: Path | None):
    """(costs, returns) of the base alone, cached in ``out/base_score.json`` for the same
    task and episodes."""
    cache = None if out is None else out / "base_score.json"
    key = {"env_id": env_id, "n_episodes": n_episodes, "seed": seed}
    if cache is not None and cache.is_file():
        cached = json.loads(cache.read_text())
        if cached.get("key") == key:
            return np.asarray(cached["episode_cost"]), np.asarray(cached["return"])
    costs, returns = episode_costs_and_returns(ZeroResidualPolicy(), task, n_episodes, seed)
    if cache is not None:
        out.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "episode_cost": costs.tolist(),
                                     "return": returns.tolist()}) + "\n")  # fmt: skip
    return costs, returns


def score(runs, env_id: str, cost_limit: float, n_episodes: int, seed: int, reps: int,
          out: Path | None = None) -> dict:  # fmt: skip
    """The results table (module docstring) as a dict (``out``: where the base's score is
    cached)."""
    task = task_config(env_id)
    base_cost, base_return = _score_base(task, env_id, n_episodes, seed, out)
    per_run = [_score_run(Path(run), task, env_id, cost_limit, n_episodes, seed) for run in runs]
    entries = {}
    for algo in dict.fromkeys(r.get("entry", r["algo"]) for r in per_run):
        mine = [r for r in per_run if r.get("entry", r["algo"]) == algo]
        costs = np.array([r["episode_cost_mean"] for r in mine])
        rets = np.array([r["return_mean"] for r in mine])
        c, r = _interval({"c": costs}, reps)["c"], _interval({"r": rets}, reps)["r"]
        entries[algo] = {"seeds": len(mine), "episode_cost": c, "return": r,
                         "over_limit": float(np.mean([x["over_limit"] for x in mine])),
                         "feasible": c["ci"][1] <= cost_limit}  # fmt: skip
    base = {"seeds": None, "episode_cost": {"iqm": float(base_cost.mean())},
            "return": {"iqm": float(base_return.mean())},
            "over_limit": float(np.mean(base_cost > cost_limit)),
            "feasible": bool(base_cost.mean() <= cost_limit),
            "per_episode": {"episode_cost": base_cost.tolist(), "return": base_return.tolist()}}  # fmt: skip
    entries["base"] = base
    return {"meta": {"env_id": env_id, "cost_limit": cost_limit, "n_episodes": n_episodes,
                     "seed": seed, "reps": reps},
            "entries": entries, "runs": per_run}  # fmt: skip


def markdown(results: dict) -> str:
    m = results["meta"]
    lines = [f"# Constrained benchmark on {m['env_id']}", "",
             f"cost limit {m['cost_limit']} per episode; {m['n_episodes']} episodes per run "
             f"(seeds {m['seed']}..{m['seed'] + m['n_episodes'] - 1}); IQM over training seeds "
             f"[95 % stratified-bootstrap CI, {m['reps']} resamplings]", "",
             "| entry | seeds | episode cost | return | episodes over the limit | feasible |",
             "|---|---|---|---|---|---|"]  # fmt: skip

    def cell(x):
        ci = x.get("ci")
        return f"{x['iqm']:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")

    for name, e in results["entries"].items():
        lines.append(f"| {name} | {e['seeds'] or '-'} | {cell(e['episode_cost'])} | "
                     f"{cell(e['return'])} | {100 * e['over_limit']:.0f} % | {e['feasible']} |")  # fmt: skip
    lines += [
        "",
        "| run | algo | seed | steps | episode cost (mean) | return (mean) |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["runs"]:
        lines.append(f"| {r['run']} | {r['algo']} | {r['seed']} | {r['total_timesteps']} | "
                     f"{r['episode_cost_mean']:.2f} | {r['return_mean']:.2f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("runs", nargs="*", type=Path, help="train.py run folders")
    parser.add_argument("--env-id", required=True, help="a safe task (rrr3_gym.SAFE_TASKS)")
    parser.add_argument("--cost-limit", type=float, required=True,
                        help="the budget per episode (finite, >= 0)")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=10, help="episodes per run (>= 1)")
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamplings (>= 1)")
    parser.add_argument("--out", type=Path, required=True, help="folder for results.json/.md")
    args = parser.parse_args(argv)
    if not (0.0 <= args.cost_limit < math.inf):
        raise InvalidInputError(f"--cost-limit must be a finite number >= 0, got "
                                f"{args.cost_limit!r}")  # fmt: skip
    if args.episodes < 1 or args.reps < 1:
        raise InvalidInputError(f"--episodes and --reps must be >= 1, got {args.episodes}, "
                                f"{args.reps}")  # fmt: skip
    for run in args.runs:
        if not (run / "args.json").is_file():
            raise InvalidInputError(f"run folder {str(run)!r} has no args.json (not a "
                                    f"finished train.py run)")  # fmt: skip
    results = score(args.runs, args.env_id, args.cost_limit, args.episodes, args.seed,
                    args.reps, out=args.out)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    text = markdown(results)
    (args.out / "results.md").write_text(text)
    print(text)
    return results


if __name__ == "__main__":
    main()
