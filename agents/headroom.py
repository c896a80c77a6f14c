"""How much room each task's reward leaves above today's controllers.

Per registered task id, three returns (episode reward, the env's :class:`TrackingReward`,
the same function in every mode) and RMS Cartesian position errors:

- **perfect tracker**: zero tracking error at every step, so both tracking terms at their
  maximum, ``w_p + w_o`` per agent step, minus the effort of the torque that tracks
  exactly. Along the reference (:func:`rrr3_gym.closed_loop.joint_reference`) the NOC
  dynamics (Eq. 5, :func:`rrr3_gym.dynamics.joint_space_dynamics`) give the joint torque
  ``tau_ID = M(th_d) th_d'' + C(th_d, th_d') th_d' + G(th_d)``; the robot receives the
  control torque plus the disturbance, so the control torque is ``tau_ID - d``. The env
  holds both over each physics step ``[t_k, t_k + dt]`` (zero-order hold, ``d`` sampled at
  ``t_k``), so the perfect tracker's held torque is ``tau_ID(t_k + dt/2) - d(t_k)``: the
  mean of ``tau_ID`` over the step to second order in ``dt`` (sampling ``tau_ID`` at ``t_k``
  instead is first order: driven open loop it drifts to 0.67 mm by 5 s, the midpoint to
  2.3 um; the two returns differ by 2e-6). The return is computed from these torques
  alone (:func:`perfect_tracker`), without the env loop, and checked against the env
  (:func:`feed_forward_run`): the torque-action form of the task, started on the
  reference (``start="reference"``), driven by that torque sequence as a pure
  feed-forward at ``frame_skip=1`` (one action per physics step), its frame rewards
  rebuilt from the reward terms in ``info``. Its errors stay at a few micrometres.
- **best classical controller**: every scripted baseline (the names of
  :data:`agents.evaluation.BASELINES` and :func:`agents.scripted.controllers`), each the
  env's built-in base controller with a zero residual in the task's options (how the
  comparison scores them), evaluated by :func:`agents.evaluation.evaluate`.
- **best learned policy**: of the run folders given, those acting in this task (their
  base controller is the task's), evaluated the same way in the task's options.

- **achievable reference** (:func:`achievable_run`): what a controller that *knows the
  drawn robot* reaches while seeing what a policy sees (the same measured, delayed,
  noisy signals, the same actuators): :mod:`controllers.ctc_afc`, computed torque on the
  episode's true masses, inertias and payload plus AFC's estimate of the rest (the
  disturbance, friction), with the best gains of :data:`ACHIEVABLE_GAINS` chosen on
  selection episodes (:func:`select_achievable`: seeds 500-504 of the task's paper
  scenario, disjoint from the evaluation's). The geometry stays nominal: the env's
  measured pose is the forward kinematics of the measured joints on the nominal links, so
  a model on the drawn links would disagree with it. It is a reference, not a bound: a
  policy may find a better law; the perfect tracker is the bound no measured loop reaches.

The perfect tracker is the reference for "how much is left", not a strict bound: every
return is at most ``(w_p + w_o) * steps`` (500 by default), and the perfect tracker's sits
below that by its effort term alone (0.80 on the paper's task), so a policy trading a
little error for less torque could pass it by at most that much. No policy reaches it
exactly either: the env starts at rest on a moving reference. A random disturbance is
drawn per episode (seed ``seed + i``, as the evaluation's episodes): the perfect tracker's
return is then the mean over the same draws.

**Realistic ids** (:data:`rrr3_gym.REALISTIC_TASKS`: ``realism="realistic"``,
``randomize=True``): "perfect" means that the *true* state tracks the reference exactly
(the reward, the errors and the termination use the true state; what the sensors report
does not matter to a tracker that is perfect). Each episode draws its robot from the seed
(masses, inertias, link lengths, payload, friction: ``core.episode_params`` and
``core.episode_realism``), so the torque is that plant's, the same way as above:
:func:`plant_tracker_torque` solves the forward dynamics with that robot's friction and
payload for the torque that gives the reference's acceleration at the mid-step, along the
drawn robot's own joint reference (its inverse kinematics), less the disturbance. The
effort term is then the reward's effort of the robot's applied torques, which is this
torque: the command latency and the motor lag are known and invertible, so a tracker that
knows the reference ahead issues the command that makes the applied torque this one. What
it cannot undo is the torque limit: ``within_torque_limit`` says whether every episode's
torque stays inside its drawn limit (it does on the paper's path: 28 Nm against 80-120 Nm);
were it not, exact tracking would be out of reach. The feed-forward check drives the
episode's plant (masses, inertias, payload, friction) with that torque through ideal
actuators and nominal link lengths (:func:`feed_forward_run`): micrometres again.
"""

