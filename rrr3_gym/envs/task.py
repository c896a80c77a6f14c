"""The task part of :class:`~rrr3_gym.envs.core.TrackingCore`: the reference the robots
track and the disturbance they reject, as the tables the frame kernel reads, plus the start
state. (The reward's weights and the observation's layout go into the kernel's
configuration vector, :func:`rrr3_gym.envs.core.kernel_config`.)

- The joint reference of a periodic trajectory is one table over a period on the physics
  grid, computed at construction by :func:`rrr3_gym.reference.joint_reference` and looked
  up at ``k mod period`` (a non-periodic trajectory is evaluated ahead in chunks).
- Each robot's disturbance (sampled at its reset) is evaluated ahead in chunks of
  :data:`CHUNK_FRAMES` frames, vectorized over time (and over robots for harmonic ones).
  A callable disturbance is therefore called ahead of the simulation: it must be a pure
  function of ``t``.
"""

from __future__ import annotations

import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym.disturbances import harmonic_coefficients, harmonic_torque
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs.configs import TaskConfig
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.reference import joint_reference
from rrr3_gym.simulator import status_reason

__all__ = ["TaskPart", "CHUNK_FRAMES", "MAX_TABLE_STEPS"]

CHUNK_FRAMES = 50
"""Agent steps of disturbance (and non-periodic reference) evaluated ahead per refill."""
MAX_TABLE_STEPS = 2_000_000
"""Physics steps of a periodic reference table, at most (longer periods go in chunks)."""


class TaskPart:
    """The reference and disturbance tables of ``num_envs`` robots under ``task`` (a
    :class:`TaskConfig`) on the nominal robot ``params``. ``reference_steps``: one table
    over a whole run of that many physics steps from t = 0 (``run_closed_loop``)."""

    def __init__(self, task: TaskConfig, params, num_envs: int, reference_steps=None) -> None:
        self.config = task
        self.params = params
        self.dt, self.frame_skip = task.dt, task.frame_skip
        self.disturbance_spec = task.resolved_disturbance  # resolved once, by the config
        self.trajectory = task.resolved_trajectory
        self._setup_reference(num_envs, reference_steps)
        self.chunk = CHUNK_FRAMES * self.frame_skip + 1
        self.dist = np.zeros((num_envs, self.chunk, 3))
        self.disturbances: list = [None] * num_envs  # the concrete disturbance of each robot
        self.harmonic = np.zeros((num_envs, 4, 3))  # amplitude, frequency, phase, offset
        self.is_harmonic = np.zeros(num_envs, dtype=bool)

    def _setup_reference(self, n: int, reference_steps) -> None:
        """The reference table (one period, chunks, or the whole run) and the start state."""
        traj, dt = self.trajectory, self.dt
        period = traj.period
        self.phase_period = float(period) if period is not None else 5.0
        steps = None if period is None else period / dt
        self.periodic_table = (
            reference_steps is None and steps is not None and abs(steps - round(steps)) < 1e-6
            and 1 <= round(steps) and round(steps) <= MAX_TABLE_STEPS
        )  # fmt: skip
        self.whole_run = reference_steps is not None
        if reference_steps is not None:
            # the steps of the run, one more (the last sample's step) and one past it
            self.ref = self.reference_rows(np.arange(int(reference_steps) + 3) * dt)[None]
        elif self.periodic_table:
            self.ref = self.reference_rows(np.arange(int(round(steps))) * dt)[None]
        else:
            self.ref = np.zeros((n, CHUNK_FRAMES * self.frame_skip + 1, FK.REF_SIZE))
        self.start = self._start_state()

    def _start_state(self) -> np.ndarray:
        """The start state (the same for every robot): at the reference pose at t = 0,
        polished to machine precision as ``Simulator.reset`` does."""
        r0 = self.reference_rows(np.zeros(1))[0]
        theta0 = r0[FK.REF_THETA : FK.REF_THETA + 3]
        pose0 = r0[FK.REF_POSE : FK.REF_POSE + 3]
        pose = np.empty(3)
        code = K.fk_newton(self.params.packed(), theta0.copy(), pose0.copy(), pose, 1e-6)
        if code != K.STATUS_OK:
            raise InvalidInputError(
                f"trajectory: the start pose {pose0.tolist()} cannot be assembled with "
                f"theta {theta0.tolist()} ({status_reason(code)})"
            )
        start = np.zeros(FK.PHYS_SIZE)
        start[FK.P_TH : FK.P_TH + 3] = theta0
        start[FK.P_POSE : FK.P_POSE + 3] = pose
        start[FK.P_MPOSE : FK.P_MPOSE + 3] = pose  # the first guess of the measured FK
        if self.config.start == "reference":
            start[FK.P_THD : FK.P_THD + 3] = r0[FK.REF_THETA_DOT : FK.REF_THETA_DOT + 3]
        return start

    def reference_rows(self, t: np.ndarray) -> np.ndarray:
        """(T, REF_SIZE): pose_d, theta_d, theta_dot_d, pose_rate_d, theta_ddot_d at the
        times t [s] (``FK.REF_*``)."""
        pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(
            self.params, self.trajectory, t
        )
        rate_d = self.trajectory.velocity(t)
        return np.concatenate([pose_d, theta_d, theta_dot_d, rate_d, theta_ddot_d], axis=-1)

    # ---- episodes
    def draw(self, rng) -> tuple:
        """One robot's disturbance of an episode and its harmonic coefficients (or None)."""
        d = self.disturbance_spec.sample(rng)
        return d, harmonic_coefficients(d)

    def commit(self, i: int, d, coefficients) -> None:
        self.disturbances[i] = d
        self.is_harmonic[i] = coefficients is not None
        if coefficients is not None:
            self.harmonic[i] = coefficients

    # ---- chunks
    def fill_disturbance(self, idx: np.ndarray, istate: np.ndarray) -> None:
        """Evaluate the disturbance of robots ``idx`` ahead from their current step."""
        if idx.size == 0:
            return
        starts = istate[idx, FK.I_STEP]
        t = (starts[:, None] + np.arange(self.chunk)) * self.dt  # (m, L) [s]
        harmonic = self.is_harmonic[idx]
        if np.any(harmonic):
            robots = idx[harmonic]
            # robots with bitwise the same coefficients and start step (e.g. the paper's
            # disturbance on a batch in lockstep) share one evaluation, broadcast after
            key = np.concatenate(
                [self.harmonic[robots].reshape(len(robots), -1).view(np.int64),
                 starts[harmonic, None]], axis=1,
            )  # fmt: skip
            _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
            h = self.harmonic[robots[first]]  # (u, 4, 3) against t (u, L)
            values = harmonic_torque(*(h[:, q, None, :] for q in range(4)), t[harmonic][first])
            self.dist[robots] = values[inverse.reshape(-1)]
        for k in np.flatnonzero(~harmonic):
            i = idx[k]
            self.dist[i] = self.disturbances[i](t[k])
        istate[idx, FK.I_DIST_START] = starts

    def fill_reference(self, idx: np.ndarray, istate: np.ndarray) -> None:
        """Evaluate the reference of robots ``idx`` ahead (chunked trajectories only)."""
        if self.periodic_table or self.whole_run or idx.size == 0:
            return
        starts = istate[idx, FK.I_STEP]
        length = self.ref.shape[1]
        t = (starts[:, None] + np.arange(length)) * self.dt
        self.ref[idx] = self.reference_rows(t.ravel()).reshape(len(idx), length, FK.REF_SIZE)
        istate[idx, FK.I_REF_START] = starts
