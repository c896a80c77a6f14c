"""The registered controllers (PID, AFC, AFCAIL and any law of :mod:`controllers.registry`)
as policies of the torque-action env.

A :class:`ScriptedPolicy` has stable-baselines3's ``predict(obs, state, episode_start,
deterministic)``, so ``stable_baselines3.common.evaluation.evaluate_policy`` scores it in
``RRR3Track-v0`` (``controller=None``) exactly as it scores a learned agent: same env, same
reward, same episodes.

It acts from the observation alone. The observation of ``RRR3Track-v0`` carries what the
controllers measure (its docstring's table): the joint errors (entries 0-2), joint rate
errors (3-5), Cartesian position errors (6-7), the measured joint acceleration (17-19) and
the torque applied in the last physics step (20-22), each divided by a documented scale;
the policy multiplies the scales back and calls a :mod:`controllers` object. Time comes
from the policy's own clock: ``frame_skip * dt`` per call, restarted at ``episode_start``
(the env's reference starts at t = 0 at every reset). From it the policy evaluates the
env's joint reference (:func:`rrr3_gym.closed_loop.joint_reference` of the env's robot and
trajectory: ``pose_d``, ``theta_d``, ``theta_dot_d``, ``theta_ddot_d``) and reconstructs
the absolute measurement from the errors of the observation: ``theta = theta_d - e``,
``theta_dot = theta_dot_d - e_dot`` and the platform ``pose = pose_d + (e_x, e_y, e_phi)``
(the pose errors are measured minus desired). A law that reads the absolute state
(computed torque's model ``M^(theta)``, ADRC's observer of ``theta``) then sees the robot's
state, to the round-off of the observation's scaling.

The controller then runs once per agent step, i.e. at ``1 / (frame_skip dt)`` (100 Hz by
default) with its torque held over the frame; at ``frame_skip=1`` it runs at every physics
step and reproduces the env's built-in base controller (``controller="afcail"`` with a
zero action) to round-off (``tests/test_scripted.py``). Torques beyond ``action_scale``
saturate (the action is clipped to [-1, 1]), for a scripted policy as for any agent.
"""

from __future__ import annotations

import numpy as np

from controllers import registry
from rrr3_gym.closed_loop import joint_reference
from rrr3_gym.envs import layout as FK
from rrr3_gym.errors import InvalidInputError

__all__ = ["ScriptedPolicy", "controllers"]


def controllers() -> tuple[str, ...]:
    """The controllers a scripted policy can run: every registered law."""
    return tuple(registry.names())


def _field(obs: np.ndarray, name: str) -> np.ndarray:
    where, scale = FK.OBS_SLICES[name]
    return obs[:, where] * scale


