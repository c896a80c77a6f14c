"""The batched core shared by :class:`~rrr3_gym.envs.rrr3_track.RRR3TrackEnv` (N = 1),
:class:`~rrr3_gym.envs.vector.RRR3TrackVectorEnv` (N robots) and
:func:`rrr3_gym.closed_loop.run_closed_loop`, so that N batched envs equal N single envs by
construction.

:class:`TrackingCore` is configured by one :class:`~rrr3_gym.envs.configs.EnvConfig`
(validated there, once) and composes four parts, each with one job:

- the plant (:class:`~rrr3_gym.envs.plant.PlantPart`): the nominal robot, its realism and
  each robot's drawn plant and extras;
- the signal chain (:class:`~rrr3_gym.envs.signal_chain.SignalChain`): sensors and actuators;
- the law binding (:class:`~rrr3_gym.envs.law_binding.LawBinding`): which law the kernel runs,
  its configuration and state;
- the task (:class:`~rrr3_gym.envs.task.TaskPart`): the reference and disturbance tables
  and the start state.

It holds the state of N robots in flat arrays and advances all of them with ONE compiled
call per agent step (:func:`rrr3_gym.envs._frame_kernel.frame_batch`): ``frame_skip`` x
(measurement, base controller, RK4) per robot. Ideal, the plant and signal-chain rows are
empty and the kernel runs the ideal loop bitwise.
"""

from __future__ import annotations

import time

import numba
import numpy as np

from controllers import external as _external_law
from rrr3_gym import _kernels as K
from rrr3_gym._validate import is_int
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs import terms as _terms
from rrr3_gym.envs.configs import (  # noqa: F401  (re-exported: where users found them)
    DEFAULT_ACTION_SCALE,
    DEFAULT_RESIDUAL_SCALE,
    STARTS,
    EnvConfig,
    TrackingReward,
    controllers,
)
from rrr3_gym.envs.law_binding import LawBinding
from rrr3_gym.envs.plant import PlantPart
from rrr3_gym.envs.signal_chain import SignalChain
from rrr3_gym.envs.task import CHUNK_FRAMES, MAX_TABLE_STEPS, TaskPart  # noqa: F401
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.simulator import status_reason

__all__ = ["TrackingCore", "TrackingReward", "controllers", "STARTS", "CHUNK_FRAMES",
           "kernel_config"]  # fmt: skip

INFO_FIELDS = (
    ("tracking_error", FK.O_POSITION_ERROR, 1),
    ("orientation_error", FK.O_ORIENTATION_ERROR, 1),
    ("joint_error", FK.O_JOINT_ERROR, 3),
    ("measured_joint_error", FK.O_MEASURED_JOINT_ERROR, 3),
    ("torque", FK.O_TORQUE, 3),
    ("disturbance", FK.O_DISTURBANCE, 3),
    *((key, offset, 1) for _, key, offset in _terms.REWARD_TERMS),
)
"""Info entries read from the kernel's ``out`` rows: (key, offset, size), size 1 a scalar;
with a base controller also ``base_torque`` (:attr:`TrackingCore.info_fields`)."""
PARALLEL_MIN_ENVS = 16
"""``parallel=None`` considers numba threads from this batch size on (two lane blocks); the
probe then keeps whichever is faster. Threads split the robots in whole blocks of
``rrr3_gym._kernels.LANES``, so one block cannot use two (measured here per robot-frame,
AFCAIL: 8 robots 6.7 us serial vs 8.1 with threads; 16 robots 5.3 vs 4.1)."""
PROBE_STEPS = 3
"""``parallel=None``: steps timed with and without threads before choosing."""
REPROBE_EVERY = 2000
"""``parallel=None``: steps between two probes (the machine's load changes)."""
STATUS_CONSTRAINT = 100
"""A robot's status after a step that violated a constraint with ``done_on_violation``
(no kernel code: the kernels only skip a robot whose status is not OK)."""
_SAFETY_QUANTITIES = tuple(
    (FK.O_QUANTITIES + k, reduce, neutral)
    for k, (_, reduce, _, safety, neutral, _) in enumerate(FK.QUANTITIES)
    if safety
)
"""(offset in ``out``, reduction over the frame, neutral value) of each safety quantity."""


