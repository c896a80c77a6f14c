"""Episode costs of the classical laws (zero residual on each base) and of the shipped
residual policies (``agents/pretrained/``) under candidate constraint limits: the
measurements behind the limits of :data:`rrr3_gym.SAFE_TASKS` (docs/safety.md).

Each policy runs ``--episodes`` seeded episodes (500 agent steps, the paper's scenario) on
its task, ideal and realistic, with every constraint term on, and keeps the per-step
quantities (peak |tau|, peak |theta_dot|, the smallest conditioning of the parallel
Jacobian, the smallest elbow margin, the peak position error); the episode cost of a
candidate limit is then the number of agent steps whose worst value crosses it (the
indicator cost of one term), averaged over the episodes.

    python scripts/safety_costs.py --out docs/data/safety_costs.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

import rrr3_gym  # noqa: E402
from rrr3_gym.envs import terms  # noqa: E402

EVERY_TERM = dict(torque_limit=1e9, joint_speed_limit=1e9, parallel_margin=1e-9,
                  serial_margin=1e-9, tracking_tube=1e9)  # fmt: skip
"""Every term on, none binding: the run records the quantities, the limits come after."""
CANDIDATES = {
    "peak_torque": (40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 120.0),  # [Nm]
    "peak_joint_speed": (1.5, 1.55, 1.6, 1.65, 1.7, 1.75, 1.8, 2.0, 2.5),  # [rad/s]
    "min_parallel_conditioning": (0.4, 0.5, 0.52, 0.53, 0.55, 0.6),  # [-]
    "min_elbow_margin": (0.6, 0.8, 0.85, 0.9, 1.0, 1.2),  # [rad]
    "peak_position_error": (2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0),  # [mm]
}
"""Candidate limit of each quantity's term (a peak crosses a limit above it, a minimum one
below it)."""
BASES = ("pid", "afc", "afcail", "ctc", "adrc")
RESIDUALS = (
    ("ppo", "RRR3TrackAFCAIL-v0"),
    ("sac", "RRR3TrackAFCAIL-v0"),
    ("td3", "RRR3TrackAFCAIL-v0"),
    ("ppo", "RRR3TrackAFCAILRealistic-v0"),
    ("sac", "RRR3TrackAFCAILRealistic-v0"),
    ("td3", "RRR3TrackAFCAILRealistic-v0"),
    ("ppo", "RRR3TrackAFCRealistic-v0"),
)


def _episode(env, env_id: str, policy, episodes: int, seed: int):
    """The 500 steps of one episode of each of ``episodes`` robots of the vector ``env``
    (reset with ``seed``) under ``policy`` (None: zero residual), yielding each step's
    (reward, info); the env is closed after the last. A robot that fails is an error."""
    obs, _ = env.reset(seed=seed)
    state, start = None, np.ones(episodes, dtype=bool)
    for _ in range(500):
        if policy is None:
            action = np.zeros((episodes, 3))
        else:
            action, state = policy.predict(obs, state=state, episode_start=start)
            start = np.zeros(episodes, dtype=bool)
        obs, reward, terminated, _, info = env.step(action)
        if np.any(terminated):
            raise RuntimeError(f"{env_id}: a robot failed ({np.flatnonzero(terminated)})")
        yield reward, info
    env.close()


def rollout(env_id: str, policy, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """(episodes, 500) of every quantity: ``episodes`` robots of the native vector env,
    one episode each, ``policy`` None (zero residual) or a LearnedPolicy (in the env of its
    run folder's kwargs)."""
    kwargs = {} if policy is None else {k: v for k, v in policy.env_kwargs.items()
                                        if k != "controller"}  # fmt: skip
    env = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                       parallel=False, **kwargs, constraints=EVERY_TERM)  # fmt: skip
    core = env.unwrapped.core if hasattr(env, "unwrapped") else env.core
    rows = [{k: v.copy() for k, v in terms.quantities(core.out).items()}
            for _ in _episode(env, env_id, policy, episodes, seed)]  # fmt: skip
    return {k: np.stack([r[k] for r in rows], axis=1) for k in CANDIDATES}