from __future__ import annotations

import json
import math

import numpy as np

from agents.evaluation import BASELINES, ZeroResidualPolicy, config_key, evaluate, task_config
from agents.scripted import controllers as scripted_controllers
from rrr3_gym._validate import is_int
from rrr3_gym.closed_loop import joint_reference
from rrr3_gym.dynamics import joint_space_dynamics
from rrr3_gym.envs.configs import ActionConfig, EnvConfig
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "TASK_IDS",
    "task_ids",
    "plant_tracker_torque",
    "baseline_names",
    "task_kwargs",
    "perfect_tracker_torque",
    "perfect_tracker",
    "feed_forward_run",
    "headroom",
    "headroom_markdown",
    "ACHIEVABLE_GAINS",
    "true_model",
    "achievable_run",
    "select_achievable",
]


def task_ids() -> tuple[str, ...]:
    """The ids of every registered task with a base controller, each ideal then realistic
    (:data:`rrr3_gym.TASKS`, :data:`rrr3_gym.REALISTIC_TASKS`, registration order); the
    torque-action ids (no base) are left out: no classical controller acts in them."""
    import rrr3_gym

    return tuple(
        env_id
        for base in rrr3_gym.TASKS
        if base is not None
        for env_id in (rrr3_gym.TASKS[base], rrr3_gym.REALISTIC_TASKS[base])
    )


TASK_IDS = task_ids()
"""The default task ids of :func:`headroom` (:func:`task_ids` at import; a law registered
later joins :func:`task_ids`)."""

PERFECT = "perfect tracker"
"""The perfect tracker's row name."""


def baseline_names() -> tuple[str, ...]:
    """Every scripted baseline: :data:`agents.evaluation.BASELINES` then the other names of
    :func:`agents.scripted.controllers` (registration order, no repeats)."""
    return tuple(dict.fromkeys((*BASELINES, *scripted_controllers())))


def task_kwargs(env_id: str) -> tuple[str | None, dict]:
    """``(base, options)`` of a registered task id (:func:`rrr3_gym.task_of`)."""
    from rrr3_gym import task_of

    return task_of(env_id)


def _episode_steps(env_id: str, max_episode_steps: int | None) -> int:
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
    inverse dynamics along the reference (Eq. 5, module docstring) and ``d`` the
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


ACHIEVABLE_GAINS = ((20.0, 100.0), (40.0, 100.0), (80.0, 100.0), (120.0, 100.0), (80.0, 30.0),
                    (80.0, 300.0))  # fmt: skip
"""(omega_n, omega_f) [rad/s] of :class:`controllers.ctc_afc.CTCAFCConfig` among which
:func:`select_achievable` picks the achievable reference's gains: CTC's error bandwidth
from its default 20 rad/s up to where the sensor noise in the torque costs more effort than
the tracking gains (on the realistic robot the return peaks at 40-120 rad/s), and the
estimate's filter a decade either side of 100 rad/s."""

SELECTION_SEED, SELECTION_EPISODES = 500, 5
"""Episodes (seeds 500-504) on which :func:`select_achievable` picks the gains."""


