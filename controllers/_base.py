"""The controller contract and the machinery shared by the batched controllers.

**The contract** (:class:`Controller`, an abstract base in the manner of stable-baselines3's
``ActionNoise``): an object with ``num_robots`` (``None``: one robot, arrays of shape
``(3,)``; an int ``N``: arrays ``(N, 3)``, a ``(3,)`` input broadcast to every robot),
``reset(mask=None)`` (per-episode state of the robots in ``mask``), ``diagnostics()`` (a
dict of internal signals) and the call on one measurement::

    tau = controller(t, theta, theta_dot, theta_ddot, tau_applied, theta_d, theta_dot_d,
                     theta_ddot_d, position_error=..., pose=...)      # joint torques [Nm]

Any object honouring it runs in :func:`rrr3_gym.closed_loop.run_closed_loop`.

**A compiled law** (what ``controllers/pid.py``, ``afc.py``, ``afcail.py``, ``ctc.py``,
``adrc.py`` are, and what :func:`controllers.registry.register` takes): one module with a
frozen config dataclass, the per-robot state layout (``rrr3_gym._layout.offsets``), ``pack(config, nominal)``,
``reset(state, mask, config)`` and the compiled per-robot ``update``
(:data:`controllers.registry.UPDATE_SIGNATURE`: scalars, 3-tuples of float64 and a row
index, returning three torques [Nm] and a ``rrr3_gym._kernels`` status code). The env's
frame kernel calls that update; the batched object is :class:`CompiledController`, a thin
wrapper that owns the state array, validates the inputs and calls the same update (one
compiled batch loop, :func:`controllers.registry.update_batch`). So the object API, the
closed-loop runner and the env compute the same torques by one code path.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from controllers._dispatch import kernel_law, update_batch
from rrr3_gym._kernels import STATUS_OK  # a submodule: importable while rrr3_gym half loads
from rrr3_gym._validate import is_int, is_real
from rrr3_gym.errors import DivergenceError, InvalidInputError, InvalidParameterError


def check_positive_finite(name: str, value, unit: str, *, allow_zero: bool = False) -> float:
    """``value`` as a float, or InvalidParameterError naming ``name`` and the expectation."""
    if not is_real(value):
        raise InvalidParameterError(f"{name} must be a real number [{unit}], got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidParameterError(f"{name} must be finite and {bound} [{unit}], got {v}")
    return v


def check_choice(name: str, value, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise InvalidParameterError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def check_joint_triple(name: str, value, unit: str) -> tuple[float, float, float]:
    """A number or three per-joint numbers as a tuple of 3 floats (for frozen configs)."""
    arr = np.asarray(value, dtype=object)
    if arr.shape == ():
        value = (value, value, value)
    elif arr.shape != (3,):
        raise InvalidParameterError(
            f"{name} must be a number or 3 per-joint numbers [{unit}], got {value!r}"
        )
    out = []
    for k, v in enumerate(value):
        if not is_real(v) or not math.isfinite(v):
            raise InvalidParameterError(
                f"{name}[{k}] must be a finite real number [{unit}], got {v!r}"
            )
        out.append(float(v))
    return tuple(out)


class Controller(ABC):
    """The controller contract (module docstring). Subclass it (or just honour it) to bring
    a controller of your own to :func:`rrr3_gym.closed_loop.run_closed_loop`."""

    num_robots: int | None = None

    @abstractmethod
    def __call__(self, t, theta, theta_dot, theta_ddot, tau, theta_d, theta_dot_d,
                 theta_ddot_d, *, position_error=None, pose=None) -> np.ndarray:  # fmt: skip
        """Joint torques [Nm] for the measurement at time ``t`` [s]: joint angles [rad],
        rates [rad/s], measured acceleration under ``tau`` [rad/s^2], the torque applied
        during the previous sample ``tau`` [Nm], the joint reference (angles, rates,
        accelerations), the Cartesian position error [m] and the measured pose (x, y, phi)."""

    @abstractmethod
    def reset(self, mask=None) -> None:
        """Per-episode reset of the robots in ``mask`` (default: all)."""

    def diagnostics(self) -> dict:
        """Internal signals to record (none by default)."""
        return {}


class BatchedController(Controller):
    """Shape handling for ``num_robots`` robots (see the module docstring)."""

    def __init__(self, num_robots: int | None) -> None:
        if num_robots is not None and (not is_int(num_robots) or num_robots < 1):
            raise InvalidParameterError(
                f"num_robots must be None (one robot) or a positive int, got {num_robots!r}"
            )
        self.num_robots = None if num_robots is None else int(num_robots)
        self._n = 1 if num_robots is None else int(num_robots)
        self._t_prev = np.full(self._n, np.nan)  # NaN: no sample since the last reset

    # --- shapes -----------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of a per-joint quantity: ``(3,)`` for one robot, ``(N, 3)`` for a batch."""
        return (3,) if self.num_robots is None else (self._n, 3)

    def _joint(self, name: str, value, unit: str) -> np.ndarray:
        """``value`` as an (n, 3) float64 array; (3,) is broadcast over the robots."""
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"{name} must be a float array of shape {self.shape} [{unit}], got {value!r}"
            ) from exc
        if arr.shape not in ((3,), (self._n, 3)) or (self.num_robots is None and arr.ndim != 1):
            raise InvalidInputError(
                f"{name} must have shape {self.shape}"
                + ("" if self.num_robots is None else " or (3,)")
                + f" [{unit}], got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} must be finite [{unit}], got {arr.tolist()}")
        return np.broadcast_to(arr, (self._n, 3))

    def _per_robot(self, name: str, value, unit: str) -> np.ndarray:
        """A scalar or (n,) value as an (n,) float64 array."""
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"{name} must be a number or shape ({self._n},) [{unit}], got {value!r}"
            ) from exc
        if arr.shape not in ((), (self._n,)):
            raise InvalidInputError(
                f"{name} must be a number or shape ({self._n},) [{unit}], got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} must be finite [{unit}], got {arr.tolist()}")
        return np.broadcast_to(arr, (self._n,))

    def _mask(self, mask) -> np.ndarray:
        """``None`` -> every robot; else a bool array of shape (n,)."""
        if mask is None:
            return np.ones(self._n, dtype=bool)
        arr = np.asarray(mask)
        if arr.dtype != np.bool_ or arr.shape not in ((), (self._n,)):
            raise InvalidInputError(
                f"mask must be None or a bool array of shape ({self._n},), got {mask!r}"
            )
        return np.broadcast_to(arr, (self._n,)).copy()

    def _out(self, arr: np.ndarray) -> np.ndarray:
        """(n, 3) -> the caller's shape (``(3,)`` for one robot); always a fresh array."""
        return arr[0].copy() if self.num_robots is None else arr.copy()

    def _out_robot(self, arr: np.ndarray):
        """(n,) -> a scalar for one robot, else a copy."""
        return arr[0].item() if self.num_robots is None else arr.copy()

    # --- time -------------------------------------------------------------------------------

    def _time_step(self, t) -> np.ndarray:
        """Elapsed time since each robot's previous call [s] (0 on the first call after a
        reset), and remember ``t``. Time going backwards is an error: reset the robot."""
        t = self._per_robot("t", t, "s")
        dt = np.where(np.isnan(self._t_prev), 0.0, t - self._t_prev)
        if np.any(dt < 0.0):
            bad = int(np.argmax(dt < 0.0))
            raise InvalidInputError(
                f"t went backwards for robot {bad} ({self._t_prev[bad]} -> {t[bad]} s); "
                "call reset() for a robot that starts a new episode"
            )
        self._t_prev = t.copy()
        return dt

    def _reset_time(self, mask: np.ndarray) -> None:
        self._t_prev[mask] = np.nan