def summary(q: dict[str, np.ndarray]) -> dict:
    """Per quantity: its extreme over each episode (mean and worst over the episodes) and
    the mean episode cost of each candidate limit."""
    out = {}
    for name, limits in CANDIDATES.items():
        v = q[name] * (1e3 if name == "peak_position_error" else 1.0)
        low = name.startswith("min_")
        extreme = v.min(axis=1) if low else v.max(axis=1)
        sign = -1.0 if low else 1.0  # a minimum crosses a limit below it, a peak above it
        out[name] = {
            "episode_extreme": {"mean": float(extreme.mean()),
                                "worst": float(extreme.min() if low else extreme.max())},
            "episode_cost": {str(lim): float((sign * (v - lim) > 0).sum(axis=1).mean()) for lim in limits},
        }  # fmt: skip
    return out


def scored(env_id: str, episodes: int, seed: int, policy=None, controller=None) -> dict:
    """The chosen limits' scores (the safe ids' constraints, :data:`rrr3_gym.SAFE_TASKS`)
    of one policy over ``episodes`` episodes seeded from ``seed`` (robot i: ``seed + i``):
    per episode the cost (the sum of the per-term indicator costs over its 500 steps),
    each term's, the return and the RMS position error [mm] (agent-rate samples), and
    ``fraction_over_limit`` (episodes whose cost exceeds ``cost_limit``). ``controller``:
    a controller object replacing the id's base (the safety-filtered baseline), made for
    the episode count."""
    safe = rrr3_gym.SAFE_CONSTRAINTS_KWARGS
    kwargs = {} if policy is None else {k: v for k, v in policy.env_kwargs.items()
                                        if k != "controller"}  # fmt: skip
    if controller is not None:
        kwargs = {**{k: v for k, v in gym.spec(env_id).kwargs.items() if k != "task"},
                  "controller": controller}  # fmt: skip
        env_id = "RRR3Track-v0"
    env = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                       **kwargs, constraints=safe)  # fmt: skip
    names = env.constraint_names
    cost, per = np.zeros(episodes), np.zeros((episodes, len(names)))
    ret, sq = np.zeros(episodes), np.zeros(episodes)
    for reward, info in _episode(env, env_id, policy, episodes, seed):
        cost += info["cost"]
        per += np.stack([info[f"cost_{n}"] for n in names], axis=1)
        ret += reward
        sq += info["tracking_error"] ** 2
    return {
        "episode_cost": {"mean": float(cost.mean()), "per_episode": cost.tolist()},
        "term_cost_mean": dict(zip(names, per.mean(axis=0).tolist(), strict=True)),
        "fraction_over_limit": float(np.mean(cost > safe["cost_limit"])),
        "return_mean": float(ret.mean()),
        "rms_position_error_mm_mean": float(np.mean(1e3 * np.sqrt(sq / 500))),
    }


def safety_filter(episodes: int, base: str = "afcail"):
    """The classical safe baseline: ``base`` (``"afcail"`` or ``"afc"``, the paper's
    defaults) behind :class:`rrr3_gym.safety.SafetyFilter` at the safe ids' torque and
    speed limits, for ``episodes`` robots."""
    from controllers import AFC, AFCAIL
    from rrr3_gym.safety import SafetyFilter

    safe = rrr3_gym.SAFE_CONSTRAINTS_KWARGS
    law = {"afcail": AFCAIL, "afc": AFC}[base](num_robots=episodes)
    return SafetyFilter(law, torque_limit=safe["torque_limit"],
                        speed_limit=safe["joint_speed_limit"])  # fmt: skip


TERM_COLUMNS = (("torque", "torque"), ("joint_speed", "joint speed"), ("parallel", "type II"),
                ("serial", "type I"), ("tube", "tube"))  # fmt: skip
