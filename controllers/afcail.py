"""AFC with the estimated inertia learned online: AFCAIL (paper, Section 3.2, Eq. 13, Figs. 6-7).

The paper's learning law, a PID-type iterative learning rule with a stopping criterion::

    IN_{k+1} = IN_k + (phi + psi int dt + Gamma d/dt) TE_k,   TE = q_desired - q_actual  (Eq. 13)

with phi = 0.75, psi = 0.35, Gamma = 0.01 and a track-error goal of 0.001 m: learning stops
once the error is within the goal and restarts when it leaves it (e.g. a new disturbance).

The paper leaves open what ``k`` counts and how ``TE_k`` is formed. Taken literally (``k`` =
every 1 ms sample, ``TE_k`` = the signed joint error) the printed gains move IN by up to
~0.05 kg m^2 per millisecond with an oscillating sign, and the loop goes unstable within the
5 s run; as a continuous-time law (gains x dt) IN barely moves. Both stay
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

The acceleration low-pass of AFC (``accel_cutoff``, :mod:`controllers.afc`) filters the
acceleration of the disturbance estimate only. It does not feed the learning: Eq. 13 learns
IN from the joint tracking error TE (encoder, not accelerometer), so the filter reaches the
learning only through the tracking it produces, which is what IN should be learned for (an
IN that suits the filtered loop); the measured acceleration does not appear in Eq. 13.

IN over time is :attr:`AFCAIL.inertia`, whether it is learning :attr:`AFCAIL.learning`.

The law once (:mod:`controllers._base`): configuration ``pack((gains, config))`` (``C_*``),
the state row AFC's followed by the interval accumulators and the learning memory (``S_*``),
the compiled :func:`update` called by the env's frame kernel and by the batched
:class:`AFCAIL`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from controllers import afc as _afc
from controllers._base import check_choice, check_joint_triple, check_positive_finite
from controllers.afc import InertiaController, afc_torque, check_accel_cutoff
from controllers.pid import PIDGains, pid_terms
from rrr3_gym._jit import JIT
from rrr3_gym._kernels import STATUS_DIVERGED, STATUS_OK
from rrr3_gym._layout import offsets
from rrr3_gym._validate import check_bool, check_seed
from rrr3_gym.errors import InvalidParameterError

__all__ = ["AFCAILConfig", "AFCAIL", "pack", "reset", "update", "restore_inertia"]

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
    accel_cutoff: float | None = None
    """Cut-off [Hz] of the low-pass on the measured acceleration used by the disturbance
    estimate; ``None``: off. The same filter as ``AFCConfig.accel_cutoff``
    (:mod:`controllers.afc`: discretization, lag, noise, validation). It does not enter the
    learning of IN: Eq. 13 learns from the joint tracking error, not from the acceleration
    (module docstring)."""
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
            check_bool(name, getattr(self, name), error=InvalidParameterError)
        if self.inertia_bounds is not None:
            object.__setattr__(
                self, "inertia_bounds", _range("inertia_bounds", self.inertia_bounds)
            )
        object.__setattr__(self, "random_range", _range("random_range", self.random_range))
        object.__setattr__(self, "accel_cutoff", check_accel_cutoff(self.accel_cutoff))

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


# --- layouts ------------------------------------------------------------------------------------
(C_AFC, C_PHI, C_PSI, C_GAMMA, C_GOAL, C_MODE, C_INTERVAL, C_DESCENT, C_GOAL_MEASURE,
 C_GOAL_STATISTIC, C_JOINT_GOAL, C_HAS_BOUNDS, C_LO, C_HI, CFG_SIZE) = offsets(
    afc=_afc.CFG_SIZE,  # AFC's: PIDGains and the acceleration cut-off (controllers.afc.C_*)
    phi=1, psi=1, gamma=1,  # Eq. 13 learning gains
    goal=1,  # [m]
    mode=1,  # index in MODES
    interval=1,  # [s]
    descent=1,  # 1: IN moves down by the update (interval mode)
    goal_measure=1,  # index in GOAL_MEASURES
    goal_statistic=1,  # index in GOAL_STATISTICS
    joint_goal=1,  # [rad]
    has_bounds=1, lo=1, hi=1,  # projection of IN [kg m^2]
)  # fmt: skip
(S_AFC, S_UPDATES, S_ELAPSED, S_SQ_ERROR, S_GOAL_PEAK, S_GOAL_SQ, S_TE_SUM, S_TE_PREV,
 S_HAS_PREV, S_ERR_INT, STATE_SIZE) = offsets(
    afc=_afc.STATE_SIZE,  # AFC's row (controllers.afc.S_*: PID, IN, initial IN, tau_d*, learning,
    # acceleration filter)
    updates=1,  # number of IN updates since construction
    elapsed=1,  # [s] time in the current learning interval
    sq_error=3,  # sum e^2 dt [rad^2 s]
    goal_peak=1,  # max goal measure in the interval
    goal_sq=1,  # sum measure^2 dt
    te_sum=3,  # sum_j TE_j [rad]
    te_prev=3,  # TE_{k-1} [rad]
    has_prev=1,  # 1 when TE_{k-1} exists in this learning phase
    err_int=3,  # literal/continuous: int e dt [rad s]
)  # fmt: skip
assert S_AFC == 0 and C_AFC == 0  # AFC's and PID's helpers work on the start of the rows
S_IN, S_IN0, S_LEARNING = _afc.S_IN, _afc.S_IN0, _afc.S_LEARNING
check_step = _afc.check_step  # the acceleration filter's cut-off against the control step

OBSERVATION = _afc.OBSERVATION
ENV_OPTIONS = {"pid_gains": PIDGains, "afcail_config": AFCAILConfig}
"""The env keywords of this law's configuration (:func:`env_config`)."""