def true_model(nominal, plant, episode):
    """The model the achievable reference runs on: ``nominal``'s geometry with the drawn
    ``plant``'s masses and inertias, the payload (an :class:`rrr3_gym.realism.Realism`
    ``episode``'s, carried from t = 0 at the platform centre) added to the platform's."""
    masses, inertias = np.array(plant.masses, dtype=float), np.array(plant.inertias, dtype=float)
    pl = episode.payload
    if pl.at <= 0.0 and not np.any(pl.offset):
        masses[6] += pl.mass
        inertias[6] += pl.inertia
    return nominal.replace(masses=masses, inertias=inertias)


def _config(config) -> EnvConfig:
    if not isinstance(config, EnvConfig):
        raise InvalidInputError(
            f"config must be an EnvConfig (rrr3_gym.envs.configs), got {type(config).__name__}"
        )
    return config


def achievable_run(config: EnvConfig, gains=(40.0, 100.0), *, n_episodes: int = 10,
                   seed: int = 1000) -> dict:  # fmt: skip
    """The achievable reference (module docstring) in ``RRR3Track-v0`` configured by
    ``config`` (an :class:`~rrr3_gym.envs.configs.EnvConfig`; its action is replaced by the
    reference's), episode i seeded ``seed + i`` (the robot and
    disturbance :func:`agents.evaluation.evaluate` draws for that episode), with ``gains``
    ``(omega_n, omega_f)`` [rad/s]. Returns ``return`` (mean), ``returns``,
    ``rms_position_error_mm`` (mean) and ``failures``."""
    from controllers.ctc_afc import CTCAFC, CTCAFCConfig
    from rrr3_gym.envs.vector import RRR3TrackVectorEnv

    if not is_int(n_episodes) or n_episodes < 1:
        raise InvalidInputError(f"n_episodes must be a positive int, got {n_episodes!r}")
    config = _config(config)
    # the same draws as the evaluation's robots (no law here draws anything)
    probe = RRR3TrackVectorEnv(n_episodes, config=config.replace(action=ActionConfig()))
    probe.reset(seed=seed)
    core = probe.core
    models = [true_model(core.params, p, ep)
              for p, ep in zip(core.episode_params, core.episode_realism)]  # fmt: skip
    probe.close()
    gains_config = CTCAFCConfig(natural_frequency=gains[0], filter_frequency=gains[1])
    rows = []
    for i, model in enumerate(models):
        law = CTCAFC(gains_config, nominal=model)
        result = evaluate(ZeroResidualPolicy(), config.replace(action=ActionConfig(controller=law)),
                          n_episodes=1, seed=seed + i)  # fmt: skip
        rows.append(_score(result))
    returns = [r["return"] for r in rows]
    return {
        "return": float(np.mean(returns)),
        "returns": returns,
        "rms_position_error_mm": float(np.mean([r["rms_position_error_mm"] for r in rows])),
        "failures": int(sum(r["failures"] for r in rows)),
        "n_episodes": n_episodes,
        "gains": list(gains),
    }