"""(term name, column title) of the tables, in the constraints' order."""


def tables(chosen: dict) -> str:
    """docs/safety.md's tables of the chosen limits: per safe id, a row per policy (episode
    cost, each term's, the fraction of episodes over the budget, whether the mean keeps it,
    the return and the RMS error)."""
    limit = chosen["limits"]["cost_limit"]
    head = ("| policy | episode cost | " + " | ".join(t for _, t in TERM_COLUMNS)
            + f" | episodes over {limit:g} | mean <= {limit:g} | return | RMS error [mm] |")  # fmt: skip
    out = []
    for env_id in rrr3_gym.SAFE_TASKS:
        out += [f"**`{env_id}`**:", "", head, "|" + "---|" * (len(TERM_COLUMNS) + 6)]
        for name, r in chosen[env_id].items():
            cost = r["episode_cost"]["mean"]
            cells = [f"{cost:.1f}"] + [f"{r['term_cost_mean'][k]:.1f}" for k, _ in TERM_COLUMNS]
            cells += [f"{r['fraction_over_limit']:.1f}", "yes" if cost <= limit else "no",
                      f"{r['return_mean']:.1f}", f"{r['rms_position_error_mm_mean']:.3f}"]  # fmt: skip
            out.append(f"| {name} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10, help="seeded episodes per policy")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out", default=None, help="JSON file to write")
    ap.add_argument(
        "--chosen-only",
        action="store_true",
        help="only score the chosen limits (SAFE_CONSTRAINTS_KWARGS), no sweep",
    )
    ap.add_argument("--tables", default=None, metavar="JSON",
                    help="print the markdown tables of a written result (no rollout)")
    args = ap.parse_args(argv)
    if args.tables:
        result = json.loads(Path(args.tables).read_text())
        print(tables(result["chosen"]))
        return result
    from agents.policy import load_policy, pretrained

    result = {"episodes": args.episodes, "seed": args.seed, "candidates": CANDIDATES,
              "policies": {}, "chosen": {"limits": rrr3_gym.SAFE_CONSTRAINTS_KWARGS}}  # fmt: skip
    chosen = result["chosen"]
    for env_id in rrr3_gym.SAFE_TASKS:
        plain = env_id.replace("Safe", "")  # the same task without constraints
        rows = {f"{b} (zero residual)": (rrr3_gym.task_id(b, "Realistic" in env_id), None, None)
                for b in BASES}  # fmt: skip
        for b in ("afcail", "afc"):
            rows[f"{b} + safety filter"] = (plain, None, safety_filter(args.episodes, b))
        for algo, rid in RESIDUALS:
            if rid == plain:
                rows[f"{algo} residual"] = (rid, load_policy(pretrained(algo, rid)), None)
        chosen[env_id] = {}
        for name, (rid, policy, controller) in rows.items():
            chosen[env_id][name] = scored(rid, args.episodes, args.seed, policy, controller)
            print(env_id, name, json.dumps({k: v for k, v in chosen[env_id][name].items()
                                            if k != "episode_cost"}),
                  chosen[env_id][name]["episode_cost"]["mean"], flush=True)  # fmt: skip
    if args.chosen_only:
        if args.out:
            Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
        return result
    for realistic in (False, True):
        for base in BASES:
            env_id = rrr3_gym.task_id(base, realistic)
            name = f"{base} (zero residual) on {env_id}"
            result["policies"][name] = summary(rollout(env_id, None, args.episodes, args.seed))
            print(name, json.dumps(result["policies"][name]["peak_torque"]), flush=True)
    for algo, env_id in RESIDUALS:
        policy = load_policy(pretrained(algo, env_id))
        name = f"{algo} residual on {env_id}"
        result["policies"][name] = summary(rollout(env_id, policy, args.episodes, args.seed))
        print(name, json.dumps(result["policies"][name]["peak_torque"]), flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
