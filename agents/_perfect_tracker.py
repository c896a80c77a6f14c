"""The perfect tracker of :mod:`agents.headroom` (its module docstring defines it): the
torque that tracks the reference exactly, its return from the dynamics alone, and the
env driven by that torque as a check (:mod:`agents.headroom` imports every name from
here: use it from there)."""

from __future__ import annotations

import math

import numpy as np

from rrr3_gym._validate import is_int
from rrr3_gym.closed_loop import joint_reference
from rrr3_gym.dynamics import joint_space_dynamics
from rrr3_gym.envs.configs import EnvConfig
from rrr3_gym.errors import InvalidInputError


def _episode_steps(env_id: str, max_episode_steps: int | None) -> int:
    """An episode's agent steps in task ``env_id``: ``max_episode_steps`` checked, or the
    id's registered length (None)."""
    import gymnasium as gym

    if max_episode_steps is None:
        max_episode_steps = gym.spec(env_id).max_episode_steps
    if not is_int(max_episode_steps) or max_episode_steps < 1:
        raise InvalidInputError(
            f"max_episode_steps must be a positive int or None (the id's), got {max_episode_steps!r}"
        )
    return max_episode_steps


def perfect_tracker_torque(params, trajectory, disturbance, t: np.ndarray, dt: float) -> np.ndarray:
    """(T, 3) control torque [Nm] of the perfect tracker over the physics steps starting at
    ``t`` (T,) [s] of length ``dt`` [s]: ``tau_ID(t + dt/2) - d(t)``, with ``tau_ID`` the
    inverse dynamics along the reference (Eq. 5, :mod:`agents.headroom`) and ``d`` the
    disturbance [Nm] (a callable ``d(t) -> (T, 3)``)."""
    mid = np.asarray(t, dtype=np.float64) + 0.5 * dt
    pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(params, trajectory, mid)
    M, C, G = joint_space_dynamics(params, theta_d, theta_dot_d, pose_d)
    tau_id = np.einsum("tij,tj->ti", M, theta_ddot_d) + np.einsum("tij,tj->ti", C, theta_dot_d) + G
    return tau_id - np.broadcast_to(disturbance(t), tau_id.shape)


def plant_tracker_torque(plant, friction, payload, trajectory, disturbance, t: np.ndarray,
                         dt: float) -> np.ndarray:  # fmt: skip
    """(T, 3) motor torque [Nm] that makes the *true* robot of a realistic episode track the
    reference exactly over the physics steps starting at ``t`` (T,) [s]: its joint reference
    (the inverse kinematics of the drawn ``plant``, not the nominal robot's), and the torque
    whose forward dynamics (Eq. 5 with the ``friction`` at the reference rates and the
    ``payload``, :func:`rrr3_gym.dynamics.forward_dynamics`, the plant the env integrates)
    give the reference's acceleration at the mid-step ``t + dt/2``, less the disturbance
    ``d(t)``. The forward dynamics are affine in the torque (friction depends on the rates
    only), ``acc = A tau + b``: four evaluations give ``A`` and ``b`` and the torque is
    ``A^-1 (acc_d - b)`` exactly. The payload counts from its pick-up time ``at`` on (the
    kernels' rule: a step starting within ``PAYLOAD_AT_TOL`` before it carries it)."""
    from rrr3_gym._kernels import PAYLOAD_AT_TOL
    from rrr3_gym.dynamics import forward_dynamics

    t = np.asarray(t, dtype=np.float64)
    mid = t + 0.5 * dt
    pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(plant, trajectory, mid)
    carried = t >= payload.at - PAYLOAD_AT_TOL
    tau = np.empty_like(theta_d)
    for on in (True, False):
        k = carried if on else ~carried
        if not np.any(k):
            continue
        args = (plant, theta_d[k], theta_dot_d[k])
        extra = {"friction": friction, "payload": payload if on else None}
        b = forward_dynamics(*args, np.zeros((k.sum(), 3)), pose_d[k], **extra)
        A = np.stack([forward_dynamics(*args, np.broadcast_to(e, (k.sum(), 3)), pose_d[k],
                                       **extra) - b for e in np.eye(3)], axis=-1)  # fmt: skip
        tau[k] = np.linalg.solve(A, (theta_ddot_d[k] - b)[..., None])[..., 0]
    return tau - np.broadcast_to(disturbance(t), tau.shape)


def _episode_torque(core, t: np.ndarray) -> np.ndarray:
    """The perfect tracker's torque for robot 0's current episode of ``core`` (after its
    reset): the nominal robot's inverse dynamics on an ideal plant (bitwise what it was),
    else that of the episode's drawn plant, friction and payload."""
    plant, ep = core.episode_params[0], core.episode_realism[0]
    if plant is core.params and ep.friction.is_zero and ep.payload.is_zero:
        return perfect_tracker_torque(core.params, core.trajectory, core.disturbances[0], t,
                                      core.dt)  # fmt: skip
    return plant_tracker_torque(plant, ep.friction, ep.payload, core.trajectory,
                                core.disturbances[0], t, core.dt)  # fmt: skip


