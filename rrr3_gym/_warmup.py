"""``python -m rrr3_gym warmup``: compile every kernel ahead into numba's on-disk cache
(for container images, CI caches and cluster workers), so that no later process compiles.

Numba compiles a kernel for each distinct argument types on its first call; this package's
kernels are called with the same types whatever the id's law or realism (the law is a
runtime code), so stepping each registered id once, as a single env and as a vector env
(both its serial and its threaded kernel), the :class:`~rrr3_gym.simulator.Simulator` with
and without its options (serial and threaded), and the model's public functions
(:mod:`rrr3_gym.kinematics`, :mod:`rrr3_gym.dynamics`) reaches every compiled path users
take. ``tests/test_compile_notice.py`` checks that a later process doing the same work
compiles nothing.
"""

from __future__ import annotations

import sys
import time

import numpy as np

__all__ = ["warmup"]


def _registered_ids() -> list[str]:
    import gymnasium as gym

    import rrr3_gym  # noqa: F401  (registers the ids)

    return sorted(i for i, s in gym.registry.items()
                  if str(s.entry_point).startswith("rrr3_gym."))  # fmt: skip


def _task(env_id: str) -> dict:
    """The id's ``RRR3Track-v0`` options, its controller included."""
    from rrr3_gym import task_of

    base, options = task_of(env_id)
    return {"controller": base, **options}


def _workload() -> None:
    """One reset and two steps of every registered id, single and vector (serial and
    threaded); the Simulator's plain, friction and payload steps and accelerations (one
    robot, two serial, two threaded); the model's public functions."""
    import gymnasium as gym

    from rrr3_gym import RRR3Params, dynamics, kinematics
    from rrr3_gym.envs.vector import RRR3TrackVectorEnv
    from rrr3_gym.simulator import Simulator
    from rrr3_gym.trajectories import PAPER

    for env_id in _registered_ids():
        env = gym.make(env_id)
        env.reset(seed=0)
        for _ in range(2):
            env.step(np.zeros(env.action_space.shape, np.float32))
        env.close()
        for parallel in (False, True):
            venv = RRR3TrackVectorEnv(2, parallel=parallel, **_task(env_id))
            venv.reset(seed=0)
            for _ in range(2):
                venv.step(np.zeros((2, *venv.single_action_space.shape)))
            venv.close()
    params, pose = RRR3Params(), PAPER.pose(0.0)  # the paper's path start: reachable
    extras = ({}, {"friction": {"viscous": (0.1, 0.1, 0.1)}}, {"payload": {"mass": 0.5}})
    for kwargs in extras:
        for n, parallel in ((None, None), (2, False), (2, True)):
            sim = Simulator(params, num_robots=n, parallel=parallel, **kwargs)
            sim.reset(pose=pose if n is None else np.tile(pose, (n, 1)))
            tau = np.zeros(3) if n is None else np.zeros((n, 3))
            sim.step(tau)
            sim.acceleration(tau)
    rest = np.zeros(3)
    theta = kinematics.inverse_kinematics(params, pose)
    kinematics.singularity_measures(params, theta, pose)
    kinematics.platform_jacobian(params, theta, pose)
    kinematics.forward_kinematics(params, theta, pose)
    kinematics.forward_kinematics_all(params, theta)
    dynamics.noc_matrices(params, theta, rest, pose)
    dynamics.joint_space_dynamics(params, theta, rest, pose)
    dynamics.forward_dynamics(params, theta, rest, rest, pose)
    dynamics.kinetic_energy(params, theta, rest, pose)


def warmup(out=sys.stdout) -> int:
    """Compile (or load from the cache) every kernel; print the time and the cache
    folder; returns the exit status, 0."""
    import numba

    start = time.perf_counter()
    _workload()
    seconds = time.perf_counter() - start
    print(f"rrr3_gym warmup: every kernel compiled or loaded in {seconds:.1f} s "
          f"({len(_registered_ids())} ids, the Simulator, the model functions); cache: "
          f"{numba.config.CACHE_DIR}", file=out)  # fmt: skip
    return 0