def env_config(pid_gains: PIDGains, afcail_config: AFCAILConfig):
    """The ``config`` of :func:`pack` and :func:`reset` from the env's keywords."""
    return (pid_gains, afcail_config)


LEARNS = True
"""IN is learned: the env accepts ``keep_learned_inertia`` and ``initial_inertia="random"``."""


def initial_inertia(config) -> tuple[float, float, float]:
    """IN at a reset [kg m^2] from the env's config (the env writes it to ``S_IN0``)."""
    return config[1].initial_inertia


def random_range(config) -> tuple[float, float]:
    """[kg m^2] range of ``initial_inertia="random"``."""
    return config[1].random_range


def keeps_learned_inertia(config) -> bool:
    return config[1].keep_learned_inertia


def with_keep_learned_inertia(config, value: bool):
    """``config`` with ``keep_learned_inertia`` replaced (the env's keyword)."""
    return (config[0], config[1].replace(keep_learned_inertia=value))


def pack(config, nominal=None) -> np.ndarray:
    """The configuration vector (``C_*``) of ``config = (PIDGains, AFCAILConfig)``."""
    c = config[1]
    cfg = np.zeros(CFG_SIZE)
    cfg[C_AFC : C_AFC + _afc.CFG_SIZE] = _afc.pack(config)
    cfg[C_PHI], cfg[C_PSI], cfg[C_GAMMA] = c.phi, c.psi, c.gamma
    cfg[C_GOAL] = c.goal
    cfg[C_MODE] = MODES.index(c.mode)
    cfg[C_INTERVAL] = c.interval
    cfg[C_DESCENT] = 1.0 if c.descent else 0.0
    cfg[C_GOAL_MEASURE] = GOAL_MEASURES.index(c.goal_measure)
    cfg[C_GOAL_STATISTIC] = GOAL_STATISTICS.index(c.goal_statistic)
    cfg[C_JOINT_GOAL] = c.joint_goal
    if c.inertia_bounds is not None:
        cfg[C_HAS_BOUNDS] = 1.0
        cfg[C_LO], cfg[C_HI] = c.inertia_bounds
    return cfg


def reset(state: np.ndarray, mask: np.ndarray, config) -> None:
    """Per-episode reset of the rows in ``mask``: AFC's (PID integral and clock, tau_d*),
    interval accumulators and learning memory cleared, ``learning = 1``; IN back to its
    initial value (``S_IN0``) unless ``config[1].keep_learned_inertia``. The update counter
    is kept (it counts since construction)."""
    keep = state[mask, S_IN : S_IN + 3].copy()
    updates = state[mask, S_UPDATES].copy()
    _afc.reset(state, mask)
    state[mask, S_AFC + _afc.STATE_SIZE : STATE_SIZE] = 0.0
    state[mask, S_UPDATES] = updates
    if config[1].keep_learned_inertia:
        state[mask, S_IN : S_IN + 3] = keep
    state[mask, S_LEARNING] = 1.0