def _config(config) -> EnvConfig:
    if not isinstance(config, EnvConfig):
        raise InvalidInputError(
            f"config must be an EnvConfig (rrr3_gym.envs.configs), got {type(config).__name__}"
        )
    return config


def _task_env(env_id: str, **overrides):
    """The task's env with its registration's options, ``overrides`` on top."""
    import gymnasium as gym

    return gym.make(env_id, **overrides)


def _return_from_torque(core, tau: np.ndarray, steps: int) -> tuple[np.ndarray, float]:
    """Per-agent-step rewards with zero tracking error and the effort of ``tau``
    (steps * frame_skip, 3) [Nm], and the episode return."""
    rw = core.reward
    effort = np.mean(np.square(tau / rw.torque_scale), axis=1)
    effort = effort.reshape(steps, core.frame_skip).mean(axis=1)
    rewards = rw.position_weight + rw.orientation_weight - rw.effort_weight * effort
    return rewards, float(rewards.sum())


def perfect_tracker(env_id: str, *, n_episodes: int = 1, seed: int = 0,
                    max_episode_steps: int | None = None, options: dict | None = None,
                    config: EnvConfig | None = None) -> dict:  # fmt: skip
    """The perfect tracker's return in task ``env_id`` (``options``: ``gym.make`` kwargs on
    top of the id's; or ``config``, the :class:`~rrr3_gym.envs.configs.EnvConfig` of the
    env, with ``RRR3Track-v0`` or a per-base id of its controller, not both) from the
    dynamics alone (:mod:`agents.headroom`), one episode per seed ``seed + i``, ``i <
    n_episodes`` (the disturbance and, with ``randomize``, the robot of
    each are the env's draws from that seed). Returns ``return`` (mean), ``returns``,
    ``rms_position_error_mm`` (0 by definition), ``peak_torque_nm`` (max over episodes),
    ``torque_limit_nm`` (the lowest motor limit of the episodes; inf: none),
    ``within_torque_limit`` (every episode's torque within its motors' limit: else exact
    tracking is out of reach and the return is not attainable), ``tau`` (first episode,
    (steps * frame_skip, 3) [Nm]) and ``t`` [s]."""
    if not is_int(n_episodes) or n_episodes < 1:
        raise InvalidInputError(f"n_episodes must be a positive int, got {n_episodes!r}")
    steps = _episode_steps(env_id, max_episode_steps)
    if config is not None:
        if options:
            raise InvalidInputError(f"give options or config, not both (got options {options})")
        options = {"config": _config(config)}
    env = _task_env(env_id, **(options or {}))
    core = env.unwrapped.core
    t = np.arange(steps * core.frame_skip) * core.dt
    returns, peak, limit, within, first = [], 0.0, math.inf, True, None
    for i in range(n_episodes):
        env.reset(seed=seed + i)  # draws this episode's disturbance (and robot) from np_random
        tau = _episode_torque(core, t)
        returns.append(_return_from_torque(core, tau, steps)[1])
        ep_limit = np.asarray(core.episode_realism[0].actuators.torque_limit, dtype=float)
        within &= bool(np.all(np.max(np.abs(tau), axis=0) <= ep_limit))
        peak = max(peak, float(np.max(np.abs(tau))))
        limit = min(limit, float(np.min(ep_limit)))
        first = tau if first is None else first
    env.close()
    return {
        "return": float(np.mean(returns)),
        "returns": returns,
        "rms_position_error_mm": 0.0,
        "peak_torque_nm": peak,
        "torque_limit_nm": limit,
        "within_torque_limit": within,
        "tau": first,
        "t": t,
    }


_CHECK_RANDOMIZATION_OFF = ("link_length_scale", "actuator_latency", "torque_limit")
"""Ranges the feed-forward check turns off in a randomized task (each still consumes its
draws, so every other quantity of the episode is drawn the same): the drawn link lengths
assemble the robot off the reference at t = 0, and the actuators' latency, lag and limit
are what a perfect tracker pre-compensates (:mod:`agents.headroom`), not what it checks."""


