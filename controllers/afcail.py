"""AFC with the estimated inertia learned online: AFCAIL (paper, Section 3.2, Eq. 13, Figs. 6-7).

The paper's learning law, a PID-type iterative learning rule with a stopping criterion::

    IN_{k+1} = IN_k + (phi + psi int dt + Gamma d/dt) TE_k,   TE = q_desired - q_actual  (Eq. 13)

with phi = 0.75, psi = 0.35, Gamma = 0.01 and a track-error goal of 0.001 m: learning stops
once the error is within the goal and restarts when it leaves it (e.g. a new disturbance).

The paper leaves open what ``k`` counts and how ``TE_k`` is formed. Taken literally (``k`` =
every 1 ms sample, ``TE_k`` = the signed joint error) the printed gains move IN by up to
~0.05 kg m^2 per millisecond with an oscillating sign, and the loop goes unstable within the
5 s run; as a continuous-time law (gains x dt) IN barely moves (SPEC §4). Both stay
available (``mode="literal"``, ``mode="continuous"``), the default is the reading below.

Default reading, ``mode="interval"`` (what the paper's "considering a fixed time interval"
and "iterations" suggest):

- **k counts learning intervals** of fixed length ``interval`` (0.1 s = 100 samples at 1 ms).
- **TE_k is the per-joint RMS joint error over interval k** [rad],
  ``TE_k,i = sqrt(mean_{t in k} (theta_d,i - theta_i)^2)``.
- **The PID-type terms act over the k-sequence**, with the interval as the unit of the
  learning "time": ``int dt`` is the running sum ``sum_{j=k0..k} TE_j`` since learning
  (re)started at interval ``k0``, ``d/dt`` the difference ``TE_k - TE_{k-1}`` (0 on the first
  interval of a learning phase).
- **Sign: IN moves down while the error is large** (``descent=True``):
  ``IN_{k+1} = IN_k - (phi TE_k + psi sum TE_j + Gamma (TE_k - TE_{k-1}))``. With the
  one-sample-delay AFC loop (:mod:`controllers.afc`) the PID acts on a plant of inertia IN,
  so the tracking error grows with IN; an unsigned TE_k with the printed "+" would raise IN
  monotonically, worsen tracking and finally leave the stable range. ``descent=False``
  keeps that printed sign for comparison.
- **Stopping criterion**: at the end of each interval, the goal statistic (``goal_statistic``,
  default the interval's peak) of the Cartesian position error ||(x, y) - (x_d, y_d)|| [m]
  (``goal_measure="position"``; the caller passes ``position_error``) is compared with
  ``goal``: within it, learning stops (IN frozen, the learning memory cleared); outside it,
  learning (re)starts at this interval. ``goal_measure="joint"`` uses max_i |e_i| [rad]
  against ``joint_goal`` instead, for callers without a pose measurement.
- **Projection**: after each update IN is clipped to ``inertia_bounds`` (default 0.05 to
  1.0 kg m^2, 1.0 being the paper's largest initial value). Measured with a constant IN on
  the paper's scenario, started at rest: the start-up torque peak grows as IN shrinks
  (307 Nm at 0.05, 346 Nm at 0.01, 2800 Nm and 12 mm RMS error at 0.002), and a uniform IN
  of 0.7 diverges (0.6 does not: the loop needs IN < 2 lambda_min(M) ~ 0.7). With the
  paper's gains the integral term carries IN past the goal, so joints 2 and 3 end on the
  lower bound in the paper's scenario (``scripts/reproduce.py``).

Measured sensitivity (paper's scenario, 5 s): intervals of 0.02-0.2 s meet the goal (stop
at 0.24-4.4 s), 0.5 s and longer learn too slowly to stop within 5 s; an RMS goal statistic
stops on quiet intervals of the path and ends with 1.3 mm RMS error, hence the peak.

IN over time is :attr:`AFCAIL.inertia`, whether it is learning :attr:`AFCAIL.learning`.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass

import numpy as np

from controllers._base import (
    BatchedController,
    check_choice,
    check_joint_triple,
    check_positive_finite,
)
from controllers.afc import AFC
from controllers.pid import Measurement, PIDGains
from rrr3_gym.errors import DivergenceError, InvalidInputError, InvalidParameterError

__all__ = ["AFCAILConfig", "AFCAIL"]

MODES = ("interval", "literal", "continuous")
GOAL_MEASURES = ("position", "joint")
GOAL_STATISTICS = ("peak", "rms")


@dataclass(frozen=True)
class AFCAILConfig:
    """Learning parameters of AFCAIL (paper, Eq. 13 and Section 4) and the reading of Eq. 13
    (module docstring)."""

    initial_inertia: tuple[float, float, float] = (1.0, 0.2, 0.3)
    """Initial diagonal of IN [kg m^2] (Section 4: IN = [1 0.2 0.3])."""
    phi: float = 0.75
    """Proportional learning gain phi [kg m^2/rad] (Eq. 13, Section 4)."""
    psi: float = 0.35
    """Integral learning gain psi [kg m^2/rad per interval] (Eq. 13, Section 4)."""
    gamma: float = 0.01
    """Derivative learning gain Gamma [kg m^2/rad x interval] (Eq. 13, Section 4)."""
    goal: float = 0.001
    """Track-error goal [m]: learning stops while the error is within it (Section 4)."""
    mode: str = "interval"
    """What k counts: ``"interval"`` (default: learning intervals), ``"literal"`` (every call,
    signed error, printed sign), ``"continuous"`` (literal with the gains x dt)."""
    interval: float = 0.1
    """Length of a learning interval [s] (``mode="interval"``)."""
    descent: bool = True
    """``mode="interval"``: IN moves down by the update (True) or up, the printed sign
    applied to the unsigned RMS error (False)."""
    goal_measure: str = "position"
    """``"position"``: Cartesian position error [m] passed as ``position_error``;
    ``"joint"``: max_i |theta_d,i - theta_i| [rad] against ``joint_goal``."""
    goal_statistic: str = "peak"
    """How the errors of one interval are reduced for the goal test: ``"peak"`` or ``"rms"``
    (``mode="interval"``; the other modes test every sample)."""
    joint_goal: float = 0.0025
    """[rad] goal for ``goal_measure="joint"``: 1 mm at the elbow, goal / l1 = 0.001 / 0.4."""
    inertia_bounds: tuple[float, float] | None = (0.05, 1.0)
    """[kg m^2] IN is clipped to this range after every update; ``None``: no projection."""
    random_range: tuple[float, float] = (0.2, 0.6)
    """[kg m^2] range of the seeded uniform draw for ``initial_inertia="random"``."""
    keep_learned_inertia: bool = False
    """Learning memory that survives episodes: if True, :meth:`AFCAIL.reset` keeps the
    learned IN (iterative learning over repeated trials); if False it restores the initial
    IN, so every episode starts alike. With a start at rest, the start-up transient leaves
    the goal in the first interval of every episode, so a kept IN creeps down by one update
    per episode (0.078 -> 0.073 kg m^2 on joint 1 over three more paper episodes)."""

    def __post_init__(self) -> None:
        inertia = check_joint_triple("initial_inertia", self.initial_inertia, "kg m^2")
        if min(inertia) <= 0.0:
            raise InvalidParameterError(f"initial_inertia must be > 0 [kg m^2], got {inertia}")
        object.__setattr__(self, "initial_inertia", inertia)
        for name, unit in (("phi", "kg m^2/rad"), ("psi", "kg m^2/rad"), ("gamma", "kg m^2/rad")):
            value = check_positive_finite(name, getattr(self, name), unit, allow_zero=True)
            object.__setattr__(self, name, value)
        for name, unit in (("goal", "m"), ("interval", "s"), ("joint_goal", "rad")):
            object.__setattr__(self, name, check_positive_finite(name, getattr(self, name), unit))
        check_choice("mode", self.mode, MODES)
        check_choice("goal_measure", self.goal_measure, GOAL_MEASURES)
        check_choice("goal_statistic", self.goal_statistic, GOAL_STATISTICS)
        for name in ("descent", "keep_learned_inertia"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(
                    f"{name} must be True or False, got {getattr(self, name)!r}"
                )
        if self.inertia_bounds is not None:
            object.__setattr__(
                self, "inertia_bounds", _range("inertia_bounds", self.inertia_bounds)
            )
        object.__setattr__(self, "random_range", _range("random_range", self.random_range))

    @classmethod
    def literal(cls, **changes) -> AFCAILConfig:
        """Eq. 13 as printed, applied at every sample: signed joint error, ``+`` sign, time
        integral and derivative, no projection of IN (unstable with the printed gains)."""
        return cls(**{"mode": "literal", "inertia_bounds": None, **changes})

    def replace(self, **changes) -> AFCAILConfig:
        return dataclasses.replace(self, **changes)


def _range(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"{name} must be a pair (lo, hi) [kg m^2], got {value!r}"
        ) from exc
    lo = check_positive_finite(f"{name}[0]", lo, "kg m^2")
    hi = check_positive_finite(f"{name}[1]", hi, "kg m^2")
    if lo > hi:
        raise InvalidParameterError(f"{name} must satisfy lo <= hi [kg m^2], got ({lo}, {hi})")
    return (lo, hi)


class AFCAIL(AFC):
    """AFC whose IN is learned by Eq. 13 with a stopping criterion (module docstring).

    Args:
        gains: :class:`PIDGains` of the inner PID.
        config: :class:`AFCAILConfig` (paper's learning parameters by default).
        num_robots: ``None`` (one robot) or ``N`` (batch).
        initial_inertia: overrides ``config.initial_inertia``: a ``(3,)`` or ``(N, 3)``
            array [kg m^2], or ``"random"`` for a seeded uniform draw per robot and joint in
            ``config.random_range`` (drawn once, here; a reset restores the same values).
        seed: seed of the ``"random"`` draw.

    The call is AFC's, plus ``position_error`` (shape ``()`` or ``(N,)``, [m]) required when
    ``config.goal_measure == "position"``: the measured Cartesian position error at ``t``.
    """

    def __init__(
        self,
        gains: PIDGains | None = None,
        config: AFCAILConfig | None = None,
        *,
        num_robots: int | None = None,
        initial_inertia=None,
        seed: int | None = None,
    ) -> None:
        if config is None:
            config = AFCAILConfig()
        if not isinstance(config, AFCAILConfig):
            raise TypeError(f"config must be an AFCAILConfig, got {type(config).__name__}")
        # validated before the draw below uses them
        n = BatchedController(num_robots)._n
        if isinstance(initial_inertia, str):
            if initial_inertia != "random":
                raise InvalidParameterError(
                    "initial_inertia must be an array [kg m^2], None or 'random', "
                    f"got {initial_inertia!r}"
                )
            if seed is not None and (
                isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0
            ):
                raise InvalidParameterError(f"seed must be None or an int >= 0, got {seed!r}")
            rng = np.random.default_rng(seed)
            initial_inertia = rng.uniform(*config.random_range, size=(n, 3))
            if num_robots is None:
                initial_inertia = initial_inertia[0]
        elif seed is not None:
            raise InvalidParameterError("seed is only used with initial_inertia='random'")
        initial = config.initial_inertia if initial_inertia is None else initial_inertia
        super().__init__(gains, num_robots=num_robots, inertia=initial)
        self.config = config
        self.initial_inertia = self._out(self._inertia)
        self._initial = self._inertia.copy()
        self._learning = np.ones(self._n, dtype=bool)
        self._updates = np.zeros(self._n, dtype=np.int64)
        # interval accumulators (cleared at the end of each learning interval)
        self._elapsed = np.zeros(self._n)  # [s] time in the current interval
        self._sq_error = np.zeros((self._n, 3))  # sum e^2 dt [rad^2 s]
        self._goal_peak = np.zeros(self._n)  # max goal measure in the interval
        self._goal_sq = np.zeros(self._n)  # sum measure^2 dt
        # memory of Eq. 13's integral and derivative terms
        self._te_sum = np.zeros((self._n, 3))  # interval mode: sum_j TE_j [rad]
        self._te_prev = np.zeros((self._n, 3))
        self._has_prev = np.zeros(self._n, dtype=bool)
        self._error_integral = np.zeros((self._n, 3))  # literal: int e dt [rad s]

    # --- state ------------------------------------------------------------------------------

    @property
    def learning(self):
        """Whether IN is being learned (per robot; a bool for one robot)."""
        return self._out_robot(self._learning)

    @property
    def updates(self):
        """Number of IN updates since construction (interval mode: learning intervals k)."""
        return self._out_robot(self._updates)

    def reset(self, mask=None) -> None:
        """Per-episode reset of the robots in ``mask``: PID integral, interval accumulators,
        learning memory, ``learning = True``; IN back to its initial value unless
        ``config.keep_learned_inertia``."""
        super().reset(mask)
        m = self._mask(mask)
        if not self.config.keep_learned_inertia:
            self._inertia[m] = self._initial[m]
        self._learning[m] = True
        self._clear_interval(m)
        self._clear_memory(m)

    def reset_learning(self, mask=None) -> None:
        """Forget the learned IN of the robots in ``mask``: back to the initial values."""
        m = self._mask(mask)
        self._inertia[m] = self._initial[m]
        self._clear_memory(m)

    def _clear_interval(self, m: np.ndarray) -> None:
        self._elapsed[m] = 0.0
        self._sq_error[m] = 0.0
        self._goal_peak[m] = 0.0
        self._goal_sq[m] = 0.0

    def _clear_memory(self, m: np.ndarray) -> None:
        """Integral/derivative memory of Eq. 13 (cleared when learning stops or restarts)."""
        self._te_sum[m] = 0.0
        self._te_prev[m] = 0.0
        self._has_prev[m] = False
        self._error_integral[m] = 0.0

    # --- the call ---------------------------------------------------------------------------

    def _command(self, m: Measurement) -> np.ndarray:
        """Learn (Eq. 13) from the error at this sample, then the AFC torque with the
        updated IN [Nm]."""
        measure = self._goal_measure(m.error, m.position_error)
        if self.config.mode == "interval":
            self._learn_interval(m.dt, m.error, measure)
        else:
            self._learn_per_sample(m.dt, m.error, m.rate_error, measure)
        return super()._command(m)

    def _goal_measure(self, error: np.ndarray, position_error) -> np.ndarray:
        """(n,) error compared with the goal, in the goal's unit (m, or rad)."""
        if self.config.goal_measure == "joint":
            return np.max(np.abs(error), axis=1) / self.config.joint_goal * self.config.goal
        if position_error is None:
            raise InvalidInputError(
                "position_error is required with goal_measure='position': pass the measured "
                "Cartesian position error [m] (shape () or (N,)), or use "
                "AFCAILConfig(goal_measure='joint')"
            )
        pe = self._per_robot("position_error", position_error, "m")
        if np.any(pe < 0.0):
            raise InvalidInputError(f"position_error must be >= 0 [m], got {pe.tolist()}")
        return pe

    def _learn_interval(self, dt: np.ndarray, error: np.ndarray, measure: np.ndarray) -> None:
        cfg = self.config
        self._elapsed += dt
        self._sq_error += error**2 * dt[:, None]
        self._goal_peak = np.maximum(self._goal_peak, np.where(dt > 0.0, measure, 0.0))
        self._goal_sq += measure**2 * dt
        closing = self._elapsed >= cfg.interval * (1.0 - 1e-9)
        if not np.any(closing):
            return
        elapsed = self._elapsed[closing]
        te = np.sqrt(self._sq_error[closing] / elapsed[:, None])  # TE_k [rad]
        if cfg.goal_statistic == "peak":
            stat = self._goal_peak[closing]
        else:
            stat = np.sqrt(self._goal_sq[closing] / elapsed)
        within = stat <= cfg.goal
        idx = np.flatnonzero(closing)
        stop, learn = idx[within], idx[~within]
        self._learning[stop] = False
        self._clear_memory(stop)
        if learn.size:
            te_learn = te[~within]
            self._te_sum[learn] += te_learn
            derivative = np.where(self._has_prev[learn, None], te_learn - self._te_prev[learn], 0.0)
            step = cfg.phi * te_learn + cfg.psi * self._te_sum[learn] + cfg.gamma * derivative
            self._inertia[learn] += -step if cfg.descent else step
            self._te_prev[learn] = te_learn
            self._has_prev[learn] = True
            self._learning[learn] = True
            self._updates[learn] += 1
            self._project(learn)
        self._clear_interval(closing)

    def _learn_per_sample(self, dt, error, rate_error, measure) -> None:
        """``mode="literal"``: IN += phi e + psi int e dt + Gamma de/dt at every call (Eq. 13
        as printed, k = sample); ``"continuous"``: the same rate times dt."""
        cfg = self.config
        self._error_integral += error * dt[:, None]
        learn = measure > cfg.goal
        self._learning = learn
        step = cfg.phi * error + cfg.psi * self._error_integral + cfg.gamma * rate_error
        if cfg.mode == "continuous":
            step = step * dt[:, None]
        # The first call after a reset has dt = 0; it is not a learning step in either mode.
        active = learn & (dt > 0.0)
        self._inertia[active] += step[active]
        self._updates[active] += 1
        self._project(np.flatnonzero(active))

    def _project(self, idx: np.ndarray) -> None:
        if self.config.inertia_bounds is not None and idx.size:
            lo, hi = self.config.inertia_bounds
            self._inertia[idx] = np.clip(self._inertia[idx], lo, hi)
        if not np.all(np.isfinite(self._inertia[idx])):
            raise DivergenceError(
                "the learned IN became non-finite; the learning law diverged "
                f"(mode={self.config.mode!r}): IN = {self._inertia[idx].tolist()}"
            )

    def diagnostics(self) -> dict[str, np.ndarray]:
        """AFC signals plus ``learning`` (bool) and ``learning_updates`` (count)."""
        out = super().diagnostics()
        out["learning"] = self._out_robot(self._learning)
        out["learning_updates"] = self._out_robot(self._updates)
        return out
