"""The signal-chain part of :class:`~rrr3_gym.envs.core.TrackingCore`: sensors and actuators
between the plant and the law (:mod:`rrr3_gym._sensing` evaluates them in the kernel).

It runs when the controllers cannot see the true signals: non-ideal sensors or actuators,
or a robot drawn per episode (its link lengths differ from the nominal FK's). Per robot a
configuration row (its noise, bias, bandwidth, latencies, torque limit, lag and noise key)
and a state row (filters, latency rings, the drive's torque).
"""

from __future__ import annotations

import numpy as np

from rrr3_gym import _noise, _sensing

__all__ = ["SignalChain"]


class SignalChain:
    """The sensors and actuators of ``num_envs`` robots of the resolved ``realism`` at the
    physics step ``dt`` [s]; ``active`` False: the law sees the true signals (empty rows)."""

    def __init__(self, realism, num_envs: int, dt: float) -> None:
        self.dt = dt
        self.active = not (
            realism.sensors.is_ideal and realism.actuators.is_ideal and realism.randomize is None
        )
        size = num_envs if self.active else 0
        self.cfg = np.zeros((size, _sensing.CONFIG_SIZE))
        self.state = np.zeros((size, _sensing.STATE_SIZE))

    def draw(self, rng, episode):
        """The configuration row of one robot's episode (its concrete Realism), the noise
        key drawn from ``rng`` (the last draw of a reset); None when inactive."""
        if not self.active:
            return None
        return _sensing.config_row(episode.sensors, episode.actuators, self.dt,
                                   _noise.episode_key(rng))  # fmt: skip

    def commit(self, i: int, cfg, torque0: np.ndarray) -> None:
        """Robot ``i`` starts with the row ``cfg``, its drive at ``torque0`` (3,) [Nm]."""
        if cfg is not None:
            self.cfg[i] = cfg
            _sensing.reset_state(cfg, self.state[i], torque0)