def feed_forward_run(env_id: str, tau: np.ndarray | None = None, *, seed: int = 0,
                     max_episode_steps: int | None = None) -> dict:  # fmt: skip
    """Drive the torque-action form of task ``env_id`` (its options, ``controller=None``)
    with the torques ``tau`` (steps * frame_skip, 3) [Nm] as a pure feed-forward, one
    action per physics step (``frame_skip=1``), from the reference (``start="reference"``),
    seeded ``seed``; ``tau=None``: the perfect tracker's torque of that env's own episode
    (:func:`plant_tracker_torque` of its drawn plant). On a non-ideal robot the check env's
    actuators pass the torque through (no latency, lag or limit) and its randomization
    keeps the nominal link lengths (:data:`_CHECK_RANDOMIZATION_OFF`), so what it checks is
    the torque of the plant: masses, inertias, payload, friction. The episode's return at
    the task's ``frame_skip`` is rebuilt from the reward terms in ``info``: the tracking
    terms at the end of each frame, the effort term averaged over its physics steps (the
    env's definition).

    Returns ``return``, ``max_position_error_m``, ``max_orientation_error_rad``,
    ``rms_position_error_mm`` (over the physics steps), ``tracking_shortfall`` (the sum
    over frames of ``w_p e_p / s_p + w_o |e_o| / s_o``, an upper bound on how far below a
    zero-error return the errors put it, since 1 - exp(-x) <= x), ``effort_return`` (the
    summed effort terms), ``computed_return`` (the perfect tracker's return from ``tau``)
    and ``termination_reason``."""
    steps = _episode_steps(env_id, max_episode_steps)
    probe = _task_env(env_id)
    core = probe.unwrapped.core
    frame_skip, rw = core.frame_skip, core.reward
    probe.close()
    n = steps * frame_skip
    check = _check_options(core.realism, n)
    if tau is None:  # this episode's draws: the same seed as the run below
        env = _task_env(env_id, **check)
        env.reset(seed=seed)
        tau = _episode_torque(env.unwrapped.core, np.arange(n) * env.unwrapped.core.dt)
        env.close()
    tau = np.asarray(tau, dtype=np.float64)
    if tau.shape != (n, 3) or not np.all(np.isfinite(tau)):
        raise InvalidInputError(
            f"tau must be finite with shape ({n}, 3) (steps x frame_skip physics steps), "
            f"got shape {tau.shape}"
        )
    computed = _return_from_torque(core, tau, steps)[1]
    terms, errors, reason = _drive(env_id, check, tau, seed)
    terms = terms.reshape(steps, frame_skip, 3)
    errors = errors.reshape(steps, frame_skip, 2)
    effort = terms[:, :, 2].mean(axis=1)
    end = errors[:, -1]
    return {
        "return": float(np.sum(terms[:, -1, 0] + terms[:, -1, 1] + effort)),
        "effort_return": float(np.sum(effort)),
        "max_position_error_m": float(np.max(errors[..., 0])),
        "max_orientation_error_rad": float(np.max(np.abs(errors[..., 1]))),
        "rms_position_error_mm": 1e3 * float(np.sqrt(np.mean(np.square(errors[..., 0])))),
        "tracking_shortfall": float(
            np.sum(
                rw.position_weight * end[:, 0] / rw.position_scale
                + rw.orientation_weight * np.abs(end[:, 1]) / rw.orientation_scale
            )
        ),
        "computed_return": computed,
        "termination_reason": reason,
    }


def _check_options(realism, n: int) -> dict:
    """``gym.make`` kwargs over a task's own of its feed-forward check env
    (:func:`feed_forward_run`), for a task of realism ``realism`` (an
    :class:`rrr3_gym.realism.Realism`): the torque action, from the reference, ``n`` physics
    steps of one action each; on a non-ideal robot the actuators pass the torque through and
    the randomization leaves out :data:`_CHECK_RANDOMIZATION_OFF`."""
    overrides: dict = {}
    if not realism.is_ideal:
        overrides["actuators"] = {"latency": 0.0, "time_constant": 0.0, "torque_limit": math.inf}
        if realism.randomize is not None:
            ranges = {f: getattr(realism.randomize, f)
                      for f in type(realism.randomize).__dataclass_fields__}  # fmt: skip
            overrides["randomize"] = {**ranges, **dict.fromkeys(_CHECK_RANDOMIZATION_OFF)}
    return {"task": None, "controller": None, "start": "reference", "frame_skip": 1,
            "max_episode_steps": n, **overrides}  # fmt: skip


def _drive(env_id: str, check: dict, tau: np.ndarray, seed: int):
    """Task ``env_id``'s check env (options ``check``: :func:`_check_options`) reset with
    ``seed`` and driven by the torques ``tau`` (n, 3) [Nm], one per physics step, until it
    ends. Returns the reward terms (n, 3: position, orientation, effort) and the errors
    (n, 2: position [m], orientation [rad]) of each step (NaN after an early end) and the
    termination reason (None if it ran to the end)."""
    n = len(tau)
    # one action unit above the largest torque, so nothing is clipped
    scale = 1.001 * max(float(np.max(np.abs(tau))), 1e-9)
    env = _task_env(env_id, action_scale=scale, **check)
    env.reset(seed=seed)
    terms = np.full((n, 3), np.nan)  # reward_position, reward_orientation, reward_effort
    errors = np.full((n, 2), np.nan)  # position [m], orientation [rad]
    reason = None
    for k in range(n):
        # float64 actions: the env takes them as given (no float32 rounding of the torque)
        _, _, terminated, _, info = env.step(tau[k] / scale)
        terms[k] = info["reward_position"], info["reward_orientation"], info["reward_effort"]
        errors[k] = info["tracking_error"], info["orientation_error"]
        if terminated:
            reason = info["termination_reason"]
            break
    env.close()
    return terms, errors, reason