class ScriptedPolicy:
    """A controller of :mod:`controllers` acting in the torque-action ``RRR3Track-v0``.

    Args:
        controller: a registered law's name (``"pid"``, ``"afc"``, ``"afcail"``, ...).
        env: the env it will act in (a ``gym.make`` result, its ``unwrapped``, or the
            native vector env), with ``controller=None``; its ``frame_skip``, ``dt`` and
            ``action_scale`` set the policy's clock and the torque-to-action scaling.
        **options: the controller's parameters, the env's keywords for it (``pid_gains``,
            ``afc_config``, ``afcail_config``, ...; None: the paper's, as in the env).
        initial_inertia: IN at the start of each episode [kg m^2], (3,) (AFC, AFCAIL).

    ``predict`` accepts one observation ``(obs_dim,)`` or a batch ``(n_envs, obs_dim)``;
    the controller keeps state per env, and ``episode_start`` (bool per env) restarts an
    env's controller and clock (SB3's ``evaluate_policy`` passes it).
    """

    def __init__(self, controller: str, env, *, initial_inertia=None, **options) -> None:
        names = controllers()
        if controller not in names:
            raise InvalidInputError(f"controller must be one of {list(names)}, got {controller!r}")
        spec = registry.get(controller)
        core = getattr(getattr(env, "unwrapped", env), "core", None)
        if core is None:
            raise InvalidInputError(
                f"env must be an RRR3Track-v0 environment, got {type(env).__name__}"
            )
        if core.controller is not None:
            raise InvalidInputError(
                "a scripted policy acts in the torque-action env (controller=None); this env "
                f"already runs the base controller {core.controller!r}"
            )
        # no silent options: each is checked here, not at the first predict
        inertia_laws = [m for m in names if registry.get(m).has_inertia]
        for name, value in (*options.items(), ("initial_inertia", initial_inertia)):
            users = (
                inertia_laws if name == "initial_inertia"
                else [m for m in names if name in registry.get(m).options]
            )  # fmt: skip
            if not users:
                raise TypeError(f"unexpected keyword argument {name!r}")
            if value is not None and controller not in users:
                raise InvalidInputError(
                    f"{name} is only used by {users}, got controller={controller!r}"
                )
        values = {}
        for name, cls in spec.options.items():
            value = options.get(name)
            if value is not None and not isinstance(value, cls):
                raise TypeError(
                    f"{name} must be a {cls.__name__} or None, got {type(value).__name__}"
                )
            values[name] = cls() if value is None else value
        config = spec.env_config(**values)
        inertia = None
        if initial_inertia is not None:
            try:
                inertia = np.asarray(initial_inertia, dtype=np.float64)
            except (TypeError, ValueError):
                inertia = None
            if (
                inertia is None
                or inertia.shape != (3,)
                or not np.all(np.isfinite(inertia))
                or np.any(inertia <= 0.0)
            ):
                raise InvalidInputError(
                    f"initial_inertia must be 3 positive finite values [kg m^2], "
                    f"got {initial_inertia!r}"
                )
        self.controller = controller
        self.frame_skip = core.frame_skip
        self.dt = core.dt
        self.action_scale = core.action_scale
        self.period = core.frame_skip * core.dt  # [s] between calls
        self._params, self._trajectory = core.params, core.trajectory  # the env's reference
        if initial_inertia is not None:
            self._make = lambda n: spec.make_controller(
                config, num_robots=n, initial_inertia=inertia
            )
        else:
            self._make = lambda n: spec.make_controller(config, num_robots=n)
        self._ctrl = None
        self._steps = None
        self.saturated = 0
        """Number of (env, step) calls whose torque exceeded ``action_scale`` (clipped)."""

    @property
    def controller_object(self):
        """The :mod:`controllers` object (None before the first ``predict``)."""
        return self._ctrl

    def reset(self) -> None:
        """Forget every env's state (the next ``predict`` starts new episodes)."""
        self._ctrl = None
        self._steps = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Actions for ``observation`` (SB3's signature; ``state`` and ``deterministic``
        are unused: the policy is deterministic and has no recurrent state). Returns
        ``(actions, None)``, float64 in [-1, 1]."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        if obs.ndim != 2 or obs.shape[1] != FK.OBS_BASE_SIZE:
            raise InvalidInputError(
                f"observation must have shape ({FK.OBS_BASE_SIZE},) or (n_envs, "
                f"{FK.OBS_BASE_SIZE}) (the torque-action env's), got {np.shape(observation)}"
            )
        if not np.all(np.isfinite(obs)):
            raise InvalidInputError(f"observation must be finite, got {obs.tolist()}")
        n = obs.shape[0]
        if episode_start is not None and np.shape(episode_start) not in ((), (n,)):
            raise InvalidInputError(
                f"episode_start must be a bool or shape ({n},) (one per env), "
                f"got shape {np.shape(episode_start)}"
            )
        if self._ctrl is None or self._ctrl.num_robots != n:
            self._ctrl = self._make(n)
            self._steps = np.zeros(n, dtype=np.int64)
            starting = np.ones(n, dtype=bool)
        elif episode_start is None:
            starting = np.zeros(n, dtype=bool)
        else:
            starting = np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))
        if np.any(starting):
            self._ctrl.reset(starting)
            self._steps[starting] = 0
        t = self._steps * self.period
        pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(
            self._params, self._trajectory, t
        )
        ep = _field(obs, "position_error_xy")
        pose = pose_d + np.column_stack([ep, _field(obs, "orientation_error")])
        tau = self._ctrl(
            t, theta_d - _field(obs, "joint_error"),
            theta_dot_d - _field(obs, "joint_rate_error"),
            _field(obs, "measured_acceleration"), _field(obs, "applied_torque"),
            theta_d, theta_dot_d, theta_ddot_d,
            position_error=np.sqrt(ep[:, 0] ** 2 + ep[:, 1] ** 2), pose=pose,
        )  # fmt: skip
        self._steps += 1
        action = tau / self.action_scale
        self.saturated += int(np.count_nonzero(np.any(np.abs(action) > 1.0, axis=1)))
        action = np.clip(action, -1.0, 1.0)
        return (action[0] if single else action), None
