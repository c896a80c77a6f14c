"""The plant part of :class:`~rrr3_gym.envs.core.TrackingCore`: the simulated robots (the
:class:`~rrr3_gym.plant.Plant` every front end shares) and their draw per episode.

The nominal robot (what the controllers' reference uses), its resolved realism, and the
per-robot rows the frame kernel's RK4 reads: a robot drawn per episode (``pk_all``, one
packed :class:`~rrr3_gym.params.RRR3Params` per robot) and the plant extras (``X``: friction
and payload). Ideal, both are empty and the kernel runs the nominal plant of every robot.
"""

from __future__ import annotations

import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym import realism as _realism
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs.configs import RobotConfig
from rrr3_gym.errors import InvalidParameterError
from rrr3_gym.plant import Plant
from rrr3_gym.simulator import status_reason

__all__ = ["PlantPart"]


class PlantPart(Plant):
    """The :class:`~rrr3_gym.plant.Plant` of ``num_envs`` robots of ``robot`` (a
    :class:`RobotConfig`) at the physics step ``dt`` [s], with the episode's draw: a robot
    per lane (``K.PLANT_PER_LANE``) when the realism randomizes, the extras rows
    (``K.PLANT_EXTRAS``) with friction, a payload or a drawn payload."""

    def __init__(self, robot: RobotConfig, num_envs: int, dt: float) -> None:
        self.realism = rz = robot.realism
        ra = rz.randomize
        scale = ra.friction_scale if ra is not None else None
        super().__init__(
            robot.params, num_envs, dt, friction=rz.friction, payload=rz.payload,
            per_robot=ra is not None, extras=ra is not None and ra.payload_mass is not None,
            friction_factor=1.0 if scale is None else scale[1],
        )  # fmt: skip
        # each robot's episode: its plant and its concrete realism (the draw of its reset)
        self.episode_params: list = [self.params] * num_envs
        self.episode_realism: list = [rz if ra is None else None] * num_envs

    def draw(self, rng, start: np.ndarray) -> tuple:
        """One robot's episode (nothing is changed here): its RRR3Params and concrete
        Realism (:meth:`Randomization.draw` from ``rng``), its start state (``start``, the
        nominal one, with the pose the drawn robot assembles at), its packed params and its
        plant extras (None without)."""
        rz = self.realism
        plant, ep = self.params, rz
        if rz.randomize is not None:
            plant, ep = rz.randomize.draw(rng, self.params, rz, self.dt)
        start = start.copy()
        pk = plant.packed()
        if plant is not self.params:
            # the same motor angles assemble the drawn robot at a (slightly) different pose
            theta0 = start[FK.P_TH : FK.P_TH + 3].copy()
            guess = start[FK.P_POSE : FK.P_POSE + 3].copy()
            pose = np.empty(3)
            code = K.fk_newton(pk, theta0, guess, pose, K.FK_MAX_JUMP)
            if code != K.STATUS_OK:
                raise InvalidParameterError(
                    f"randomize: the drawn robot cannot be assembled at the start angles "
                    f"{theta0.tolist()} ({status_reason(code)}); narrow link_length_scale"
                )
            start[FK.P_POSE : FK.P_POSE + 3] = pose
        extras = _realism.plant_extras(ep.friction, ep.payload) if self.X.shape[0] else None
        return plant, ep, pk, start, extras

    def commit(self, i: int, plant, ep, pk, extras) -> None:
        """Robot ``i`` runs the episode of :meth:`draw`."""
        self.episode_params[i], self.episode_realism[i] = plant, ep
        self.set_robot(i, pk, extras)
