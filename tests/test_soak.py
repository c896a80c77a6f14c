"""The soak script's quick run (600 steps of one robot per vector env): it completes, finds
no violation, covers every registered controller, and its checks do catch one
(``scripts/soak.py``; the full 10^6-step run is not part of CI)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from conftest import ROOT, load_script

from controllers import registry

soak = load_script("scripts/soak.py")


@pytest.mark.slow
def test_quick_soak_passes_and_counts_every_episode_end():
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "soak.py"), "--quick"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    out = run.stdout
    assert "OK: no exception" in out and "robot-steps" in out
    # one table row per (controller, residual scale, trajectory), every registered law in it
    rows = [line.split() for line in out.splitlines()]
    laws = registry.names()
    n_envs = 3 * (1 + 2 * len(laws))
    assert f"{600 * n_envs} robot-steps (1 robots x {n_envs} vector envs)" in out
    for law in ["None", *laws]:
        scales = {"None": ["-"]}.get(law, ["10", "300"])
        for scale in scales:
            trajectories = {r[2] for r in rows if len(r) == 9 and r[:2] == [law, scale]}
            assert trajectories == {"paper", "circle", "figure_eight"}, (law, scale)
    total = next(line for line in out.splitlines() if line.startswith("all "))
    counts = [int(c) for c in total.split()[1:]]
    # the torque-action episodes under random full-scale torques end in a failure, the
    # base controllers' run to the time limit
    singular, truncated, episodes = counts[0], counts[4], counts[5]
    assert singular > 0 and truncated > 0 and episodes == sum(counts[:5])


def test_scenarios_cover_every_registered_controller():
    envs = soak.scenarios()
    assert len(envs) == len(set(envs)) == 3 * (1 + 2 * len(registry.names()))
    assert {c for c, _, _ in envs} == {None, *registry.names()}
    assert {r for c, r, _ in envs if c is not None} == {10.0, 300.0}


def test_checks_report_violations():
    found = []

    def report(scenario, k, message):
        found.append(message)

    n = 2
    obs = np.zeros((n, 4))
    obs[1, 2] = np.nan
    info = {
        "tracking_error": np.array([0.0, np.inf]),
        "_tracking_error": np.ones(n, dtype=bool),
        "termination_reason": np.array(["exploded", ""], dtype=object),
    }
    terminated = np.array([True, False])
    truncated = np.array([True, False])
    soak.check_step(("None", "paper"), 0, obs, np.array([0.0, np.nan]), terminated, truncated,
                    info, report)  # fmt: skip
    assert Counter(m.split()[0] for m in found) == Counter(
        {"non-finite": 3, "terminated": 1, "robot": 1}
    )
    assert any("reason 'exploded'" in m for m in found)