class CompiledController(BatchedController):
    """The batched object of a compiled law (module docstring): owns the (n, STATE_SIZE)
    state and the packed configuration, validates each measurement, then calls the law's
    ``update`` for every robot. Subclasses set :attr:`law` (the law module) and build
    ``self._cfg`` / ``self._config`` before calling :meth:`_init_state`."""

    law = None
    """The law module (``controllers.pid`` ...)."""

    def _init_state(self) -> None:
        self._token = kernel_law(self.law)
        self._state = np.zeros((self._n, int(self.law.STATE_SIZE)))
        self._torque = np.zeros((self._n, 3))
        self._status = np.zeros(self._n, dtype=np.int64)

    def reset(self, mask=None) -> None:
        """Per-episode reset of the robots in ``mask`` (default: all)."""
        m = self._mask(mask)
        self.law.reset(self._state, m, self._config)
        self._reset_time(m)

    def __call__(
        self,
        t,
        theta,
        theta_dot,
        theta_ddot,
        tau,
        theta_d,
        theta_dot_d,
        theta_ddot_d,
        *,
        position_error=None,
        pose=None,
    ) -> np.ndarray:
        """Joint torques [Nm], shape :attr:`shape`, for the measurement at time ``t`` [s].

        Args (each ``(3,)``, or ``(N, 3)`` for a batch; ``t`` a number or ``(N,)``):
            theta, theta_dot: joint angles [rad] and rates [rad/s].
            theta_ddot: joint accelerations measured under ``tau`` [rad/s^2].
            tau: the torque applied during the previous sample [Nm] (zeros at first).
            theta_d, theta_dot_d, theta_ddot_d: joint reference [rad, rad/s, rad/s^2].
            position_error: Cartesian position error [m] (``()`` or ``(N,)``), required by
                laws that use it (:attr:`needs_position_error`); else ignored (NaN is passed).
            pose: the measured platform pose (x [m], y [m], phi [rad]), for laws that use
                it; zeros if not given.
        """
        args = [
            self._joint("theta", theta, "rad"),
            self._joint("theta_dot", theta_dot, "rad/s"),
            self._joint("theta_ddot", theta_ddot, "rad/s^2"),
            self._joint("tau", tau, "Nm"),
            np.zeros((self._n, 3)) if pose is None else self._joint("pose", pose, "m, m, rad"),
            self._joint("theta_d", theta_d, "rad"),
            self._joint("theta_dot_d", theta_dot_d, "rad/s"),
            self._joint("theta_ddot_d", theta_ddot_d, "rad/s^2"),
        ]
        pe = self._position_error(position_error)
        times = self._per_robot("t", t, "s")
        t_prev = self._t_prev
        try:
            self._check_step(self._time_step(times))
        except InvalidParameterError:
            self._t_prev = t_prev  # a refused sample changes nothing
            raise
        args = tuple(np.ascontiguousarray(a) for a in args)
        update_batch(
            self._token, self._cfg, self._state, np.ascontiguousarray(times), args[:5], args[5:],
            pe, self._torque, self._status,
        )  # fmt: skip
        if np.any(self._status != STATUS_OK):
            self._raise_status()
        return self._out(self._torque)

    def _raise_status(self) -> None:
        """The error of the first robot whose update returned a status other than OK: the
        physics error of that code (``rrr3_gym.simulator.STATUS_ERRORS``: e.g.
        SingularityError for a singular model), DivergenceError for a non-finite state."""
        from rrr3_gym.simulator import STATUS_ERRORS

        bad = int(np.argmax(self._status != STATUS_OK))
        error = STATUS_ERRORS.get(int(self._status[bad]), DivergenceError)
        if error is DivergenceError:
            what = "its state became non-finite; the law diverged"
        else:
            what = f"the law's update failed ({error.reason})"
        raise error(f"{type(self).__name__} for robot {bad}: {what}: {self.diagnostics()}")

    def _check_step(self, dt: np.ndarray) -> None:
        """The law's optional ``check_step(config, dt)``: its configuration against the step
        ``dt`` (n,) [s] of this call (e.g. AFC's filter cut-off against the Nyquist
        frequency), raising InvalidParameterError."""
        check = getattr(self.law, "check_step", None)
        if check is not None:
            check(self._config, dt)

    needs_position_error = False
    """True: ``position_error`` is required (AFCAIL's stopping criterion)."""

    def _position_error(self, position_error) -> np.ndarray:
        if position_error is None:
            if self.needs_position_error:
                raise InvalidInputError(self._position_error_help)
            return np.full(self._n, np.nan)
        pe = self._per_robot("position_error", position_error, "m")
        if np.any(pe < 0.0):
            raise InvalidInputError(f"position_error must be >= 0 [m], got {pe.tolist()}")
        return np.ascontiguousarray(pe)

    _position_error_help = "position_error is required: the Cartesian position error [m]"


class LawController(CompiledController):
    """The batched object of any law module (the contract's, e.g. one without a class of
    its own): ``LawController(module, config, num_robots=N, nominal=params)``; its
    ``diagnostics()`` is the raw state rows (``state``)."""

    def __init__(self, law, config, *, num_robots: int | None = None, nominal=None) -> None:
        from rrr3_gym.params import RRR3Params

        super().__init__(num_robots)
        self.law = law
        self._config = config
        self._cfg = np.ascontiguousarray(
            law.pack(config, RRR3Params() if nominal is None else nominal), dtype=np.float64
        )
        self._init_state()
        law.reset(self._state, np.ones(self._n, dtype=bool), config)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"state": self._out(self._state)}