def kernel_config(task: TaskPart, law: LawBinding, plant: PlantPart, signal: SignalChain):
    """The frame kernel's configuration vector ``ecfg`` (layout ``FK.E_*``): the steps, the
    action's Nm per unit, the reward, the phase, the plant and signal-chain switches and the
    law's observation fields (source offset and scale of each entry)."""
    cfg, rw = task.config, task.config.reward
    obs_map = [v for _, src, size, scale, _ in law.observation
               for q in range(size) for v in (src + q if src >= 0 else -1, scale)]  # fmt: skip
    ecfg = np.zeros(FK.E_OBS_MAP + len(obs_map))
    ecfg[FK.E_FS] = cfg.frame_skip
    ecfg[FK.E_DT] = cfg.dt
    ecfg[FK.E_GAIN] = law.scale
    for offset, name in FK.ECFG_REWARD:
        ecfg[offset] = getattr(rw, name)
    ecfg[FK.E_PHASE_PERIOD] = task.phase_period
    ecfg[FK.E_REF_PERIODIC] = 1.0 if task.periodic_table else 0.0
    ecfg[FK.E_REAL] = 1.0 if signal.active else 0.0
    ecfg[FK.E_PLANT] = plant.flags
    ecfg[FK.E_SAFETY] = 1.0 if task.config.constraints.active else 0.0
    ecfg[FK.E_OBS_COUNT] = len(obs_map) // 2
    ecfg[FK.E_OBS_MAP :] = obs_map
    return ecfg