def restore_inertia(state: np.ndarray, mask: np.ndarray) -> None:
    """Forget the learned IN of the rows in ``mask``: back to ``S_IN0``, memory cleared."""
    state[mask, S_IN : S_IN + 3] = state[mask, S_IN0 : S_IN0 + 3]
    state[mask, S_TE_SUM : S_TE_SUM + 3] = 0.0
    state[mask, S_TE_PREV : S_TE_PREV + 3] = 0.0
    state[mask, S_HAS_PREV] = 0.0
    state[mask, S_ERR_INT : S_ERR_INT + 3] = 0.0


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def _clear_memory(st, i):
    for j in range(3):
        st[i, S_TE_SUM + j] = 0.0
        st[i, S_TE_PREV + j] = 0.0
        st[i, S_ERR_INT + j] = 0.0
    st[i, S_HAS_PREV] = 0.0


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def _project(cfg, st, i):
    """Clip IN to the bounds; STATUS_DIVERGED if it became non-finite."""
    if cfg[C_HAS_BOUNDS] != 0.0:
        lo, hi = cfg[C_LO], cfg[C_HI]
        for j in range(3):
            v = st[i, S_IN + j]
            # np.clip semantics: min(max(v, lo), hi), NaN stays NaN
            if v < lo:
                v = lo
            if v > hi:
                v = hi
            st[i, S_IN + j] = v
    for j in range(3):
        if not math.isfinite(st[i, S_IN + j]):
            return STATUS_DIVERGED
    return STATUS_OK


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def _learn_interval(cfg, st, i, dt, e, measure):
    """Eq. 13 over learning intervals (``mode="interval"``, module docstring)."""
    st[i, S_ELAPSED] += dt
    st[i, S_SQ_ERROR + 0] += e[0] * e[0] * dt
    st[i, S_SQ_ERROR + 1] += e[1] * e[1] * dt
    st[i, S_SQ_ERROR + 2] += e[2] * e[2] * dt
    m = measure if dt > 0.0 else 0.0
    if m > st[i, S_GOAL_PEAK]:
        st[i, S_GOAL_PEAK] = m
    st[i, S_GOAL_SQ] += measure * measure * dt
    if not (st[i, S_ELAPSED] >= cfg[C_INTERVAL] * (1.0 - 1e-9)):
        return STATUS_OK
    elapsed = st[i, S_ELAPSED]
    if cfg[C_GOAL_STATISTIC] == 0.0:
        stat = st[i, S_GOAL_PEAK]
    else:
        stat = math.sqrt(st[i, S_GOAL_SQ] / elapsed)
    status = STATUS_OK
    if stat <= cfg[C_GOAL]:
        st[i, S_LEARNING] = 0.0
        _clear_memory(st, i)
    else:
        for j in range(3):
            te = math.sqrt(st[i, S_SQ_ERROR + j] / elapsed)  # TE_k [rad]
            st[i, S_TE_SUM + j] += te
            derivative = te - st[i, S_TE_PREV + j] if st[i, S_HAS_PREV] != 0.0 else 0.0
            step = cfg[C_PHI] * te + cfg[C_PSI] * st[i, S_TE_SUM + j] + cfg[C_GAMMA] * derivative
            if cfg[C_DESCENT] != 0.0:
                st[i, S_IN + j] += -step
            else:
                st[i, S_IN + j] += step
            st[i, S_TE_PREV + j] = te
        st[i, S_HAS_PREV] = 1.0
        st[i, S_LEARNING] = 1.0
        st[i, S_UPDATES] += 1.0
        status = _project(cfg, st, i)
    st[i, S_ELAPSED] = 0.0
    for j in range(3):
        st[i, S_SQ_ERROR + j] = 0.0
    st[i, S_GOAL_PEAK] = 0.0
    st[i, S_GOAL_SQ] = 0.0
    return status


