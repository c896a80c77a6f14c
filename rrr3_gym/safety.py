"""Safe-RL conventions: the two wrappers between Gymnasium's 5-tuple step with the cost in
``info["cost"]`` (what every rrr3_gym env with constraints returns) and Safety-Gymnasium's
6-tuple ``(obs, reward, cost, terminated, truncated, info)``, behaving as Safety-Gymnasium's
pair (``safety_gymnasium.wrappers.Gymnasium2SafetyGymnasium`` /
``SafetyGymnasium2Gymnasium``), errors included, without depending on it.

```python
env = Gymnasium2SafetyGymnasium(gym.make("RRR3TrackAFCAILSafe-v0"))
obs, reward, cost, terminated, truncated, info = env.step(action)
```

The constraints themselves: :class:`rrr3_gym.envs.configs.Constraints`; the terms:
:mod:`rrr3_gym.envs.terms`; the registered safe ids: :data:`rrr3_gym.SAFE_TASKS`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import logger

from rrr3_gym.errors import InvalidInputError

__all__ = ["Gymnasium2SafetyGymnasium", "SafetyGymnasium2Gymnasium", "SafetyFilter"]


class Gymnasium2SafetyGymnasium(gym.Wrapper):
    """A Gymnasium env whose ``info`` carries ``"cost"`` as a Safety-Gymnasium env: ``step``
    returns ``(obs, reward, cost, terminated, truncated, info)`` with ``cost =
    info["cost"]``. An env without ``info["cost"]`` (e.g. an id without constraints)
    raises ValueError at its first step."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        try:
            cost = info["cost"]
        except KeyError as ex:
            raise ValueError(
                "The info dict does not contain a cost which is required by Safety-Gymnasium "
                "(make the env with constraints, e.g. an id of rrr3_gym.SAFE_TASKS)."
            ) from ex
        return obs, reward, cost, terminated, truncated, info


class SafetyGymnasium2Gymnasium(gym.Wrapper):
    """A Safety-Gymnasium env (6-tuple step) as a Gymnasium env: ``step`` returns
    ``(obs, reward, terminated, truncated, info)`` with the cost put into ``info["cost"]``
    (a warning if ``info`` already has one: it is overwritten)."""

    def step(self, action):
        obs, reward, cost, terminated, truncated, info = super().step(action)
        if "cost" in info:
            logger.warn(
                "The info dict already contains a cost. Overwriting it may cause unexpected "
                "behavior."
            )
        info["cost"] = cost
        return obs, reward, terminated, truncated, info


class SafetyFilter:
    """A classical safe baseline: a base law behind a safety filter (the Controller contract
    of :mod:`controllers`, so ``gym.make("RRR3Track-v0", controller=SafetyFilter(...))``).

    At each physics step, from the base law's torque tau_b [Nm] and the measured joint rates
    theta_dot [rad/s]:

    1. a speed governor: joint j faster than ``speed_fraction * speed_limit`` =: w_s gets a
       braking torque ``-speed_gain * (theta_dot_j - sign(theta_dot_j) w_s)`` (a viscous
       brake acting only above w_s, so the limit is approached with a damping that grows
       with the excess);
    2. a projection onto the torque box: ``clip(tau, -t_max, t_max)`` with
       ``t_max = torque_fraction * torque_limit`` (the Euclidean projection onto
       {|tau_j| <= t_max}, per joint).

    The AFC-type laws read the applied torque back (Eq. 10: tau_d* = tau - IN theta_ddot),
    so the filtered torque is what they see and their disturbance estimate stays
    consistent. ``base`` is any Controller-contract object (e.g. ``controllers.AFCAIL``),
    ``num_robots`` is its. Limits [Nm], [rad/s]; gains [Nm s/rad]."""

    def __init__(self, base, *, torque_limit: float, speed_limit: float,
                 torque_fraction: float = 0.99, speed_fraction: float = 0.9,
                 speed_gain: float = 40.0):  # fmt: skip
        from controllers._base import check_positive_finite

        if not callable(base) or not hasattr(base, "reset"):
            raise InvalidInputError(
                f"base must be a controller object (the Controller contract), got "
                f"{type(base).__name__}"
            )
        self.base = base
        self.num_robots = getattr(base, "num_robots", None)
        self.torque_limit = check_positive_finite("torque_limit", torque_limit, "Nm")
        self.speed_limit = check_positive_finite("speed_limit", speed_limit, "rad/s")
        for name, value in (("torque_fraction", torque_fraction),
                            ("speed_fraction", speed_fraction)):  # fmt: skip
            v = check_positive_finite(name, value, "-")
            if v > 1.0:
                raise InvalidInputError(f"{name} must be in (0, 1], got {value!r}")
        self.torque_fraction, self.speed_fraction = float(torque_fraction), float(speed_fraction)
        self.speed_gain = check_positive_finite("speed_gain", speed_gain, "Nm s/rad",
                                                allow_zero=True)  # fmt: skip
        self.interventions = 0
        """Physics steps (robots x steps) in which the filter changed the base's torque."""

    def reset(self, mask=None) -> None:
        self.base.reset(mask)

    def diagnostics(self) -> dict:
        return {**self.base.diagnostics(), "interventions": self.interventions}

    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
                 theta_ddot_d, *, position_error=None, pose=None) -> np.ndarray:  # fmt: skip
        kw = {"pose": pose}
        if getattr(self.base, "needs_position_error", False) or position_error is not None:
            kw["position_error"] = position_error
        tau_b = np.asarray(self.base(t, theta, theta_dot, theta_ddot, tau, theta_d,
                                     theta_dot_d, theta_ddot_d, **kw), dtype=np.float64)  # fmt: skip
        rate = np.asarray(theta_dot, dtype=np.float64)
        w_s = self.speed_fraction * self.speed_limit
        excess = np.sign(rate) * np.maximum(np.abs(rate) - w_s, 0.0)
        t_max = self.torque_fraction * self.torque_limit
        out = np.clip(tau_b - self.speed_gain * excess, -t_max, t_max)
        self.interventions += int(np.count_nonzero(np.any(out != tau_b, axis=-1)))
        return out
