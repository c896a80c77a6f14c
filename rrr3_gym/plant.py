"""The plant: N simulated robots as the compiled kernels step them, one front end for every
caller (the :class:`~rrr3_gym.simulator.Simulator`, the env's
:class:`~rrr3_gym.envs.plant.PlantPart`, and through the env :func:`run_closed_loop`).

A :class:`Plant` holds what the lanes kernels read (:mod:`rrr3_gym._kernels`): the packed
parameters ``pk`` of the nominal robot, per-robot rows ``pk_all`` when the robots differ,
the plant extras ``X`` (friction, payload; :func:`~rrr3_gym.realism.plant_extras`) and the
kernel's plant switches ``flags`` derived from them, each built and checked once here.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numba
import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym._validate import MAX_SIMULATOR_DT, check_dt, is_int
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.params import RRR3Params
from rrr3_gym.realism import Friction, Payload, check_friction_stiffness, plant_extras

__all__ = ["Plant"]


def _per_robot(name: str, value, cls, n: int) -> list:
    """``value`` (None, a ``cls``, a dict of its fields, or a sequence of n of them) as a
    list of n ``cls``."""
    if value is None or isinstance(value, (cls, dict)):
        return [cls.make(value)] * n
    if isinstance(value, Sequence) and len(value) == n:
        return [cls.make(v) for v in value]
    raise InvalidInputError(
        f"{name} must be None, a {cls.__name__}, a dict of its fields or a sequence of "
        f"num_robots={n} of them, got {value!r}"
    )


class Plant:
    """The plant of ``num_robots`` robots at the physics step ``dt`` [s] (RK4 of Eq. 5).

    Args:
        params: an :class:`RRR3Params` shared by every robot, or a sequence of
            ``num_robots`` of them (one per robot).
        num_robots: N >= 1.
        dt: the physics step [s], in (0, 0.1] (a caller may bound it tighter).
        friction, payload: None (none), a :class:`~rrr3_gym.realism.Friction` /
            :class:`~rrr3_gym.realism.Payload` or a dict of its fields (every robot), or a
            sequence of N of them. Each robot's friction must be stable for RK4 at ``dt``
            (:func:`~rrr3_gym.realism.check_friction_stiffness`), scaled by
            ``friction_factor`` (the largest factor a randomization draws).
        per_robot: keep per-robot parameter rows even for shared ``params`` (a robot drawn
            per episode is written into them by :meth:`set_robot`).
        extras: keep the extras rows even without friction and payload (a payload drawn
            per episode).

    Attributes: ``params`` (the RRR3Params, or the list of them), ``pk`` (NPK,) the first
    robot's packed parameters, ``pk_all`` (N, NPK) every robot's or (0, NPK), ``X`` (N, NX)
    or (0, NX), ``flags`` (``K.PLANT_PER_LANE`` | ``K.PLANT_EXTRAS``; 0: every robot the
    nominal one, no extras), ``friction`` and ``payload`` (lists of N).
    """

    def __init__(
        self,
        params: RRR3Params | Sequence[RRR3Params],
        num_robots: int,
        dt: float,
        *,
        friction=None,
        payload=None,
        per_robot: bool = False,
        extras: bool = False,
        friction_factor: float = 1.0,
    ) -> None:
        if not is_int(num_robots) or num_robots < 1:
            raise InvalidInputError(f"num_robots must be a positive int, got {num_robots!r}")
        check_dt(dt, upper=MAX_SIMULATOR_DT)
        for name, flag in (("per_robot", per_robot), ("extras", extras)):
            if not isinstance(flag, bool):
                raise InvalidInputError(f"{name} must be a bool, got {flag!r}")
        n = self.num_robots = int(num_robots)
        self.dt = float(dt)
        if isinstance(params, RRR3Params):
            self.params = params
            self.pk = params.packed()
            self.pk_all = np.tile(self.pk, (n, 1)) if per_robot else np.zeros((0, K.NPK))
        else:
            plist = list(params) if isinstance(params, Sequence) else None
            if (
                plist is None
                or len(plist) != n
                or not all(isinstance(q, RRR3Params) for q in plist)
            ):
                got = (
                    f"{type(params).__name__} of length {len(plist)}"
                    if plist is not None
                    else repr(params)
                )
                raise InvalidInputError(
                    f"params must be an RRR3Params or a sequence of num_robots={n} "
                    f"RRR3Params, got {got}"
                )  # fmt: skip
            self.params = plist
            self.pk_all = np.ascontiguousarray(np.stack([q.packed() for q in plist]))
            self.pk = self.pk_all[0].copy()
        self.friction = _per_robot("friction", friction, Friction, n)
        self.payload = _per_robot("payload", payload, Payload, n)
        for f in self.friction:
            check_friction_stiffness(f, self.dt, friction_factor)
        none = all(f.is_zero for f in self.friction) and all(p.is_zero for p in self.payload)
        if none and not extras:
            self.X = np.zeros((0, K.NX))
        else:
            rows = [plant_extras(f, p) for f, p in zip(self.friction, self.payload)]
            self.X = np.ascontiguousarray(np.stack(rows))
        self.flags = (K.PLANT_PER_LANE if self.pk_all.shape[0] else 0) | (
            K.PLANT_EXTRAS if self.X.shape[0] else 0
        )
        # what the batch kernels take: (NPK,) shared or (N, NPK) per robot (set_robot
        # writes into these arrays, so the choice holds for the plant's life)
        self._kernel_pk = self.pk_all if self.pk_all.shape[0] else self.pk

    def pk_of(self, i: int) -> np.ndarray:
        """Robot i's packed parameters (NPK,)."""
        return self.pk_all[i] if self.pk_all.shape[0] else self.pk

    def set_robot(self, i: int, pk: np.ndarray | None, extras: np.ndarray | None) -> None:
        """Robot i's own packed parameters and plant extras (None: kept)."""
        if pk is not None and self.pk_all.shape[0]:
            self.pk_all[i] = pk
        if extras is not None and self.X.shape[0]:
            self.X[i] = extras

    def stepper(self, parallel: bool):
        """The RK4 step of this plant as ``step(th, thd, pose, tau, dt, n_steps, status, t)``:
        ``n_steps`` steps of ``dt`` (give the plant's) of the robots whose ``status`` is OK, in
        place (th, thd, pose, tau (N, 3) [rad, rad/s, m/rad, Nm; tau held], status (N,)
        int64, t (N,) [s]), returning how many failed. Bound once, the kernel called with no
        Python frame in between (for one robot the call is the cost); ``parallel``: over the
        numba threads (each robot's result is bitwise the same)."""
        pk, X = self._kernel_pk, self.X
        if parallel:
            chunks = 4 * numba.get_num_threads()
            return lambda *state: K.rk4_plant_batch_parallel(pk, X, *state, chunks)
        if not X.shape[0]:  # the same _rk4_span with no extras, one argument fewer to dispatch
            return functools.partial(K.rk4_batch, pk)
        return functools.partial(K.rk4_plant_batch, pk, X)

    def acceleration(self, th, thd, pose, tau, t, out, status) -> None:
        """theta_ddot (N, 3) [rad/s^2] into ``out`` at the states under ``tau`` [Nm], the
        payload on for t >= its pick-up time; each robot's kernel status into ``status``."""
        if self.X.shape[0]:
            K.accel_plant_batch(self._kernel_pk, self.X, th, thd, pose, tau, t, out, status)
        else:
            K.accel_batch(self._kernel_pk, th, thd, pose, tau, out, status)
