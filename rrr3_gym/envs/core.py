"""The batched core shared by :class:`~rrr3_gym.envs.rrr3_track.RRR3TrackEnv` (N = 1) and
:class:`~rrr3_gym.envs.vector.RRR3TrackVectorEnv` (N robots), so that N batched envs equal N
single envs by construction.

:class:`TrackingCore` validates the options (one place for both envs), holds the state of
N robots in flat arrays and advances all of them with ONE compiled call per agent step
(:func:`rrr3_gym.envs._frame_kernel.frame_batch`): ``frame_skip`` x (measurement, base
controller, RK4) per robot. Around that call, in numpy:

- the joint reference of a periodic trajectory is one table over a period on the physics
  grid, computed at construction by :func:`rrr3_gym.closed_loop.joint_reference` and looked
  up at ``k mod period`` (a non-periodic trajectory is evaluated ahead in chunks);
- each robot's disturbance (sampled at its reset) is evaluated ahead in chunks of
  :data:`CHUNK_FRAMES` frames, vectorized over time (and over robots for harmonic ones).
  A callable disturbance is therefore called ahead of the simulation: it must be a pure
  function of ``t``;
- ``realism`` (:mod:`rrr3_gym.realism`): resolved and validated at construction; at each
  reset a robot's episode (its drawn plant, friction and payload, its sensors' and
  actuators' configuration and noise key) goes into per-robot rows the kernel reads
  (``_pk_all``, ``_X``, ``_scfg``, ``_sst``); ideal, they are empty and the kernel runs the
  ideal loop bitwise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields

import numba
import numpy as np

from controllers import CompiledController  # noqa: E402
from controllers import external as _external_law  # noqa: E402  (a Python controller object)
from controllers import registry as law_registry
from controllers import torque as _torque_law  # noqa: E402  (the law of controller=None)
from rrr3_gym import _kernels as K
from rrr3_gym import _noise, _sensing
from rrr3_gym import realism as _realism
from rrr3_gym._validate import is_int, is_real
from rrr3_gym.config import from_dict, to_dict
from rrr3_gym.disturbances import harmonic_coefficients, harmonic_torque, make_disturbance
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.params import RRR3Params
from rrr3_gym.reference import joint_reference
from rrr3_gym.simulator import status_reason
from rrr3_gym.trajectories import make_trajectory

__all__ = ["TrackingCore", "TrackingReward", "controllers", "STARTS", "CHUNK_FRAMES"]


def controllers() -> tuple:
    """Accepted values of ``controller``: None and every registered law name
    (:mod:`controllers.registry`)."""
    return (None, *law_registry.names())


INFO_FIELDS = (
    ("tracking_error", FK.O_POSITION_ERROR, 1),
    ("orientation_error", FK.O_ORIENTATION_ERROR, 1),
    ("joint_error", FK.O_JOINT_ERROR, 3),
    ("measured_joint_error", FK.O_MEASURED_JOINT_ERROR, 3),
    ("torque", FK.O_TORQUE, 3),
    ("disturbance", FK.O_DISTURBANCE, 3),
    ("reward_position", FK.O_R_POS, 1),
    ("reward_orientation", FK.O_R_ORI, 1),
    ("reward_effort", FK.O_R_EFF, 1),
)
"""Info entries read from the kernel's ``out`` rows: (key, offset, size), size 1 a scalar;
with a base controller also ``base_torque`` (:attr:`TrackingCore.info_fields`)."""
STARTS = ("rest", "reference")
"""Accepted values of ``start``."""
DEFAULT_RESIDUAL_SCALE = 10.0
"""[Nm] residual torque per action unit with a base controller."""
DEFAULT_ACTION_SCALE = 100.0
"""[Nm] torque per action unit with ``controller=None``."""
CHUNK_FRAMES = 50
"""Frames of disturbance (and of a non-periodic reference) evaluated ahead at once."""
MAX_TABLE_STEPS = 2_000_000
"""A periodic trajectory longer than this many physics steps is evaluated in chunks."""
PARALLEL_MIN_ENVS = 16
"""``parallel=None`` considers numba threads from this batch size on (two lane blocks); the
probe then keeps whichever is faster. Threads split the robots in whole blocks of
``rrr3_gym._kernels.LANES``, so one block cannot use two (measured here per robot-frame,
AFCAIL: 8 robots 6.7 us serial vs 8.1 with threads; 16 robots 5.3 vs 4.1)."""
PROBE_STEPS = 3
"""``parallel=None``: steps timed with and without threads before choosing."""
REPROBE_EVERY = 2000
"""``parallel=None``: steps between two probes (the machine's load changes)."""


@dataclass(frozen=True)
class TrackingReward:
    """The reward of one agent step (the same in every mode, so every policy is scored in
    the same units)::

        r = w_p exp(-e_p / s_p) + w_o exp(-|e_o| / s_o) - w_e mean_frame mean_i (tau_i / s_tau)^2

    with ``e_p`` the Cartesian position error ||(x, y) - (x_d, y_d)|| [m] and ``e_o`` the
    orientation error phi - phi_d [rad] at the end of the step, and ``tau`` the control
    torque (base + residual, without the disturbance) of each physics step of the frame.
    The tracking terms lie in (0, w_p] and (0, w_o]: every step the robot survives earns
    something, so ending an episode early by a physics failure never pays.
    """

    position_weight: float = 0.5
    """w_p [-]."""
    orientation_weight: float = 0.5
    """w_o [-]."""
    effort_weight: float = 0.1
    """w_e [-]."""
    position_scale: float = 0.01
    """s_p [m]: the position term is exp(-1) = 0.37 of its maximum at 1 cm."""
    orientation_scale: float = 0.025
    """s_o [rad]: 0.025 rad moves the platform joints (l3 = 0.4 m) by 1 cm, like s_p."""
    torque_scale: float = 100.0
    """s_tau [Nm]."""

    def to_dict(self) -> dict:
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TrackingReward:
        return from_dict(cls, data)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            positive = f.name.endswith("_scale")
            if not is_real(value):
                raise InvalidInputError(f"reward.{f.name} must be a real number, got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
                kind = "> 0" if positive else ">= 0"
                raise InvalidInputError(f"reward.{f.name} must be finite and {kind}, got {value}")
            object.__setattr__(self, f.name, value)


def _positive(name: str, value, unit: str, upper: float | None = None) -> float:
    if not is_real(value):
        raise InvalidInputError(f"{name} must be a positive number [{unit}], got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0 and (upper is None or v <= upper)):
        rng = f"(0, {upper}]" if upper is not None else "> 0"
        raise InvalidInputError(f"{name} must be finite and in {rng} [{unit}], got {value!r}")
    return v


def _choice(name: str, value, choices) -> object:
    if not any(value is c or (isinstance(value, str) and value == c) for c in choices):
        raise InvalidInputError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def _typed(name: str, value, cls, default):
    if value is None:
        return default
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be a {cls.__name__} or None, got {type(value).__name__}")
    return value


class TrackingCore:
    """N robots tracking one trajectory, each with its own disturbance, base controller
    state and episode clock. The constructor arguments are the environments' (documented
    in :class:`~rrr3_gym.envs.rrr3_track.RRR3TrackEnv`), plus ``num_envs`` and ``parallel``:
    split the robots over numba threads (True), not (False), or ``None``: from
    :data:`PARALLEL_MIN_ENVS` robots on, whichever of the two is faster, timed on
    :data:`PROBE_STEPS` steps each and again every :data:`REPROBE_EVERY` steps (on a shared
    machine threads can be slower than one core). Every robot's result is bitwise the same
    either way, so the choice never changes a rollout."""

    def __init__(
        self,
        num_envs: int,
        *,
        controller=None,
        residual_scale=None,
        action_scale=None,
        frame_skip=10,
        dt=1e-3,
        disturbance="paper",
        trajectory="paper",
        params=None,
        start="rest",
        reward=None,
        initial_inertia=None,
        keep_learned_inertia=None,
        realism="ideal",
        sensors=None,
        actuators=None,
        friction=None,
        payload=None,
        randomize=None,
        parallel=None,
        reference_steps=None,
        **law_options,
    ) -> None:
        if not is_int(num_envs) or num_envs < 1:
            raise InvalidInputError(f"num_envs must be a positive int, got {num_envs!r}")
        self.num_envs = n = int(num_envs)
        self._setup_controller(controller, n)
        base = controller is not None
        self._setup_action(residual_scale, action_scale)
        self._setup_episode(frame_skip, dt, params, start, reward)
        self._setup_law(controller, residual_scale, action_scale, keep_learned_inertia,
                        initial_inertia, law_options)  # fmt: skip
        if parallel not in (None, True, False):
            raise InvalidInputError(f"parallel must be None, True or False, got {parallel!r}")
        self.info_fields = INFO_FIELDS + ((("base_torque", FK.O_BASE_TORQUE, 3),) if base else ())
        self._adaptive = parallel is None and n >= PARALLEL_MIN_ENVS
        self._both_compiled = False
        self._use_threads = bool(parallel)
        self._steps_done = 0
        self._timing = {False: [], True: []}

        # Scenario: the disturbance specification is sampled per robot at each reset.
        self.disturbance_spec = make_disturbance(disturbance)
        self.trajectory = make_trajectory(trajectory)
        self._pk = self.params.packed()
        self._setup_realism(realism, sensors, actuators, friction, payload, randomize)
        self._setup_reference(reference_steps)

        law_module = self._setup_kernel_law(base)
        self._allocate(n, law_module)

    # ------------------------------------------------------------------ construction
    def _setup_controller(self, controller, n: int) -> None:
        """The base controller: a registered law name (``self.law``), None, or an object."""
        # a registered name, None, or an object honouring the controllers.Controller contract
        self.controller = controller
        self.controller_object = None if isinstance(controller, str) else controller
        if controller is None or isinstance(controller, str):
            _choice("controller", controller, controllers())
            self.law = None if controller is None else law_registry.get(controller)
            self.controller_object = None
        else:
            self.law = None
            self._check_controller_object(controller, n)

    def _setup_action(self, residual_scale, action_scale) -> None:
        """The Nm per action unit of either mode (None: the default)."""
        self.residual_scale = _positive(
            "residual_scale",
            DEFAULT_RESIDUAL_SCALE if residual_scale is None else residual_scale,
            "Nm",
        )
        self.action_scale = _positive(
            "action_scale", DEFAULT_ACTION_SCALE if action_scale is None else action_scale, "Nm"
        )

    def _setup_episode(self, frame_skip, dt, params, start, reward) -> None:
        """The steps, the nominal robot, the start and the reward."""
        if not is_int(frame_skip) or not 1 <= frame_skip <= 10_000:
            raise InvalidInputError(
                f"frame_skip must be an int in [1, 10000] (physics steps per agent step), "
                f"got {frame_skip!r}"
            )
        self.frame_skip = int(frame_skip)
        self.dt = _positive("dt", dt, "s", upper=0.01)
        self.params = _typed("params", params, RRR3Params, None) or RRR3Params()
        self.start = _choice("start", start, STARTS)
        if isinstance(reward, dict):
            reward = TrackingReward(**reward)
        self.reward = _typed("reward", reward, TrackingReward, TrackingReward())

    def _setup_law(self, controller, residual_scale, action_scale, keep_learned_inertia,
                   initial_inertia, law_options) -> None:  # fmt: skip
        """The law's configuration, its inertia options; no option for another mode."""
        # no silent options: a controller's parameters are an error for the other modes
        names = law_registry.names()
        inertia_laws = [m for m in names if law_registry.get(m).has_inertia]
        learning_laws = [m for m in inertia_laws if law_registry.get(m).learns]
        for name, value, modes in (
            ("residual_scale", residual_scale, names),
            ("action_scale", action_scale, (None,)),
            ("keep_learned_inertia", keep_learned_inertia, learning_laws),
        ):
            if value is not None and controller not in modes:
                raise InvalidInputError(
                    f"{name} is only used with controller in {list(modes)}, got "
                    f"controller={controller!r}"
                )
        self.law_config = self._law_config(law_options)
        if keep_learned_inertia is not None and self.law is not None:
            if not isinstance(keep_learned_inertia, (bool, np.bool_)):  # None is handled above
                raise InvalidInputError(
                    f"keep_learned_inertia must be True, False or None, got {keep_learned_inertia!r}"
                )
            self.law_config = self.law.module.with_keep_learned_inertia(
                self.law_config, keep_learned_inertia
            )
        self.has_inertia = self.law is not None and self.law.has_inertia  # info: IN, learning
        self.learns = self.has_inertia and self.law.learns
        if self.has_inertia:  # state offsets of IN and the learning flag (info, obs)
            self._s_in, self._s_learning = self.law.module.S_IN, self.law.module.S_LEARNING
        self.keep_learned_inertia = self.learns and self.law.module.keeps_learned_inertia(
            self.law_config
        )
        # None, a (3,) array or "random" (checked); None means the config's default
        self._initial_inertia_spec = self._check_initial_inertia(initial_inertia, inertia_laws,
                                                                 learning_laws)  # fmt: skip
        if self._initial_inertia_spec is None and self.has_inertia:
            self._initial_inertia_spec = np.asarray(
                self.law.module.initial_inertia(self.law_config), dtype=np.float64
            )

    def _setup_kernel_law(self, base: bool):
        """The law the frame kernel runs, the observation layout and the kernel's
        configuration vectors (``ecfg``, ``ccfg``); returns the law module."""
        obj = self.controller_object
        compiled_object = isinstance(obj, CompiledController)
        if self.law is not None:
            law_module = self.law.module
        elif compiled_object:  # its own compiled law, on its own state (compiled speed)
            law_module = obj.law
        else:
            law_module = _external_law if base else _torque_law
        self._python = base and self.law is None and not compiled_object
        self._token = law_registry.token_of(law_module)
        self._kernel_law = law_registry.kernel_law(law_module)  # compiled once for the built-ins
        observation = tuple(getattr(law_module, "OBSERVATION", ()))
        self.obs_fields = FK.obs_fields(observation)
        self.obs_size = FK.OBS_BASE_SIZE + sum(size for _, _, size, _, _ in observation)
        rw = self.reward
        self.ecfg = np.array(
            [
                self.frame_skip, self.dt, self.residual_scale if base else self.action_scale,
                rw.position_weight, rw.orientation_weight, rw.effort_weight,
                rw.position_scale, rw.orientation_scale, rw.torque_scale,
                self.phase_period, 1.0 if self.periodic_table else 0.0,
                1.0 if self._real else 0.0, self._plant,
                self.obs_size - FK.OBS_BASE_SIZE,
                *(v for _, src, size, scale, _ in observation
                  for q in range(size) for v in (src + q if src >= 0 else -1, scale)),
            ],
            dtype=np.float64,
        )  # fmt: skip
        if self.law is not None:
            self.ccfg = self.law.pack(self.law_config, self.params)
        else:
            self.ccfg = obj._cfg if compiled_object else law_module.pack()
        # the law's configuration against the step it runs at (every physics step), e.g. AFC's
        # acceleration filter cut-off at most Nyquist: checked before any state exists
        check_step = getattr(law_module, "check_step", None)
        if check_step is not None:
            check_step(self.law_config if self.law is not None else obj._config, self.dt)
        return law_module

    def _allocate(self, n: int, law_module) -> None:
        """The per-robot arrays the kernel reads and writes."""
        obj = self.controller_object
        compiled_object = isinstance(obj, CompiledController)
        self.phys = np.zeros((n, FK.PHYS_SIZE))
        # a compiled object's state is shared: its diagnostics() follow the run
        self.ctrl = obj._state if compiled_object else np.zeros((n, int(law_module.STATE_SIZE)))
        self._rec = np.zeros((0, n, FK.REC_SIZE))  # physics-rate rows: start_recording()
        self._records: list | None = None
        if self._python:
            self._ecfg_one = self.ecfg.copy()  # one physics step per kernel call
            self._ecfg_one[FK.E_FS] = 1
        self.istate = np.zeros((n, FK.ISTATE_SIZE), dtype=np.int64)
        self.istate[:, FK.I_STATUS] = -1  # not reset yet
        self.obs = np.zeros((n, self.obs_size))
        self.out = np.zeros((n, FK.OUT_SIZE))
        self.flags = np.zeros(FK.FLAGS_SIZE, dtype=np.int64)
        self._due = np.zeros(n, dtype=np.int8)  # FK.DUE_* bits, written by the kernel
        self._chunk = CHUNK_FRAMES * self.frame_skip + 1
        self.dist = np.zeros((n, self._chunk, 3))
        self.disturbances: list = [None] * n  # the concrete disturbance of each robot
        self._harmonic = np.zeros((n, 4, 3))  # amplitude, frequency, phase, offset
        self._is_harmonic = np.zeros(n, dtype=bool)
        self.initial_inertia = np.zeros((n, 3))  # IN at the start of an episode [kg m^2]
        self.ever_reset = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)  # ``step(active=None)``: every robot

    def _setup_realism(self, realism, sensors, actuators, friction, payload, randomize) -> None:
        """The resolved :class:`rrr3_gym.realism.Realism` (:func:`rrr3_gym.realism.resolve`;
        ``realism`` also a dict of its fields, what ``spec.to_json()`` stores), the kernels'
        switches (``_real``: the signal chain runs; ``_plant``: the plant flags) and the
        per-robot arrays they read. Everything is validated here, before the first reset."""
        if isinstance(realism, dict):
            names = [f.name for f in fields(_realism.Realism)]
            unknown = sorted(set(realism) - set(names))
            if unknown:
                raise InvalidInputError(
                    f"realism: unknown field(s) {unknown}; expected some of {names}"
                )
            realism = _realism.Realism(**realism)
        rz = _realism.resolve(realism, sensors=sensors, actuators=actuators, friction=friction,
                              payload=payload, randomize=randomize)  # fmt: skip
        rz.check_dt(self.dt)
        _sensing.config_row(rz.sensors, rz.actuators, self.dt)  # latencies: whole, not too long
        ra = rz.randomize
        if ra is not None:
            for name in ("sensor_latency", "actuator_latency"):
                span = getattr(ra, name)
                if span is not None and span[1] > _sensing.MAX_LATENCY_STEPS * self.dt * (1 + 1e-9):
                    raise InvalidParameterError(
                        f"Randomization.{name} = {span} s reaches beyond "
                        f"{_sensing.MAX_LATENCY_STEPS} steps of dt = {self.dt} s"
                    )
        self.realism = rz
        n = self.num_envs
        # the signal chain runs when the controllers cannot see the true signals: sensors,
        # actuators, or a drawn robot (its link lengths differ from the nominal FK's)
        self._real = not (rz.sensors.is_ideal and rz.actuators.is_ideal and ra is None)
        extras = not (rz.friction.is_zero and rz.payload.is_zero) or (
            ra is not None and ra.payload_mass is not None
        )
        self._plant = (K.PLANT_PER_LANE if ra is not None else 0) | (
            K.PLANT_EXTRAS if extras else 0
        )
        self._pk_all = np.zeros((n if ra is not None else 0, K.NPK))
        self._X = np.zeros((n if extras else 0, K.NX))
        if extras:
            self._X[:] = _realism.plant_extras(rz.friction, rz.payload)
        size = n if self._real else 0
        self._scfg = np.zeros((size, _sensing.CONFIG_SIZE))
        self._sst = np.zeros((size, _sensing.STATE_SIZE))
        # each robot's episode: its plant and its concrete realism (the draw of its reset)
        self.episode_params: list = [self.params] * n
        self.episode_realism: list = [rz if ra is None else None] * n

    def _draw_realism(self, rng) -> tuple:
        """One robot's episode (Python, at reset; nothing is changed here): the plant's
        RRR3Params and concrete Realism (:meth:`Randomization.draw`, from ``rng`` after the
        disturbance and the initial IN), its start (theta, pose) on that plant, its plant
        extras and sensing configuration (the noise key drawn last, :func:`_noise.episode_key`)."""
        rz = self.realism
        plant, ep = self.params, rz
        if rz.randomize is not None:
            plant, ep = rz.randomize.draw(rng, self.params, rz, self.dt)
        start = self._start.copy()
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
        extras = _realism.plant_extras(ep.friction, ep.payload) if self._X.shape[0] else None
        cfg = None
        if self._real:
            cfg = _sensing.config_row(ep.sensors, ep.actuators, self.dt, _noise.episode_key(rng))
        return plant, ep, pk, start, extras, cfg

    def _law_config(self, options: dict):
        """The law's config from its env keywords (``ENV_OPTIONS``; None -> the default);
        a keyword of another law is an error, an unknown one a TypeError."""
        own = self.law.options if self.law is not None else {}
        for key, value in options.items():
            if key in own:
                continue
            users = [m for m in law_registry.names() if key in law_registry.get(m).options]
            if not users:
                raise TypeError(f"unexpected keyword argument {key!r}")
            if value is not None:
                raise InvalidInputError(
                    f"{key} is only used with controller in {users}, got "
                    f"controller={self.controller!r}"
                )
        if self.law is None:
            return None  # torque action, or a controller object (its own configuration)
        values = {
            key: _typed(key, options.get(key), cls, None) or cls() for key, cls in own.items()
        }
        return self.law.env_config(**values)

    @staticmethod
    def _check_controller_object(obj, n: int) -> None:
        """An object as ``controller``: the :class:`controllers.Controller` contract, for
        ``n`` robots (``num_robots`` None or 1 for one, N for N)."""
        if not (callable(obj) and callable(getattr(obj, "reset", None))):
            raise InvalidInputError(
                f"controller must be None, one of {controllers()[1:]} or an object with "
                f"reset(mask) and the controllers.Controller call, got {obj!r}"
            )
        robots = getattr(obj, "num_robots", None)
        if (robots is None and n != 1) or (robots is not None and robots != n):
            raise InvalidInputError(
                f"controller.num_robots must be {'None or 1' if n == 1 else n} for {n} "
                f"robot(s), got {robots!r}"
            )

    def _check_initial_inertia(self, value, inertia_laws, learning_laws):
        if value is None:
            return None
        if isinstance(value, str):
            if value != "random" or self.controller not in learning_laws:
                raise InvalidInputError(
                    f"initial_inertia must be None, a (3,) array [kg m^2] (controller in "
                    f"{inertia_laws}), or 'random' (controller in {learning_laws}), got "
                    f"{value!r} with controller={self.controller!r}"
                )
            return "random"
        if self.controller not in inertia_laws:
            raise InvalidInputError(
                f"initial_inertia is only used with controller in {inertia_laws}, got "
                f"controller={self.controller!r}"
            )
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"initial_inertia must be a (3,) array [kg m^2], None or 'random', got {value!r}"
            ) from exc
        if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
            raise InvalidInputError(
                f"initial_inertia must be 3 positive finite values [kg m^2], got {value!r}"
            )
        return arr.copy()

    def _setup_reference(self, reference_steps=None) -> None:
        """The reference table: one period (periodic trajectories), chunks, or (a run of
        ``reference_steps`` physics steps, :func:`rrr3_gym.closed_loop.run_closed_loop`)
        one table over the whole run, evaluated in one call from t = 0 (the joint angles
        unwrapped along the whole run)."""
        traj, dt = self.trajectory, self.dt
        period = traj.period
        self.phase_period = float(period) if period is not None else 5.0
        steps = None if period is None else period / dt
        self.periodic_table = (
            reference_steps is None and steps is not None and abs(steps - round(steps)) < 1e-6
            and 1 <= round(steps) and round(steps) <= MAX_TABLE_STEPS
        )  # fmt: skip
        self._whole_run = reference_steps is not None
        if reference_steps is not None:
            # the steps of the run, one more (the last sample's step) and one past it
            self.ref = self._reference_rows(np.arange(int(reference_steps) + 3) * dt)[None]
        elif self.periodic_table:
            length = int(round(steps))
            self.ref = self._reference_rows(np.arange(length) * dt)[None]
        else:
            self.ref = np.zeros((self.num_envs, CHUNK_FRAMES * self.frame_skip + 1, FK.REF_SIZE))
        # the start state (the same for every robot): at the reference pose at t = 0,
        # polished to machine precision as Simulator.reset does
        r0 = self._reference_rows(np.zeros(1))[0]
        theta0 = r0[FK.REF_THETA : FK.REF_THETA + 3]
        pose0 = r0[FK.REF_POSE : FK.REF_POSE + 3]
        pose = np.empty(3)
        code = K.fk_newton(self._pk, theta0.copy(), pose0.copy(), pose, 1e-6)
        if code != K.STATUS_OK:
            raise InvalidInputError(
                f"trajectory: the start pose {pose0.tolist()} cannot be assembled with "
                f"theta {theta0.tolist()} ({status_reason(code)})"
            )
        self._start = np.zeros(FK.PHYS_SIZE)
        self._start[FK.P_TH : FK.P_TH + 3] = theta0
        self._start[FK.P_POSE : FK.P_POSE + 3] = pose
        self._start[FK.P_MPOSE : FK.P_MPOSE + 3] = pose  # the first guess of the measured FK
        if self.start == "reference":
            self._start[FK.P_THD : FK.P_THD + 3] = r0[FK.REF_THETA_DOT : FK.REF_THETA_DOT + 3]

    def _reference_rows(self, t: np.ndarray) -> np.ndarray:
        """(T, REF_SIZE): pose_d, theta_d, theta_dot_d, pose_rate_d, theta_ddot_d at the
        times t [s] (``FK.REF_*``)."""
        pose_d, theta_d, theta_dot_d, theta_ddot_d = joint_reference(
            self.params, self.trajectory, t
        )
        rate_d = self.trajectory.velocity(t)
        return np.concatenate([pose_d, theta_d, theta_dot_d, rate_d, theta_ddot_d], axis=-1)

    # ------------------------------------------------------------------ chunks
    def _fill_disturbance(self, idx: np.ndarray) -> None:
        """Evaluate the disturbance of robots ``idx`` ahead from their current step."""
        if idx.size == 0:
            return
        starts = self.istate[idx, FK.I_STEP]
        t = (starts[:, None] + np.arange(self._chunk)) * self.dt  # (m, L) [s]
        harmonic = self._is_harmonic[idx]
        if np.any(harmonic):
            robots = idx[harmonic]
            # robots with bitwise the same coefficients and start step (e.g. the paper's
            # disturbance on a batch in lockstep) share one evaluation, broadcast after
            key = np.concatenate(
                [self._harmonic[robots].reshape(len(robots), -1).view(np.int64),
                 starts[harmonic, None]], axis=1,
            )  # fmt: skip
            _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
            h = self._harmonic[robots[first]]  # (u, 4, 3) against t (u, L)
            values = harmonic_torque(*(h[:, q, None, :] for q in range(4)), t[harmonic][first])
            self.dist[robots] = values[inverse.reshape(-1)]
        for k in np.flatnonzero(~harmonic):
            i = idx[k]
            self.dist[i] = self.disturbances[i](t[k])
        self.istate[idx, FK.I_DIST_START] = starts

    def _fill_reference(self, idx: np.ndarray) -> None:
        if self.periodic_table or self._whole_run or idx.size == 0:
            return
        starts = self.istate[idx, FK.I_STEP]
        length = self.ref.shape[1]
        t = (starts[:, None] + np.arange(length)) * self.dt
        self.ref[idx] = self._reference_rows(t.ravel()).reshape(len(idx), length, FK.REF_SIZE)
        self.istate[idx, FK.I_REF_START] = starts

    # ------------------------------------------------------------------ episodes
    def reset(self, mask: np.ndarray, rngs, reset_learning: bool = False) -> None:
        """Start a new episode for the robots in ``mask`` (N,) bool, drawing their random
        choices from ``rngs`` (one numpy Generator per True entry, in order): first the
        disturbance (``disturbance.sample(rng)``), then a random initial IN, then (a
        non-ideal ``realism``) the robot's episode: :meth:`Randomization.draw` if
        ``randomize`` is on, then the noise key (:meth:`_draw_realism`)."""
        idx = np.flatnonzero(mask)
        # IN restarts from its initial value unless AFCAIL keeps a learned one
        restore = mask & (~self.ever_reset | (not self.keep_learned_inertia) | reset_learning)
        # every draw first (an error leaves the robots as they were), then the commit
        draws, episodes = [], {}
        for k, i in enumerate(idx):
            rng = rngs[k]
            d = self.disturbance_spec.sample(rng)
            inertia = None
            if self.has_inertia:
                if isinstance(self._initial_inertia_spec, str):  # "random": a new draw
                    if restore[i]:
                        lo, hi = self.law.module.random_range(self.law_config)
                        inertia = rng.uniform(lo, hi, size=3)
                else:
                    inertia = self._initial_inertia_spec
            if not self.realism.is_ideal:  # drawn after the scenario's draws: ideal unchanged
                episodes[i] = self._draw_realism(rng)
            draws.append((i, d, harmonic_coefficients(d), inertia))
        for i, d, coefficients, inertia in draws:
            self.disturbances[i] = d
            self._is_harmonic[i] = coefficients is not None
            if coefficients is not None:
                self._harmonic[i] = coefficients
            if inertia is not None:
                self.initial_inertia[i] = inertia
        if self.has_inertia:
            m = self.law.module
            self.ctrl[mask, m.S_IN0 : m.S_IN0 + 3] = self.initial_inertia[mask]
            self.ctrl[restore, m.S_IN : m.S_IN + 3] = self.initial_inertia[restore]
        obj = self.controller_object
        if obj is not None:  # its own reset (a compiled object resets the shared rows)
            obj.reset(mask if obj.num_robots is not None else None)
        if obj is None or self._python:
            law_registry.token_module(self._token).reset(self.ctrl, mask, self.law_config)
        self.phys[idx] = self._start
        for i, (plant, ep, pk, start, extras, cfg) in episodes.items():
            self.episode_params[i], self.episode_realism[i] = plant, ep
            self.phys[i] = start
            if self._pk_all.shape[0]:
                self._pk_all[i] = pk
            if extras is not None:
                self._X[i] = extras
            if cfg is not None:
                self._scfg[i] = cfg
                _sensing.reset_state(cfg, self._sst[i], start[FK.P_TAU : FK.P_TAU + 3])
        self.istate[idx] = 0
        self.ever_reset[idx] = True
        self._fill_disturbance(idx)
        self._fill_reference(idx)
        plant, chain = self._plant_arrays
        FK.observe_batch(plant, (self.ecfg, self.ref, self.dist), (self.phys, self.istate), chain,
                         self.ctrl, mask, self.obs, self.out)  # fmt: skip

    @property
    def _plant_arrays(self) -> tuple:
        """The ``plant`` and ``chain`` records of the kernels (:mod:`rrr3_gym.envs._frame_layout`)."""
        return (self._pk, self._pk_all, self._X), (self._scfg, self._sst)

    def step(self, action: np.ndarray, active: np.ndarray | None = None) -> int:
        """One agent step of every running robot under ``action`` (N, 3) (clipped to
        [-1, 1] in the kernel); ``active`` (N,) bool: only these robots step (the others
        keep their state and outputs, e.g. robots being autoreset). Returns the number of
        robots that failed in this step. Raises InvalidInputError for non-finite actions,
        changing nothing."""
        if active is None:
            active = self._all
        else:
            active = np.asarray(active)
            if active.dtype != np.bool_ or active.shape != (self.num_envs,):
                raise InvalidInputError(
                    f"active must be None or a bool array of shape ({self.num_envs},), got "
                    f"{active!r}"
                )
        if self._python:
            return self._step_python(action, active)
        return self._step_kernel(action, active, self.ecfg, self._rec)

    def _step_kernel(self, action, active, ecfg, rec) -> int:
        if rec.shape[0]:
            rec[:] = 0.0
        plant, chain = self._plant_arrays
        args = (
            plant, (self._kernel_law, self.ccfg, self.ctrl), (ecfg, self.ref, self.dist),
            (self.phys, self.istate), chain,
            (action, active, self.obs, self.out, rec, self.flags, self._due),
        )  # fmt: skip
        if self._adaptive and not self._both_compiled:
            # the probe alternates the two kernels from the second step on: compile (or load
            # from the cache) both in the first, so that no step after it compiles
            types = tuple(numba.typeof(a) for a in args)
            FK.frame_batch.compile(types)
            FK.frame_batch_parallel.compile((*types, numba.int64))
            self._both_compiled = True
        threads = self._choose_threads() if self._adaptive else self._use_threads
        start = time.perf_counter() if self._adaptive else 0.0
        if threads:
            # a few chunks per thread balance robots that fail (and stop) early
            FK.frame_batch_parallel(*args, 4 * numba.get_num_threads())
        else:
            FK.frame_batch(*args)
        if self._adaptive:
            self._record_time(threads, time.perf_counter() - start)
        flags = self.flags
        if flags[FK.F_BAD_ACTION]:
            raise InvalidInputError(
                f"action must be finite (Box(-1, 1, (3,)); out-of-range values are clipped), "
                f"got {np.asarray(action).tolist()}"
            )
        if flags[FK.F_DIST_REFILL]:
            self._fill_disturbance(np.flatnonzero(self._due & FK.DUE_DIST))
        if flags[FK.F_REF_REFILL]:
            self._fill_reference(np.flatnonzero(self._due & FK.DUE_REF))
        if self._records is not None and ecfg is self.ecfg:
            self._records.append(rec.copy())
        return int(flags[FK.F_FAILED])

    def _step_python(self, action, active) -> int:
        """A Python controller object (:attr:`controller_object`): one kernel call per
        physics step, the object called before each with the measurement of that step; the
        reward's effort term is the mean over the frame (as the compiled frame's)."""
        obj, n = self.controller_object, self.num_envs
        if not np.all(np.isfinite(np.asarray(action, dtype=np.float64))):
            self._step_kernel(action, active, self._ecfg_one, self._rec[:1])  # raises
        effort = np.zeros(n)
        failed = 0
        rec = np.zeros((1 if self._records is not None else 0, n, FK.REC_SIZE))
        frame = []
        for _ in range(self.frame_skip):
            k = self.istate[:, FK.I_STEP]
            row = self.ref[0 if self.ref.shape[0] == 1 else slice(None)]
            kr = (
                k % self.ref.shape[1] if self.periodic_table else k - self.istate[:, FK.I_REF_START]
            )
            r = row[kr] if self.ref.shape[0] == 1 else row[np.arange(n), kr]
            phys = self.phys
            pose = phys[:, FK.P_MPOSE : FK.P_MPOSE + 3]  # what the controller sees
            pe = np.sqrt(np.sum((pose[:, :2] - r[:, FK.REF_POSE : FK.REF_POSE + 2]) ** 2, axis=1))
            one = obj.num_robots is None
            pick = (lambda a: a[0]) if one else (lambda a: a)  # noqa: E731
            tau = obj(
                pick(k * self.dt), pick(phys[:, FK.P_MTH : FK.P_MTH + 3]),
                pick(phys[:, FK.P_MTHD : FK.P_MTHD + 3]),
                pick(phys[:, FK.P_MTHDD : FK.P_MTHDD + 3]),
                pick(phys[:, FK.P_MTAU : FK.P_MTAU + 3]),
                pick(r[:, FK.REF_THETA : FK.REF_THETA + 3]),
                pick(r[:, FK.REF_THETA_DOT : FK.REF_THETA_DOT + 3]),
                pick(r[:, FK.REF_THETA_DDOT : FK.REF_THETA_DDOT + 3]),
                position_error=pick(pe), pose=pick(pose.copy()),
            )  # fmt: skip
            tau = np.asarray(tau, dtype=np.float64).reshape(-1, 3)
            if tau.shape != (n, 3) or not np.all(np.isfinite(tau)):
                raise InvalidInputError(
                    f"controller returned {tau.tolist()}; expected finite joint torques [Nm] of "
                    f"shape {(3,) if one else (n, 3)}"
                )
            self.ctrl[:, _external_law.S_TORQUE : _external_law.S_TORQUE + 3] = tau
            failed += self._step_kernel(action, active, self._ecfg_one, rec)
            effort += self.out[:, FK.O_R_EFF]
            if rec.shape[0]:
                frame.append(rec[0].copy())
        r_eff = effort / self.frame_skip
        ok = active & (self.status == K.STATUS_OK)
        self.out[ok, FK.O_R_EFF] = r_eff[ok]
        self.out[ok, FK.O_REWARD] = self.out[ok, FK.O_R_POS] + self.out[ok, FK.O_R_ORI] + r_eff[ok]
        if self._records is not None:
            self._records.append(np.stack(frame))
        return failed

    # ------------------------------------------------------------------ physics-rate rows
    def start_recording(self) -> None:
        """Record one row per robot and physics step from the next step on
        (:data:`rrr3_gym.envs._frame_kernel.REC_SIZE` fields ``REC_*``), until
        :meth:`take_records`."""
        if not self._python:
            self._rec = np.zeros((self.frame_skip, self.num_envs, FK.REC_SIZE))
        self._records = []

    def take_records(self) -> np.ndarray:
        """The rows recorded since :meth:`start_recording`, (physics steps, N, REC_SIZE)
        (rows of robots that were not running are zero: ``REC_PRE_OK`` 0), and stop."""
        rows = self._records or []
        self._records = None
        self._rec = np.zeros((0, self.num_envs, FK.REC_SIZE))
        if not rows:
            return np.zeros((0, self.num_envs, FK.REC_SIZE))
        return np.concatenate(rows, axis=0)

    def _choose_threads(self) -> bool:
        """``parallel=None``: alternate during a probe, else the faster of the last one."""
        phase = self._steps_done % REPROBE_EVERY
        if phase < 2 * PROBE_STEPS:
            return bool(phase % 2)
        return self._use_threads

    def _record_time(self, threads: bool, seconds: float) -> None:
        phase = self._steps_done % REPROBE_EVERY
        self._steps_done += 1
        if phase < 2 * PROBE_STEPS:
            self._timing[threads].append(seconds)
            if phase == 2 * PROBE_STEPS - 1:
                # the slowest sample of each is dropped (compilation, a hiccup of the machine)
                serial, parallel = (
                    sorted(self._timing[k])[: PROBE_STEPS - 1] for k in (False, True)
                )
                self._use_threads = sum(parallel) < sum(serial)
                self._timing = {False: [], True: []}

    # ------------------------------------------------------------------ views
    @property
    def status(self) -> np.ndarray:
        return self.istate[:, FK.I_STATUS]

    @property
    def time(self) -> np.ndarray:
        """(N,) time since each robot's reset [s]."""
        return self.istate[:, FK.I_STEP] * self.dt

    def termination_reason(self, i: int) -> str | None:
        code = int(self.istate[i, FK.I_STATUS])
        return None if code <= 0 else status_reason(code)

    @property
    def inertia(self) -> np.ndarray:
        """(N, 3) current IN [kg m^2] (laws with an estimated inertia)."""
        return self.ctrl[:, self._s_in : self._s_in + 3]

    @property
    def learning(self) -> np.ndarray:
        """(N,) bool: IN is being learned (AFCAIL; always False for AFC)."""
        if not self.learns:
            return np.zeros(self.num_envs, dtype=bool)
        return self.ctrl[:, self._s_learning] != 0.0