def select_achievable(config: EnvConfig, candidates=ACHIEVABLE_GAINS, *,
                      n_episodes: int = SELECTION_EPISODES, seed: int = SELECTION_SEED) -> dict:  # fmt: skip
    """The gains of ``candidates`` with the highest mean return (no failure) over the
    selection episodes in ``config`` (:func:`achievable_run`): ``{"gains", "table": [{gains,
    return, rms_position_error_mm, failures}]}``."""
    table = [achievable_run(config, g, n_episodes=n_episodes, seed=seed) for g in candidates]
    clean = [r for r in table if r["failures"] == 0] or table
    best = max(clean, key=lambda r: r["return"])
    return {"gains": best["gains"], "seed": seed, "n_episodes": n_episodes,
            "table": [{k: r[k] for k in ("gains", "return", "rms_position_error_mm", "failures")}
                      for r in table]}  # fmt: skip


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
    dynamics alone (module docstring), one episode per seed ``seed + i``, ``i <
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
are what a perfect tracker pre-compensates (module docstring), not what it checks."""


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
    frame_skip, rw = probe.unwrapped.core.frame_skip, probe.unwrapped.core.reward
    rz = probe.unwrapped.core.realism
    probe.close()
    n = steps * frame_skip
    overrides: dict = {}
    if not rz.is_ideal:
        overrides["actuators"] = {"latency": 0.0, "time_constant": 0.0, "torque_limit": math.inf}
        if rz.randomize is not None:
            ranges = {f: getattr(rz.randomize, f) for f in type(rz.randomize).__dataclass_fields__}
            overrides["randomize"] = {**ranges, **dict.fromkeys(_CHECK_RANDOMIZATION_OFF)}
    check = {"task": None, "controller": None, "start": "reference", "frame_skip": 1,
             "max_episode_steps": n, **overrides}  # fmt: skip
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
    effort = np.mean(np.square(tau / rw.torque_scale), axis=1).reshape(steps, frame_skip)
    computed = float(np.sum(rw.position_weight + rw.orientation_weight
                            - rw.effort_weight * effort.mean(axis=1)))  # fmt: skip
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


def _score(result) -> dict:
    s = result.summary()
    return {
        "return": s["reward_mean"],
        "return_std": s["reward_std"],
        "rms_position_error_mm": s["rms_position_error_mm_mean"],
        "failures": s["failures"],
        "n_episodes": s["n_episodes"],
    }


def _learned_label(run, policy) -> str:
    """``<algo> (<run folder>)``, the folder relative to the working directory if inside it."""
    from pathlib import Path

    path = Path(run).resolve()
    try:
        path = path.relative_to(Path.cwd())
    except ValueError:
        pass
    return f"{policy.args.get('algo', 'ppo')} ({path.as_posix()})"


def headroom(env_ids=TASK_IDS, runs=(), *, n_episodes: int = 10, seed: int = 1000,
             check: bool = True) -> dict:  # fmt: skip
    """headroom.json's content: per task id (``tasks``), the perfect tracker (and, with
    ``check``, its feed-forward run in the env), every baseline of :func:`baseline_names`,
    the learned policies of ``runs`` (run folders) acting in that task, the best of each
    kind and the gaps; ``meta`` the settings. ``n_episodes`` seeded episodes from ``seed``
    per policy (:func:`agents.evaluation.evaluate`)."""
    from agents.policy import load_policy

    if isinstance(env_ids, str):
        env_ids = (env_ids,)
    if not env_ids:
        raise InvalidInputError("env_ids must name at least one registered task id")
    tasks = {env_id: (*task_kwargs(env_id), task_config(env_id)) for env_id in env_ids}
    policies = [(run, load_policy(run)) for run in runs]
    used = set()
    cache: dict = {}  # the ideal ids share their options: evaluate each setting once

    def score(policy, owner: str, config: EnvConfig) -> dict:
        key = json.dumps([owner, config_key(config)])
        if key not in cache:
            cache[key] = _score(evaluate(policy, config, n_episodes=n_episodes, seed=seed))
        return cache[key]

    out: dict = {}
    for env_id, (base, options, task) in tasks.items():
        perfect = perfect_tracker(env_id, n_episodes=n_episodes, seed=seed)
        entry: dict = {
            "base": base,
            "options": options,
            "perfect_tracker": {
                k: perfect[k]
                for k in (
                    "return",
                    "rms_position_error_mm",
                    "peak_torque_nm",
                    "torque_limit_nm",
                    "within_torque_limit",
                )
            },  # fmt: skip
        }
        if not math.isfinite(perfect["torque_limit_nm"]):  # JSON: null, no motor limit
            entry["perfect_tracker"]["torque_limit_nm"] = None
        key = json.dumps(["achievable", options], sort_keys=True, default=str)
        if key not in cache:
            selection = select_achievable(task)
            cache[key] = {**achievable_run(task, selection["gains"], n_episodes=n_episodes,
                                           seed=seed), "selection": selection}  # fmt: skip
        entry["achievable"] = cache[key]
        if check:
            # its own episode's torque (a realistic check env keeps nominal link lengths)
            entry["perfect_tracker"]["feed_forward_check"] = feed_forward_run(env_id, seed=seed)
        entry["baselines"] = {
            name: score(
                ZeroResidualPolicy(), "baseline", task.replace(action=ActionConfig(controller=name))
            )
            for name in baseline_names()
        }
        learned = {}
        for run, policy in policies:
            if not _trained_in(policy.config, task):
                continue  # each policy joins the task it was trained in, acting in its own config
            used.add(run)
            label = _learned_label(run, policy)
            learned[label] = score(policy, str(run), policy.config)
        entry["learned"] = learned
        entry.update(_gaps(entry))
        out[env_id] = entry
    return {
        "meta": {
            "n_episodes": n_episodes,
            "seed": seed,
            "baselines": list(baseline_names()),
            "runs": [str(r) for r in runs],
            "runs_in_no_task": [str(r) for r, _ in policies if r not in used],
            "definitions": {
                "return": "episode reward (sum over the agent steps), mean over the episodes",
                "rms_position_error_mm": "RMS ||(x, y) - (x_d, y_d)|| over the 1 ms samples [mm]",
                "perfect_tracker": "zero error of the true state; effort of tau_ID(t_k + dt/2) "
                "- d(t_k) along the reference, tau_ID the inverse dynamics of each episode's "
                "robot (on a realistic id its drawn plant, friction and payload; "
                "agents.headroom)",
                "gap_closed": "(best learned - best classical) / (perfect - best classical)",
                "achievable": "CTC + AFC on each episode's true masses, inertias and payload, "
                "on the measured signals (controllers.ctc_afc), gains selected on seeds "
                "500-504 (agents.headroom.select_achievable)",
                "gap_closed_achievable": "(best learned - best classical) / (achievable - "
                "best classical)",
            },
        },
        "tasks": out,
    }


def _trained_in(trained: EnvConfig, task: EnvConfig) -> bool:
    """Whether a run of configuration ``trained`` was trained in ``task``: the same
    configuration but for its action units (``residual_scale``, ``action_scale``: the
    policy's, none of the task's)."""
    units = trained.action.replace(residual_scale=None, action_scale=None)
    return trained.replace(action=units) == task


def _best(table: dict) -> str | None:
    """The entry with the highest mean return among those without failures (else any)."""
    if not table:
        return None
    clean = [n for n, s in table.items() if s["failures"] == 0] or list(table)
    return max(clean, key=lambda n: table[n]["return"])


def _gaps(entry: dict) -> dict:
    perfect = entry["perfect_tracker"]["return"]
    classical, learned = _best(entry["baselines"]), _best(entry["learned"])
    out: dict = {"best_classical": classical, "best_learned": learned}
    c_return = entry["baselines"][classical]["return"]
    out["headroom_over_classical"] = perfect - c_return
    if learned is not None:
        l_return = entry["learned"][learned]["return"]
        out["headroom_over_learned"] = perfect - l_return
        gap = perfect - c_return
        out["gap_closed"] = (l_return - c_return) / gap if gap > 0 else math.nan
        if "achievable" in entry:
            gap = entry["achievable"]["return"] - c_return
            out["gap_closed_achievable"] = (l_return - c_return) / gap if gap > 0 else math.nan
    return out


def _cell(s: dict | None) -> str:
    if s is None:
        return "— | —"
    fail = f" ({s['failures']}/{s['n_episodes']} failed)" if s.get("failures") else ""
    return f"{s['return']:.2f}{fail} | {s['rms_position_error_mm']:.3f}"


def headroom_markdown(data: dict) -> str:
    """headroom.json as Markdown: the summary per task, then every policy per task."""
    meta = data["meta"]
    lines = [
        "## Headroom of the reward",
        "",
        f"Return (episode reward, mean over {meta['n_episodes']} seeded episodes from seed "
        f"{meta['seed']}) and RMS position error [mm] at the 1 ms physics rate. Perfect "
        "tracker: zero error of the true state, the effort of the inverse-dynamics torque of "
        "each episode's robot (a realistic id: its drawn plant, friction and payload) along "
        "the reference minus the disturbance (agents/headroom.py). Achievable: CTC + AFC on "
        "each episode's true masses, inertias and payload, on the same measured signals as a "
        "policy (controllers/ctc_afc.py). Gap closed: (best learned - best classical) / "
        "(ceiling - best classical), against the perfect tracker and the achievable reference.",
        "",
        "| task | perfect tracker return | achievable return (RMS pos [mm]) | best classical "
        "| return | RMS pos [mm] | best learned | return | RMS pos [mm] | gap closed (perfect) "
        "| gap closed (achievable) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env_id, e in data["tasks"].items():
        c, lr = e["best_classical"], e["best_learned"]
        learned = e["learned"].get(lr) if lr else None
        gaps = [e.get("gap_closed"), e.get("gap_closed_achievable")]
        a = e.get("achievable")
        ach = "—" if a is None else f"{a['return']:.2f} ({a['rms_position_error_mm']:.3f})"
        lines.append(
            f"| {env_id} | {e['perfect_tracker']['return']:.2f} | {ach} | {c} "
            f"| {_cell(e['baselines'][c])} | {lr or '—'} | {_cell(learned)} | "
            + " | ".join("—" if g is None else f"{g:.1%}" for g in gaps)
            + " |"
        )
    for env_id, e in data["tasks"].items():
        p = e["perfect_tracker"]
        lines += ["", f"### {env_id}", "", "| policy | return | RMS pos [mm] |", "|---|---|---|"]
        lines.append(f"| {PERFECT} | {p['return']:.2f} | 0 |")
        a = e.get("achievable")
        if a is not None:
            lines.append(f"| achievable: CTC + AFC on the true model, omega_n, omega_f = "
                         f"{a['gains']} rad/s | {_cell(a)} |")  # fmt: skip
        for name, s in e["baselines"].items():
            lines.append(f"| {name} (zero residual on the built-in base) | {_cell(s)} |")
        for name, s in e["learned"].items():
            lines.append(f"| {name} | {_cell(s)} |")
        limit = p.get("torque_limit_nm") or math.inf
        lines += ["", f"Perfect tracker's peak torque {p['peak_torque_nm']:.1f} Nm"
                  + ("" if not math.isfinite(limit) else
                     f" (lowest motor limit of the episodes {limit:.1f} Nm: "
                     + ("within it" if p.get("within_torque_limit", True)
                        else "exceeds it, exact tracking is out of reach") + ")") + "."]  # fmt: skip
        ff = p.get("feed_forward_check")
        if ff is not None:
            lines += [
                "",
                f"Feed-forward check: the perfect tracker's torque driving the env from the "
                f"reference gives return {ff['return']:.2f} (computed "
                f"{ff['computed_return']:.2f}), "
                f"errors up to {1e6 * ff['max_position_error_m']:.2f} um and "
                f"{1e6 * ff['max_orientation_error_rad']:.2f} urad"
                + (f", ended early: {ff['termination_reason']}" if ff["termination_reason"]
                   else "") + ".",
            ]  # fmt: skip
    if meta["runs_in_no_task"]:
        lines += ["", f"Run folders acting in none of these tasks: {meta['runs_in_no_task']}"]
    return "\n".join(lines) + "\n"
