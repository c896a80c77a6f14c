"""Shared fixtures: the paper's robot and seeded random states near the paper's path."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import tiers

# JAX's start-up can hang probing for accelerators on a machine that has none: the tests run
# the JAX backend on the CPU unless the caller chose a platform
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# first, so that it sees every import the tests and the project's code make
IMPORTS = tiers.ImportRecorder(Path(__file__).resolve().parents[1]).install()

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rrr3_gym import RRR3Params  # noqa: E402
from rrr3_gym.kinematics import inverse_kinematics  # noqa: E402

PATH_POSE = np.array([0.5, 0.3, -np.pi / 2])  # start of the paper's trajectory (t = 0)
ROOT = Path(__file__).resolve().parents[1]


def pytest_addoption(parser):
    parser.addoption(
        "--tier",
        choices=("fast", "all"),
        default="all",
        help="fast: the tests `make test` runs (markers '" + tiers.FAST_MARKERS + "', unless -m "
        "is given) and a check, after them, that they imported only what the [test] extra "
        "installs; all: every test (default)",
    )


def pytest_configure(config):
    if config.getoption("--tier") == "fast" and not config.option.markexpr:
        config.option.markexpr = tiers.FAST_MARKERS


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if config.getoption("--tier") != "fast" or config.option.collectonly:
        return
    foreign = tiers.foreign_imports(IMPORTS.names)
    if foreign:
        listed = ", ".join(f"{m} ({', '.join(d)})" for m, d in foreign.items())
        session.config.get_terminal_writer().line(
            f"FAILED fast tier: its tests imported modules that the [test] extra does not "
            f"install, so `make test` fails on a fresh clone: {listed}. Mark those tests "
            f"slow (or jax), or add their distributions to the [test] extra.",
            red=True,
        )
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def load_script(relpath: str):
    """Import the repository's script ``relpath`` (e.g. "scripts/reproduce.py") as a module
    named after it, registered in sys.modules (dataclasses resolve annotations there)."""
    name = Path(relpath).stem
    spec = importlib.util.spec_from_file_location(name, ROOT / relpath)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def paper_params() -> RRR3Params:
    return RRR3Params()


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """Poses in the workspace around the paper's path: x in [0.48, 0.72], y in [0.18, 0.42],
    phi = -pi/2 +- 0.2: all reachable, both singularity measures >= 0.3 (sampled 20000)."""
    return np.column_stack(
        [
            rng.uniform(0.48, 0.72, n),
            rng.uniform(0.18, 0.42, n),
            -np.pi / 2 + rng.uniform(-0.2, 0.2, n),
        ]
    )


def random_states(p: RRR3Params, seed: int, n: int, rate: float = 2.0):
    rng = np.random.default_rng(seed)
    poses = random_poses(rng, n)
    theta = inverse_kinematics(p, poses)
    theta_dot = rng.uniform(-rate, rate, (n, 3))
    tau = rng.uniform(-20.0, 20.0, (n, 3))
    return theta, theta_dot, poses, tau