@njit(**JIT, inline="always")  # no call, no array refcounts per robot step
def _learn_per_sample(cfg, st, i, dt, e, r, measure):
    """``mode="literal"`` (Eq. 13 at every call, e = joint error, r = rate error) and
    ``"continuous"`` (its rate x dt)."""
    for j in range(3):
        st[i, S_ERR_INT + j] += e[j] * dt
    learn = measure > cfg[C_GOAL]
    st[i, S_LEARNING] = 1.0 if learn else 0.0
    # the first call after a reset has dt = 0: not a learning step in either mode
    if not (learn and dt > 0.0):
        return STATUS_OK
    for j in range(3):
        step = cfg[C_PHI] * e[j] + cfg[C_PSI] * st[i, S_ERR_INT + j] + cfg[C_GAMMA] * r[j]
        if cfg[C_MODE] == 2.0:
            step = step * dt
        st[i, S_IN + j] += step
    st[i, S_UPDATES] += 1.0
    return _project(cfg, st, i)


@njit(**JIT)
def update(cfg, st, i, t, measured, reference, position_error):
    """Learn (Eq. 13) from the error at this sample, then the AFC torque with the updated
    IN [Nm] (module docstring; the contract's update). STATUS_DIVERGED when the learned IN
    became non-finite."""
    theta, theta_dot, theta_ddot, tau_prev, pose = measured
    theta_d, theta_dot_d, theta_ddot_d = reference
    u, e, r, dt = pid_terms(cfg, st, i, t, theta, theta_dot, theta_d, theta_dot_d)
    if cfg[C_GOAL_MEASURE] == 1.0:
        measure = max(abs(e[0]), abs(e[1]), abs(e[2])) / cfg[C_JOINT_GOAL] * cfg[C_GOAL]
    else:
        measure = position_error
    if cfg[C_MODE] == 0.0:
        status = _learn_interval(cfg, st, i, dt, e, measure)
    else:
        status = _learn_per_sample(cfg, st, i, dt, e, r, measure)
    o0, o1, o2 = afc_torque(cfg, st, i, u, dt, theta_ddot, tau_prev)
    return o0, o1, o2, status


class AFCAIL(InertiaController):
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

    law = None  # set below (this module)
    _position_error_help = (
        "position_error is required with goal_measure='position': pass the measured "
        "Cartesian position error [m] (shape () or (N,)), or use "
        "AFCAILConfig(goal_measure='joint')"
    )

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
        super().__init__(num_robots)
        gains = PIDGains() if gains is None else gains
        if not isinstance(gains, PIDGains):
            raise TypeError(f"gains must be a PIDGains, got {type(gains).__name__}")
        if isinstance(initial_inertia, str):
            if initial_inertia != "random":
                raise InvalidParameterError(
                    "initial_inertia must be an array [kg m^2], None or 'random', "
                    f"got {initial_inertia!r}"
                )
            seed = check_seed("seed", seed)
            rng = np.random.default_rng(seed)
            initial_inertia = rng.uniform(*config.random_range, size=(self._n, 3))
            if num_robots is None:
                initial_inertia = initial_inertia[0]
        elif seed is not None:
            raise InvalidParameterError("seed is only used with initial_inertia='random'")
        self.gains, self.config = gains, config
        self.needs_position_error = config.goal_measure == "position"
        self._config = (gains, config)
        self._cfg = pack(self._config)
        self._init_state()
        self._set_initial_inertia(
            config.initial_inertia if initial_inertia is None else initial_inertia
        )
        self._state[:, S_LEARNING] = 1.0
        self.initial_inertia = self.inertia

    @property
    def learning(self):
        """Whether IN is being learned (per robot; a bool for one robot)."""
        return self._out_robot(self._state[:, S_LEARNING] != 0.0)

    @property
    def updates(self):
        """Number of IN updates since construction (interval mode: learning intervals k)."""
        return self._out_robot(self._state[:, S_UPDATES].astype(np.int64))

    def reset_learning(self, mask=None) -> None:
        """Forget the learned IN of the robots in ``mask``: back to the initial values."""
        restore_inertia(self._state, self._mask(mask))

    def diagnostics(self) -> dict[str, np.ndarray]:
        """AFC signals plus ``learning`` (bool) and ``learning_updates`` (count)."""
        out = super().diagnostics()
        out["learning"] = self.learning
        out["learning_updates"] = self.updates
        return out


AFCAIL.law = sys.modules[__name__]


def make_controller(config, *, num_robots=None, initial_inertia=None):
    """The batched :class:`AFCAIL` of the env's ``config = (PIDGains, AFCAILConfig)``."""
    return AFCAIL(config[0], config[1], num_robots=num_robots, initial_inertia=initial_inertia)