class TrackingCore:
    """N robots tracking one trajectory, each with its own disturbance, base controller
    state and episode clock, configured by ``config`` (an :class:`EnvConfig`) or by the
    envs' flat keyword arguments (``**kwargs``, documented in
    :class:`~rrr3_gym.envs.rrr3_track.RRR3TrackEnv`; :meth:`EnvConfig.from_kwargs`), not
    both. ``parallel``: split the robots over numba threads (True), not (False), or
    ``None``: from :data:`PARALLEL_MIN_ENVS` robots on, whichever of the two is faster,
    timed on :data:`PROBE_STEPS` steps each and again every :data:`REPROBE_EVERY` steps (on
    a shared machine threads can be slower than one core). Every robot's result is bitwise
    the same either way, so the choice never changes a rollout. ``reference_steps``: one
    reference table over a run of that many physics steps (``run_closed_loop``)."""

    def __init__(self, num_envs: int, config: EnvConfig | None = None, *, parallel=None,
                 reference_steps=None, **kwargs) -> None:  # fmt: skip
        if not is_int(num_envs) or num_envs < 1:
            raise InvalidInputError(f"num_envs must be a positive int, got {num_envs!r}")
        if config is None:
            config = EnvConfig.from_kwargs(**kwargs)
        elif kwargs:
            raise InvalidInputError(
                f"TrackingCore: give config or keyword arguments, not both (got config and "
                f"{sorted(kwargs)})"
            )
        elif not isinstance(config, EnvConfig):
            raise InvalidInputError(f"config must be an EnvConfig, got {type(config).__name__}")
        if parallel not in (None, True, False):
            raise InvalidInputError(f"parallel must be None, True or False, got {parallel!r}")
        self.config = config
        self.num_envs = n = int(num_envs)
        self.frame_skip, self.dt = config.task.frame_skip, config.task.dt
        self.plant = PlantPart(config.robot, n, self.dt)
        self.signal = SignalChain(config.robot.realism, n, self.dt)
        self.law_binding = LawBinding(config.action, n, self.plant.params)
        self.task = TaskPart(config.task, self.plant.params, n, reference_steps)
        self.ecfg = kernel_config(self.task, self.law_binding, self.plant, self.signal)
        self.info_fields = INFO_FIELDS + (
            (("base_torque", FK.O_BASE_TORQUE, 3),) if self.law_binding.base else ()
        )
        self.constraints = config.task.constraints
        self.constraint_names = tuple(name for name, _ in self.constraints.limits)
        """The terms that are on, in the order of ``constraint_values``."""
        self._adaptive = parallel is None and n >= PARALLEL_MIN_ENVS
        self._both_compiled = False
        self._use_threads = bool(parallel)
        self._steps_done = 0
        self._timing = {False: [], True: []}
        self._allocate(n)

    def _allocate(self, n: int) -> None:
        """The per-robot arrays the kernel reads and writes (the parts' own rows are theirs)."""
        self.phys = np.zeros((n, FK.PHYS_SIZE))
        self._rec = np.zeros((0, n, FK.REC_SIZE))  # physics-rate rows: start_recording()
        self._records: list | None = None
        if self.law_binding.python:
            self._ecfg_one = self.ecfg.copy()  # one physics step per kernel call
            self._ecfg_one[FK.E_FS] = 1
        self.istate = np.zeros((n, FK.ISTATE_SIZE), dtype=np.int64)
        self.istate[:, FK.I_STATUS] = -1  # not reset yet
        self.obs = np.zeros((n, self.obs_size))
        self.out = np.zeros((n, FK.OUT_SIZE))
        self.flags = np.zeros(FK.FLAGS_SIZE, dtype=np.int64)
        self._due = np.zeros(n, dtype=np.int8)  # FK.DUE_* bits, written by the kernel
        self.ever_reset = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)  # ``step(active=None)``: every robot
        terms = len(self.constraint_names)
        self.constraint_values = np.full((n, terms), -np.inf)
        """(N, T) the worst g of each term (``constraint_names``) over the last step."""
        self.costs = np.zeros((n, terms))
        """(N, T) cost_<term> of the last step (``Constraints.cost``)."""

    # ------------------------------------------------------------------ the parts' views
    # (the names the envs, the agents and the tests read)
    params = property(lambda self: self.plant.params, doc="The nominal RRR3Params.")
    realism = property(lambda self: self.plant.realism, doc="The resolved Realism.")
    episode_params = property(lambda self: self.plant.episode_params)
    episode_realism = property(lambda self: self.plant.episode_realism)
    _pk = property(lambda self: self.plant.pk)
    _pk_all = property(lambda self: self.plant.pk_all)
    _X = property(lambda self: self.plant.X)
    _scfg = property(lambda self: self.signal.cfg)
    _sst = property(lambda self: self.signal.state)
    _real = property(lambda self: self.signal.active)
    reward = property(lambda self: self.config.task.reward, doc="The TrackingReward.")
    start = property(lambda self: self.config.task.start)
    trajectory = property(lambda self: self.task.trajectory)
    disturbance_spec = property(lambda self: self.task.disturbance_spec)
    disturbances = property(lambda self: self.task.disturbances)
    phase_period = property(lambda self: self.task.phase_period)
    periodic_table = property(lambda self: self.task.periodic_table)
    ref = property(lambda self: self.task.ref)
    dist = property(lambda self: self.task.dist)
    _harmonic = property(lambda self: self.task.harmonic)
    _is_harmonic = property(lambda self: self.task.is_harmonic)
    controller = property(lambda self: self.law_binding.controller)
    controller_object = property(lambda self: self.law_binding.controller_object)
    law = property(lambda self: self.law_binding.law)
    law_config = property(lambda self: self.law_binding.law_config)
    has_inertia = property(lambda self: self.law_binding.has_inertia)
    learns = property(lambda self: self.law_binding.learns)
    keep_learned_inertia = property(lambda self: self.law_binding.keep_learned_inertia)
    initial_inertia = property(lambda self: self.law_binding.initial_inertia)
    ctrl = property(lambda self: self.law_binding.ctrl)
    inertia = property(lambda self: self.law_binding.inertia)
    learning = property(lambda self: self.law_binding.learning)

    @property
    def residual_scale(self) -> float | None:
        """[Nm] per action unit of the residual added to the base controller's torque (the
        ``residual_scale`` keyword, default DEFAULT_RESIDUAL_SCALE); None without a base
        controller (``controller=None``): there is no residual, the action is the torque
        (:attr:`action_scale`), and a default here would be a scale nothing applies."""
        return self.law_binding.scale if self.law_binding.base else None

    @property
    def action_scale(self) -> float | None:
        """[Nm] per action unit of the joint torque with ``controller=None`` (the
        ``action_scale`` keyword, default DEFAULT_ACTION_SCALE); None with a base controller
        (the action is a residual: :attr:`residual_scale`)."""
        return None if self.law_binding.base else self.law_binding.scale

    @property
    def obs_fields(self) -> tuple:
        return FK.obs_fields(self.law_binding.observation)

    @property
    def obs_size(self) -> int:
        return FK.OBS_BASE_SIZE + sum(size for _, _, size, _, _ in self.law_binding.observation)

    # ------------------------------------------------------------------ episodes
    def reset(self, mask: np.ndarray, rngs, reset_learning: bool = False) -> None:
        """Start a new episode for the robots in ``mask`` (N,) bool, drawing their random
        choices from ``rngs`` (one numpy Generator per True entry, in order): first the
        disturbance (``disturbance.sample(rng)``), then a random initial IN, then (a
        non-ideal ``realism``) the robot's episode: :meth:`Randomization.draw` if
        ``randomize`` is on, then the noise key (:meth:`_draw_realism`)."""
        idx = np.flatnonzero(mask)
        lb, task, plant = self.law_binding, self.task, self.plant
        # IN restarts from its initial value unless AFCAIL keeps a learned one
        restore = mask & (~self.ever_reset | (not lb.keep_learned_inertia) | reset_learning)
        # every draw first (an error leaves the robots as they were), then the commit; the
        # realism is drawn after the scenario's draws, so an ideal run draws as it always did
        draws, episodes = [], {}
        for k, i in enumerate(idx):
            rng = rngs[k]
            draws.append((i, *task.draw(rng), lb.draw(rng, restore[i])))
            if not plant.realism.is_ideal:
                episode = plant.draw(rng, task.start)
                episodes[i] = (episode, self.signal.draw(rng, episode[1]))
        for i, d, coefficients, inertia in draws:
            task.commit(i, d, coefficients)
            if inertia is not None:
                lb.initial_inertia[i] = inertia
        lb.reset(mask, restore)
        self.phys[idx] = task.start
        for i, ((plant_i, ep, pk, start, extras), cfg) in episodes.items():
            plant.commit(i, plant_i, ep, pk, extras)
            self.phys[i] = start
            self.signal.commit(i, cfg, start[FK.P_TAU : FK.P_TAU + 3])
        self.istate[idx] = 0
        self.ever_reset[idx] = True
        task.fill_disturbance(idx, self.istate)
        task.fill_reference(idx, self.istate)
        plant_rec, chain = self._plant_arrays
        FK.observe_batch(plant_rec, (self.ecfg, self.ref, self.dist), (self.phys, self.istate),
                         chain, self.ctrl, mask, self.obs, self.out)  # fmt: skip
        if self.constraints.active:  # no step yet: the quantities' neutral values, no cost
            for offset, _, neutral in _SAFETY_QUANTITIES:
                self.out[idx, offset] = neutral
            self._evaluate_constraints(mask, terminate=False)

    @property
    def _plant_arrays(self) -> tuple:
        """The ``plant`` and ``chain`` records of the kernels (:mod:`rrr3_gym.envs._frame_layout`)."""
        p, s = self.plant, self.signal
        # plain tuples in the order of FK.PlantRecord's / FK.ChainRecord's fields (the
        # kernels name them: a named tuple argument costs more in numba's dispatcher)
        return (p.pk, p.pk_all, p.X), (s.cfg, s.state)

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
        if self.law_binding.python:
            failed = self._step_python(action, active)
        else:
            failed = self._step_kernel(action, active, self.ecfg, self._rec)
        if self.constraints.active:
            failed += self._evaluate_constraints(active, self.constraints.done_on_violation)
        return failed

    def _evaluate_constraints(self, mask: np.ndarray, terminate: bool) -> int:
        """The constraint values and costs of the robots in ``mask`` from their frame's
        quantities (:func:`rrr3_gym.envs.terms.costs`); ``terminate``: a running robot that
        violated one gets STATUS_CONSTRAINT. Returns how many did."""
        c = self.constraints
        g, cost = _terms.costs(self.out, c.limits, c.cost)
        if not mask.all():
            g, cost = g[mask], cost[mask]
        self.constraint_values[mask] = g
        self.costs[mask] = cost
        if not terminate:
            return 0
        ended = np.zeros(self.num_envs, dtype=bool)
        ended[mask] = (g > 0.0).any(axis=1)
        ended &= self.istate[:, FK.I_STATUS] == K.STATUS_OK
        self.istate[ended, FK.I_STATUS] = STATUS_CONSTRAINT
        return int(ended.sum())

    @property
    def cost(self) -> np.ndarray:
        """(N,) the cost of the last step: the sum of its per-term costs."""
        return self.costs.sum(axis=1)

    def cost_info(self, i) -> dict:
        """The cost entries of ``info`` for robot ``i`` (an int: scalars, (T,) values) or
        robots ``i`` (a slice: (N,) arrays, (N, T) values): ``cost``, ``cost_<term>``,
        ``constraint_values``, ``constraint_violation``."""
        one = not isinstance(i, slice)
        scalar = float if one else np.copy
        info = {"cost": scalar(self.cost[i])}
        for k, name in enumerate(self.constraint_names):
            info[f"cost_{name}"] = scalar(self.costs[i, k])
        info["constraint_values"] = self.constraint_values[i].copy()
        info["constraint_violation"] = int(self.violation[i]) if one else self.violation[i]
        return info

    @property
    def violation(self) -> np.ndarray:
        """(N,) int 0/1: some term's worst g over the last step was > 0."""
        return (self.constraint_values > 0.0).any(axis=1).astype(np.int64)

    def _step_kernel(self, action, active, ecfg, rec) -> int:
        if rec.shape[0]:
            rec[:] = 0.0
        plant, chain = self._plant_arrays
        # the records of FK.RECORDS as plain tuples, each in its fields' order
        args = (
            plant, (self.law_binding.kernel_law, self.law_binding.ccfg, self.ctrl),
            (ecfg, self.ref, self.dist), (self.phys, self.istate), chain,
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
            self.task.fill_disturbance(np.flatnonzero(self._due & FK.DUE_DIST), self.istate)
        if flags[FK.F_REF_REFILL]:
            self.task.fill_reference(np.flatnonzero(self._due & FK.DUE_REF), self.istate)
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
        safe = self.constraints.active
        reduced = {o: np.full(n, v) for o, _, v in _SAFETY_QUANTITIES} if safe else {}
        q_effort = np.zeros(n)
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
            q_effort += self.out[:, FK.O_QUANTITIES + FK.Q_EFFORT]
            for o, how, _ in _SAFETY_QUANTITIES if safe else ():  # one physics step a call
                reduced[o] = (np.maximum if how == "max" else np.minimum)(
                    reduced[o], self.out[:, o]
                )
            if rec.shape[0]:
                frame.append(rec[0].copy())
        r_eff = effort / self.frame_skip
        self.out[active, FK.O_QUANTITIES + FK.Q_EFFORT] = q_effort[active] / self.frame_skip
        for o, value in reduced.items():
            self.out[active, o] = value[active]
        ok = active & (self.status == K.STATUS_OK)
        self.out[ok, FK.O_R_EFF] = r_eff[ok]
        self.out[ok, FK.O_REWARD] = self.out[ok, FK.O_R_POS] + self.out[ok, FK.O_R_ORI] + r_eff[ok]
        if self._records is not None:
            self._records.append(np.stack(frame))
        return failed

    # ------------------------------------------------------------------ physics-rate rows
    def start_recording(self) -> None:
        """Record one row per robot and physics step from the next step on
        (:data:`rrr3_gym.envs.layout.REC_SIZE` fields ``REC_*``), until
        :meth:`take_records`."""
        if not self.law_binding.python:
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

    def termination_reason(self, i: int) -> str:
        """Why robot i's episode terminated (``"singular"``, ...), or ``""`` while it runs:
        ``info`` never holds None (clients that batch or convert info need one type)."""
        code = int(self.istate[i, FK.I_STATUS])
        if code == STATUS_CONSTRAINT:
            return "constraint"
        return "" if code <= 0 else status_reason(code)
