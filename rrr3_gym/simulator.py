"""Fixed-step RK4 simulator of one robot or a batch of robots (paper Section 2.3).

The state is the active joint angles and rates (theta, theta_dot); the platform pose is
re-solved by Newton's method at every RK4 stage from a first-order prediction, so the
assembly mode is tracked continuously and the loop closures never drift. A step that would
leave the tracked assembly mode, reach a singularity or diverge raises a typed
:class:`~rrr3_gym.errors.PhysicsError` (or, with ``on_failure="flag"``, freezes that robot
and records the reason in :attr:`Simulator.status`) -- never a silent jump.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym._validate import as_batch, is_int
from rrr3_gym.errors import (
    AssemblyModeError,
    DivergenceError,
    InvalidInputError,
    PhysicsError,
    SingularityError,
    UnreachablePoseError,
)
from rrr3_gym.params import RRR3Params
from rrr3_gym.plant import Plant

__all__ = ["Simulator", "STATUS_ERRORS", "status_reason"]

# Kernel status code -> exception type (its ``reason`` is the env's termination reason).
STATUS_ERRORS: dict[int, type[PhysicsError]] = {
    K.STATUS_UNREACHABLE: UnreachablePoseError,
    K.STATUS_SINGULAR: SingularityError,
    K.STATUS_ASSEMBLY: AssemblyModeError,
    K.STATUS_DIVERGED: DivergenceError,
}


def status_reason(code: int) -> str | None:
    """The short reason tag of a kernel status code (None for OK)."""
    if code == K.STATUS_OK:
        return None
    if code not in STATUS_ERRORS:
        raise InvalidInputError(
            f"code must be a kernel status code, one of {[K.STATUS_OK, *STATUS_ERRORS]}, "
            f"got {code!r}"
        )
    return STATUS_ERRORS[int(code)].reason


class Simulator:
    """RK4 integration of Eq. 5 at a fixed step ``dt`` [s] (default 1 ms, the paper's rate).

    Args:
        params: an :class:`RRR3Params`, or a sequence of ``num_robots`` of them (one robot
            per entry, e.g. randomised masses).
        num_robots: ``None`` for one robot with (3,) arrays, or N for (N, 3) arrays.
        dt: integration step [s].
        on_failure: ``"raise"`` (default) raises the typed error of the first failing robot;
            ``"flag"`` records it in :attr:`status` and freezes that robot until reset.
        parallel: split the robots over numba threads (results are identical: robots are
            independent). ``None`` (default): only for batches of at least 64 robots.
        friction: joint friction in the plant (:class:`~rrr3_gym.realism.Friction`, a dict
            of its fields, or a sequence of ``num_robots`` of them), evaluated at every RK4
            stage. ``None``: none.
        payload: an extra body on the platform (:class:`~rrr3_gym.realism.Payload`, a dict,
            or a sequence of ``num_robots``), on from its time ``at`` (since the robot's last
            reset). ``None``: none.

    Without friction and payload the step is the plain NOC RK4 (bitwise as before these
    options existed); per-robot params run in the SIMD lanes with each lane's own rows.

    The torque passed to :meth:`step` is the total joint torque [Nm] (control plus
    disturbance), held constant over the step (zero-order hold).
    """

    def __init__(
        self,
        params: RRR3Params | Sequence[RRR3Params] | None = None,
        num_robots: int | None = None,
        dt: float = 1e-3,
        on_failure: str = "raise",
        parallel: bool | None = None,
        *,
        friction=None,
        payload=None,
    ) -> None:
        if num_robots is not None and (not is_int(num_robots) or num_robots < 1):
            raise InvalidInputError(
                f"num_robots must be None or a positive int, got {num_robots!r}"
            )
        # dt: checked by the Plant below (the same check and message), before any use
        if on_failure not in ("raise", "flag"):
            raise InvalidInputError(f"on_failure must be 'raise' or 'flag', got {on_failure!r}")
        self.batched = num_robots is not None
        self.num_robots = int(num_robots) if self.batched else 1
        self.plant = Plant(RRR3Params() if params is None else params, self.num_robots, dt,
                           friction=friction, payload=payload)  # fmt: skip
        self.on_failure = on_failure
        if parallel not in (None, True, False):
            raise InvalidInputError(f"parallel must be None, True or False, got {parallel!r}")
        self._rk4 = self.plant.stepper(self.num_robots >= 64 if parallel is None else parallel)
        n = self.num_robots
        self._theta = np.zeros((n, 3))
        self._theta_dot = np.zeros((n, 3))
        self._pose = np.zeros((n, 3))
        self._t = np.zeros(n)
        self.status = np.full(n, -1, dtype=np.int64)  # -1: not reset yet
        self._ready = False
        self._any_failed = False

    # ------------------------------------------------------------------ state
    # the plant's, read from it (one copy of each)
    params = property(lambda self: self.plant.params, doc="The RRR3Params, or the list of them.")
    friction = property(lambda self: self.plant.friction, doc="Each robot's Friction (list).")
    payload = property(lambda self: self.plant.payload, doc="Each robot's Payload (list).")
    dt = property(lambda self: self.plant.dt, doc="The integration step [s].")

    def _view(self, arr):
        return arr if self.batched else arr[0]

    @property
    def theta(self) -> np.ndarray:
        """Active joint angles [rad], (3,) or (N, 3) (a copy)."""
        return self._view(self._theta).copy()

    @property
    def theta_dot(self) -> np.ndarray:
        """Active joint rates [rad/s]."""
        return self._view(self._theta_dot).copy()

    @property
    def pose(self) -> np.ndarray:
        """Platform pose (x [m], y [m], phi [rad])."""
        return self._view(self._pose).copy()

    @property
    def t(self):
        """Simulated time [s] since the last reset (float, or (N,) when batched)."""
        return self._t.copy() if self.batched else float(self._t[0])

    @property
    def failed(self) -> np.ndarray:
        """(N,) bool: robots frozen by a physics failure (``on_failure="flag"``)."""
        return self.status > 0

    def params_of(self, i: int) -> RRR3Params:
        return self.params if isinstance(self.params, RRR3Params) else self.params[i]

    def reset(self, theta=None, theta_dot=None, pose=None, mask=None) -> None:
        """Set the state of all robots (or those where ``mask`` (N,) is True) at t = 0.

        Give ``pose`` (IK chooses theta on the params' branches), or ``theta`` and a
        ``pose`` of the same assembly (polished to machine precision; an inconsistent pair
        raises AssemblyModeError). ``theta_dot`` defaults to rest."""
        from rrr3_gym.kinematics import inverse_kinematics

        idx = self._mask_indices(mask)
        if pose is None:
            raise InvalidInputError("reset needs pose (and optionally theta of the same assembly)")
        ps = self._per_robot("pose", pose, idx)
        thd = (
            np.zeros((len(idx), 3))
            if theta_dot is None
            else self._per_robot("theta_dot", theta_dot, idx)
        )
        if theta is None and isinstance(self.params, RRR3Params):
            th = inverse_kinematics(self.params, ps)  # one batched call for shared params
        elif theta is None:
            th = np.stack([inverse_kinematics(self.params_of(i), ps[k]) for k, i in enumerate(idx)])
        else:
            th = self._per_robot("theta", theta, idx)
        for k, i in enumerate(idx):
            out = np.empty(3)
            code = K.fk_newton(self.plant.pk_of(i), th[k], ps[k], out, 1e-6)
            if code != K.STATUS_OK:
                raise AssemblyModeError(
                    f"pose {ps[k].tolist()} does not close the loops for theta {th[k].tolist()} "
                    f"(robot {i}); give a pose of the same assembly mode"
                )
            self._theta[i] = th[k]
            self._theta_dot[i] = thd[k]
            self._pose[i] = out
        self._t[idx] = 0.0
        self.status[idx] = K.STATUS_OK
        self._ready = bool(self.status.min() >= 0)
        self._any_failed = bool(np.any(self.status > 0))

    def _mask_indices(self, mask) -> np.ndarray:
        if mask is None:
            return np.arange(self.num_robots)
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != (self.num_robots,):
            raise InvalidInputError(
                f"mask must be a bool array of shape ({self.num_robots},), got {m.dtype} {m.shape}"
            )
        return np.flatnonzero(m)

    def _per_robot(self, name, value, idx) -> np.ndarray:
        arr, batch = as_batch(name, value, (3,))
        if batch == ():
            return np.repeat(arr, len(idx), axis=0)
        if not self.batched or batch != (self.num_robots,):
            expected = f"(3,) or ({self.num_robots}, 3)" if self.batched else "(3,)"
            raise InvalidInputError(f"{name} must have shape {expected}, got {batch + (3,)}")
        return arr[idx]

    # ------------------------------------------------------------------ dynamics
    def _torque_arg(self, tau) -> np.ndarray:
        shape = (self.num_robots, 3) if self.batched else (3,)
        try:
            arr = np.asarray(tau, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"tau must be a float array of shape {shape} [Nm], got {tau!r}"
            ) from exc
        if arr.shape != shape:
            if self.batched and arr.shape == (3,):
                arr = np.broadcast_to(arr, shape)
            else:
                raise InvalidInputError(f"tau must have shape {shape} [Nm], got {arr.shape}")
        if not np.isfinite(arr).all():
            raise InvalidInputError(f"tau must be finite [Nm], got {arr.tolist()}")
        return np.ascontiguousarray(arr.reshape(self.num_robots, 3))

    def step(self, tau, n_steps: int = 1) -> None:
        """Advance ``n_steps`` RK4 steps of ``dt`` under the joint torque ``tau`` [Nm]
        ((3,) or (N, 3)), held constant. Raises the robot's PhysicsError (or flags it)."""
        if not self._ready:
            raise InvalidInputError("Simulator.step called before reset()")
        if not is_int(n_steps) or n_steps < 1:
            raise InvalidInputError(f"n_steps must be a positive int, got {n_steps!r}")
        if self.on_failure == "raise" and self._any_failed:
            # a failed robot is frozen: stepping on would silently leave it behind
            i = int(np.argmax(self.status > 0))
            raise InvalidInputError(
                f"step after a physics failure ({status_reason(self.status[i])}"
                + (f" of robot {i}" if self.batched else "")
                + f" at t={self._t[i]:.4f} s): reset() first, or use on_failure='flag'"
            )
        tq = self._torque_arg(tau)
        if self._rk4(self._theta, self._theta_dot, self._pose, tq, self.plant.dt, n_steps,
                     self.status, self._t):  # fmt: skip
            self._any_failed = True  # a flag, not a scan of status: this is the hot path
            self._raise_new_failures()

    def _raise_new_failures(self) -> None:
        new = np.flatnonzero(self.status > 0)
        if self.on_failure == "raise":
            i = int(new[0])
            code = int(self.status[i])
            where = f"robot {i} " if self.batched else ""
            raise STATUS_ERRORS[code](
                f"{where}at t={self._t[i]:.4f} s, theta={self._theta[i].tolist()}, "
                f"pose={self._pose[i].tolist()}: "
                + {
                    K.STATUS_SINGULAR: "the configuration is singular (Jacobian measure below "
                    f"{K.PARALLEL_SINGULAR_TOL:g})",
                    K.STATUS_ASSEMBLY: "forward kinematics left the tracked assembly mode",
                    K.STATUS_DIVERGED: f"the joint rates diverged (> {K.MAX_JOINT_RATE:g} rad/s or non-finite)",
                    K.STATUS_UNREACHABLE: "a leg cannot reach its platform joint",
                }[code]
            )

    def acceleration(self, tau) -> np.ndarray:
        """theta_ddot [rad/s^2] at the current state under joint torque ``tau`` [Nm]
        (what an accelerometer measures; used by AFC, Eq. 11), friction and payload of the
        plant included.

        A robot whose acceleration cannot be computed (a singular configuration, a
        non-finite result) fails as in :meth:`step`: the typed error is raised, or with
        ``on_failure="flag"`` it is flagged and frozen. A frozen robot's acceleration is 0."""
        if not self._ready:
            raise InvalidInputError("Simulator.acceleration called before reset()")
        tq = self._torque_arg(tau)
        out = np.zeros((self.num_robots, 3))
        status = np.zeros(self.num_robots, dtype=np.int64)
        self.plant.acceleration(self._theta, self._theta_dot, self._pose, tq, self._t, out, status)
        running = self.status == K.STATUS_OK
        new = running & (status != K.STATUS_OK)
        if np.any(new):
            self.status[new] = status[new]
            self._any_failed = True
            self._raise_new_failures()
        out[~(self.status == K.STATUS_OK)] = 0.0
        return self._view(out)

    def pose_rate(self) -> np.ndarray:
        """Platform twist (xdot, ydot, phidot) = J theta_dot [m/s, rad/s]."""
        from rrr3_gym.kinematics import platform_jacobian

        if not self._ready:
            raise InvalidInputError("Simulator.pose_rate called before reset()")
        if isinstance(self.params, RRR3Params):
            J = platform_jacobian(self.params, self._theta, self._pose)
        else:
            J = np.stack(
                [
                    platform_jacobian(q, th, ps)
                    for q, th, ps in zip(self.params, self._theta, self._pose)
                ]
            )
        return self._view(np.einsum("nij,nj->ni", J, self._theta_dot))
