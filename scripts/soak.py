"""Soak test of ``RRR3Track-v0``: a million random-residual environment steps.

    python scripts/soak.py [--steps 1000000] [--num-envs 32] [--seed 0] [--quick]

Native vector envs (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, NEXT_STEP
autoreset, the registration's 500-step time limit) share the steps evenly, one per
trajectory (``"paper"``, ``"circle"``, ``"figure_eight"``) and mode: the torque action
(``controller=None``) and a residual on every registered base controller
(``controllers.registry.names()``: ``"pid"``, ``"afc"``, ``"afcail"``, ``"ctc"``,
``"adrc"``, ...) at the default ``residual_scale`` of 10 Nm and at 300 Nm (a residual far
beyond the base controller's authority, so that those modes fail too): 3 x (1 + 2 x laws)
vector envs (33 with five laws). Each robot draws its disturbance at every reset
from all the named scenarios (``rrr3_gym.disturbances.NAMES``: paper, none, random, the
held-out ones, ...) with equal weights, and the kind of its actions for the episode: 80 %
of the episodes uniform in [-1, 1]^3 at every step (full scale: +-action_scale = 100 Nm of
torque, or +-residual_scale on top of the base controller), 20 % one constant extreme
action, a random corner of [-1, 1]^3.

Checked at every step, for every robot: no exception; observation, reward and every
numeric info entry finite; ``terminated`` and ``truncated`` never both; a terminated robot
has ``info["termination_reason"]`` among the documented reasons, any other has ``""`` there
(the key is present only on a step where a robot terminated).
Printed: terminations by reason per scenario and per disturbance and action kind, the
wall time and the rate. Exit status 1 if any check failed. Not part of CI
(``tests/test_soak.py`` runs ``--quick``: one robot per vector env, ``QUICK_STEPS`` each).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter

import gymnasium as gym
import numpy as np

import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)
from controllers import registry
from rrr3_gym import disturbances as D
from rrr3_gym.simulator import STATUS_ERRORS

RESIDUAL_SCALES = (10.0, 300.0)
"""[Nm] per action unit on top of a base controller (10: the env's default)."""
TRAJECTORIES = ("paper", "circle", "figure_eight")
DISTURBANCES = D.NAMES
REASONS = ("singular", "unreachable", "assembly", "divergence")
"""The termination reasons documented in ``RRR3TrackEnv`` (Episode End)."""
EXTREME_FRACTION = 0.2
"""Share of the episodes driven by one constant corner action."""
MAX_REPORTED = 10
"""Violations printed in full (all are counted)."""
QUICK_STEPS = 600
"""``--quick``: steps of each vector env (one robot), past the 500-step time limit."""


def disturbance_label(d, named: dict) -> str:
    """The scenario name of a robot's concrete disturbance (``"random"``: a fresh draw)."""
    for name, spec in named.items():
        if d is spec:
            return name
    return "random"


def scenarios() -> list[tuple]:
    """(controller, residual_scale or None, trajectory) of every vector env: the torque
    action and a residual on every registered controller, at each residual scale."""
    modes = [(None, None)] + [(c, r) for c in registry.names() for r in RESIDUAL_SCALES]
    return [(c, r, t) for c, r in modes for t in TRAJECTORIES]


def soak_scenario(scenario, steps: int, num_envs: int, seed: int, report):
    """Run one vector env for ``steps`` robot-steps; returns Counters of episode ends."""
    controller, residual_scale, trajectory = scenario
    scale = {} if residual_scale is None else {"residual_scale": residual_scale}
    named = {name: D.make_disturbance(name) for name in DISTURBANCES}
    env = gym.make_vec(
        "RRR3Track-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        controller=controller,
        trajectory=trajectory,
        disturbance=D.OneOf(*named.values()),
        parallel=False,  # a shared machine: one core
        **scale,
    )
    core = env.unwrapped.core
    rng = np.random.default_rng(seed)
    ends: Counter = Counter()
    by_disturbance: Counter = Counter()

    def new_modes(mask):
        extreme[mask] = rng.random(mask.sum()) < EXTREME_FRACTION
        constant[mask] = rng.choice([-1.0, 1.0], size=(mask.sum(), 3))

    extreme = np.zeros(num_envs, dtype=bool)
    constant = np.zeros((num_envs, 3))
    obs, info = env.reset(seed=seed)
    new_modes(np.ones(num_envs, dtype=bool))
    starting = np.zeros(num_envs, dtype=bool)  # NEXT_STEP: this step resets these robots
    for k in range(max(1, steps // num_envs)):
        actions = rng.uniform(-1.0, 1.0, (num_envs, 3))
        actions[extreme] = constant[extreme]
        try:
            obs, reward, terminated, truncated, info = env.step(actions)
        except Exception as exc:  # the soak's point: nothing may raise
            report(scenario, k, f"step raised {type(exc).__name__}: {exc}")
            break
        check_step(scenario, k, obs, reward, terminated, truncated, info, report)
        ended = terminated | truncated
        for i in np.flatnonzero(ended):
            reason = info["termination_reason"][i] if terminated[i] else "truncated"
            label = disturbance_label(core.disturbances[i], named)
            kind = "extreme" if extreme[i] else "uniform"
            ends[reason] += 1
            by_disturbance[(label, kind, reason)] += 1
        if starting.any():
            new_modes(starting)
        starting = ended
    env.close()
    return ends, by_disturbance


def check_step(scenario, k, obs, reward, terminated, truncated, info, report) -> None:
    if not np.all(np.isfinite(obs)):
        report(scenario, k, f"non-finite observation in robots {_bad_rows(obs)}")
    if not np.all(np.isfinite(reward)):
        report(scenario, k, f"non-finite reward in robots {np.flatnonzero(~np.isfinite(reward))}")
    if np.any(terminated & truncated):
        report(scenario, k, "terminated and truncated at once")
    for key, value in info.items():
        if key.startswith("_") or key == "termination_reason":
            continue
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            report(scenario, k, f"non-finite info[{key!r}] in robots {_bad_rows(arr)}")
    reasons = info.get("termination_reason", np.full(len(terminated), "", dtype=object))
    for i, (term, reason) in enumerate(zip(terminated, reasons)):
        if term and reason not in REASONS:
            report(scenario, k, f"robot {i} terminated with reason {reason!r}")
        if not term and reason != "":
            report(scenario, k, f"robot {i} not terminated but has reason {reason!r}")


def _bad_rows(arr: np.ndarray) -> list[int]:
    finite = np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
    return np.flatnonzero(~finite).tolist()


def table(header: list[str], rows: list[list]) -> str:
    cells = [header] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(header))]
    lines = ["  ".join(c.rjust(w) if j else c.ljust(w) for j, (c, w) in enumerate(zip(r, widths)))
             for r in cells]  # fmt: skip
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="robot-steps in total")
    # 32: with 33 vector envs (five laws) each robot runs ~950 steps, past the 500-step limit
    parser.add_argument("--num-envs", type=int, default=32, help="robots per vector env")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"one robot per env, {QUICK_STEPS} steps each: past the time limit (the CI smoke run)",
    )
    args = parser.parse_args(argv)
    envs = scenarios()
    if args.quick:
        args.steps, args.num_envs = QUICK_STEPS * len(envs), 1
    if args.steps < 1 or args.num_envs < 1:
        parser.error(f"--steps and --num-envs must be positive, got {args.steps}, {args.num_envs}")
    assert set(REASONS) == {e.reason for e in STATUS_ERRORS.values()}, "reasons out of date"

    per_scenario = args.steps // len(envs)
    violations: list[str] = []

    def report(scenario, k, message):
        violations.append(f"{scenario} step {k}: {message}")

    ends_by_scenario = {}
    by_disturbance: Counter = Counter()
    start = time.perf_counter()
    for j, scenario in enumerate(envs):
        ends, by_d = soak_scenario(
            scenario, per_scenario, args.num_envs, args.seed + 1000 * j, report
        )
        ends_by_scenario[scenario] = ends
        by_disturbance.update(by_d)
    wall = time.perf_counter() - start
    steps = len(envs) * max(1, per_scenario // args.num_envs) * args.num_envs

    columns = [*REASONS, "truncated"]
    rows = [
        [str(c), "-" if r is None else f"{r:g}", t, *(ends[x] for x in columns), sum(ends.values())]
        for (c, r, t), ends in ends_by_scenario.items()
    ]
    total = Counter()
    for ends in ends_by_scenario.values():
        total.update(ends)
    rows.append(["all", "", "", *(total[r] for r in columns), sum(total.values())])
    print(f"Soak: {steps} robot-steps ({args.num_envs} robots x {len(envs)} vector envs), "
          f"seed {args.seed}, wall time {wall:.1f} s ({steps / wall:,.0f} steps/s)\n")  # fmt: skip
    print("Episode ends by scenario (controller, residual_scale [Nm], trajectory):")
    print(table(["controller", "residual", "trajectory", *columns, "episodes"], rows))
    print("\nEpisode ends by disturbance and action kind (all controllers and trajectories):")
    drows = []
    for label in (*DISTURBANCES,):
        for kind in ("uniform", "extreme"):
            counts = [by_disturbance[(label, kind, r)] for r in columns]
            drows.append([label, kind, *counts, sum(counts)])
    print(table(["disturbance", "actions", *columns, "episodes"], drows))
    if violations:
        print(f"\nFAILED: {len(violations)} violation(s); the first {MAX_REPORTED}:")
        for v in violations[:MAX_REPORTED]:
            print("  " + v)
        return 1
    print("\nOK: no exception, every observation, reward and info entry finite, every "
          "termination with a documented reason.")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
