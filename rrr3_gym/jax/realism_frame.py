"""The realistic robot's agent step in JAX: :class:`RealisticFrame`, jax-core's
:class:`rrr3_gym.jax.frame.Frame` with the parts of :mod:`rrr3_gym.jax.realism` plugged into
its hooks, in the numba frame's order (:mod:`rrr3_gym.envs._frame_kernel`,
:mod:`rrr3_gym.envs._frame_measure`). Per physics step k (t_k = k dt):

0. the payload's switch at t_k (:func:`realism.payload_on`) and, at the step of a pick-up,
   the momentum-conserving jump of the rates (:func:`realism.pickup_rates`, from the
   robot's own M at the committed state); the dynamics of the state are then re-evaluated
   with the payload on;
1. the plant's true theta_ddot under the previous applied torque plus d(t_k), friction and
   payload included (:meth:`RealisticFrame.dynamics` at every evaluation: the measurement
   and RK4's four stages, at each stage's own rates);
2. the sensors (:func:`realism.sense`: quantization, encoder / rate / accelerometer noise,
   bias, low-pass, sensing latency) on (theta, theta_dot, theta_ddot, tau_{k-1}), the pose
   the law knows by FK of the measured theta on the NOMINAL geometry (Newton warm from the
   last measured pose), and at an observation the measured platform Jacobian there;
3. the law on the measured signals, then the actuators (:func:`realism.actuate`: command
   latency, torque limit, motor lag) turn base + gain * action into the applied torque;
4. RK4 on the episode's own robot (its drawn parameters ``pk``).

The noise of step k is numba's counter-based draw from the episode's noise key
(:func:`realism.counter_noise`, ``noise="counter"``, the default): a robot with the numba
robot's key measures what the numba robot measures. ``noise="random"`` draws it from the
episode's ``jax.random`` key instead (the same distribution, another stream).

Each episode's robot (``Chain.pk``, ``.X``, ``.cfg``: the packed parameters, the plant
extras and the signal chain's configuration with its noise key) is drawn by
:meth:`RealisticFrame.reset` (:func:`realism.draw_robot`, the numba draw's distributions)
or injected by :meth:`RealisticFrame.reset_with` (e.g. the numba env's own draw, for a
parity check).

Deviations from the numba frame, all outside a run that succeeds: a drawn robot that
cannot be assembled at the start angles starts with a failure status (numba raises
InvalidParameterError at the reset); a singular measured platform Jacobian is detected as
a non-finite J (numba: its 3x3 solve's pivot test).
"""

from __future__ import annotations

import contextlib
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from rrr3_gym import _kernels as K
from rrr3_gym import _sensing as S
from rrr3_gym.envs import _frame_layout as FL
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.jax import realism as rj
from rrr3_gym.jax.frame import Frame, PhysState
from rrr3_gym.jax.kinematics import first_failure, forward_kinematics, platform_jacobian

__all__ = ["Chain", "RealisticFrame", "numba_robot"]

NOISE_MODES = ("counter", "random")


class Chain(NamedTuple):
    """The realistic part of a robot's state (``PhysState.chain``; a pytree)."""

    pk: jax.Array  # (NPK,) the episode's robot (RRR3Params.packed layout)
    X: jax.Array  # (NX,) its plant extras (friction, payload; realism.plant_extras layout)
    cfg: jax.Array  # (CONFIG_SIZE,) its signal chain's configuration, noise key included
    st: jax.Array  # (STATE_SIZE,) the signal chain's state (rings, filter, drive torque)
    on: jax.Array  # () bool: the payload is on in the current physics step
    mpose: jax.Array  # (3,) the last measured pose (the measured FK's guess)
    sensed: jax.Array  # () int64: the physics step whose measurement ``cache`` holds (-1)
    cache: tuple  # that measurement: theta, theta_dot, theta_ddot, tau, pose, J (9,), status
    key: jax.Array  # the episode's jax.random key's data (noise="random"; jnp.where-able)


def _key_data(key):
    """The raw uint32 data of a ``jax.random`` key (typed or legacy)."""
    key = jnp.asarray(key)
    if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    return key


def _upper(M):
    return jnp.stack([M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2]])


def _full(m):
    return jnp.stack([m[0:3], jnp.stack([m[1], m[3], m[4]]), jnp.stack([m[2], m[4], m[5]])])


def numba_robot(core, i: int = 0) -> tuple:
    """(pk, X, cfg) of robot ``i`` of a reset numba ``core`` (a :class:`TrackingCore`): its
    drawn parameters, its plant extras and its signal-chain row with the episode's noise key
    (the nominal rows where the numba env keeps none), for :meth:`RealisticFrame.reset_with`."""
    import numpy as np

    from rrr3_gym.jax.realism import robot_draw_config

    nominal = robot_draw_config(core.plant.params, core.realism, core.dt)
    pflags = int(core.ecfg[FL.E_PLANT])
    pk = core.plant.pk_all[i] if pflags & K.PLANT_PER_LANE else core.plant.pk
    X = core.plant.X[i] if pflags & K.PLANT_EXTRAS else np.asarray(nominal.X)
    cfg = core.signal.cfg[i] if core.ecfg[FL.E_REAL] != 0.0 else np.asarray(nominal.cfg)
    return tuple(np.array(a, dtype=np.float64) for a in (pk, X, cfg))


class RealisticFrame(Frame):
    """:class:`Frame` of a numba ``core`` whose realism is not ideal (module docstring).
    ``noise``: ``"counter"`` (numba's counter-based normals of the episode's key) or
    ``"random"`` (``jax.random`` normals of the episode's key)."""

    def __init__(self, core, law, table_steps: int, noise: str = "counter") -> None:
        if noise not in NOISE_MODES:
            raise InvalidInputError(f"noise must be one of {NOISE_MODES}, got {noise!r}")
        super().__init__(core, law, table_steps)
        self.noise = noise
        ecfg = core.ecfg
        self.real = ecfg[FL.E_REAL] != 0.0  # the law sees the sensors (else the truth)
        pflags = int(ecfg[FL.E_PLANT])
        self.per_robot = bool(pflags & K.PLANT_PER_LANE)
        self.extras = bool(pflags & K.PLANT_EXTRAS)
        self.nominal_pk = self.pk  # the geometry of the law's FK (Frame.pk: core.plant.pk)
        self.draw_config = rj.robot_draw_config(core.plant.params, core.realism, self.dt)
        # the payload's pick-up time is not randomized: a switch during the episode (at > 0)
        # is known here, and without one the dynamics never need re-evaluating at step 0
        self.switches = self.extras and float(self.draw_config.X[K.X_PAT]) > 0.0
        self.start_mpose = jnp.asarray(core.task.start[FL.P_MPOSE : FL.P_MPOSE + 3])

    # ---- the episode's robot
    @contextlib.contextmanager
    def _plant(self, ps):
        """``self.pk`` is the episode's robot while Frame's code runs (it reads self.pk)."""
        saved = self.pk
        self.pk = ps.chain.pk
        try:
            yield
        finally:
            self.pk = saved

    def dynamics(self, ps: PhysState, theta, theta_dot, pose):
        """The episode robot's NOC terms at a state, with the plant extras of its payload
        switch (``ps.chain.on``): M + dM, and h + dh - tau_f (the motor friction at
        ``theta_dot`` moved to h: :func:`realism.plant_extras`), so that the frame's
        M^-1 (tau - h) is the plant's theta_ddot."""
        if not isinstance(ps.chain, Chain):  # Frame.reset's provisional state
            return super().dynamics(ps, theta, theta_dot, pose)
        with self._plant(ps):
            tm = super().dynamics(ps, theta, theta_dot, pose)
        if not self.extras:
            return tm
        c = ps.chain
        J = tm["J"].reshape(3, 3)
        dM, dh, tau_f = rj.plant_extras(c.pk, c.X, c.on, theta, theta_dot, pose, J, tm["bias"])
        return {**tm, "M": tm["M"] + _upper(dM), "h": (tm["h"] + dh) - tau_f}

    def _rk4(self, ps, tau):
        with self._plant(ps):
            return super()._rk4(ps, tau)

    # ---- step 0: the payload's switch and pick-up
    def _begin(self, ps: PhysState) -> PhysState:
        """The payload's switch at t_k and its pick-up (once: only when the switch turns
        on), the dynamics re-evaluated when it changed."""
        if not self.switches:
            return ps
        c = ps.chain
        on, pick = rj.payload_on(c.X, ps.step * self.dt, self.dt)
        pick = pick & ~c.on
        # ps.dyn was evaluated with the payload off: its M is the robot's own (M-)
        M = _full(ps.dyn["M"])
        J = ps.dyn["J"].reshape(3, 3)
        thd = jnp.where(pick, rj.pickup_rates(c.X, M, ps.pose, J, ps.theta_dot), ps.theta_dot)
        new = ps._replace(theta_dot=thd, chain=c._replace(on=on))
        return jax.lax.cond(
            on != c.on,
            lambda p: p._replace(dyn=self.dynamics(p, p.theta, p.theta_dot, p.pose)),
            lambda p: p,
            new,
        )

    def _physics_step(self, carry, x):
        ps, *rest = carry
        return super()._physics_step((self._begin(ps), *rest), x)

    def observe(self, ps: PhysState):
        """Frame.observe after step 0 at the current step; the state it returns keeps the
        rates and the switch from before the pick-up (as the numba frame stores them: its
        next step applies the pick-up again, to the same numbers), only the signal chain's
        measurement is kept."""
        obs, out, st, po = super().observe(self._begin(ps))
        if self.switches:
            chain = po.chain._replace(on=ps.chain.on)
            po = po._replace(theta_dot=ps.theta_dot, dyn=ps.dyn, chain=chain)
        return obs, out, st, po

    # ---- steps 2-3: the signal chain
    def _noise(self, c: Chain):
        count = c.st[S.S_SCOUNT].astype(jnp.int64)
        if self.noise == "counter":
            return rj.counter_noise(c.cfg, count)
        key = jax.random.wrap_key_data(c.key)
        return rj.draw_noise(jax.random.fold_in(key, count))

    def sense(self, ps: PhysState, theta, theta_dot, theta_ddot, tau, pose, jacobian):
        """What the law and the observation see at step k (module docstring, step 2). The
        frame measures step k twice at an agent step's boundary (its observation, then the
        next frame's first sample); the second call returns the first's measurement (the
        numba frame reuses it) and leaves the chain as it is."""
        if not self.real:
            return super().sense(ps, theta, theta_dot, theta_ddot, tau, pose, jacobian)
        c, k = ps.chain, ps.step
        x = jnp.concatenate([theta, theta_dot, theta_ddot, tau])
        meas, st = rj.sense(c.cfg, c.st, x, self._noise(c))
        m_th = meas[0:3]
        m_pose, fst = forward_kinematics(self.nominal_pk, m_th, c.mpose, K.FK_MAX_JUMP)
        m_J = platform_jacobian(self.nominal_pk, m_th, m_pose).reshape(9)
        # numba checks the measured J only at an observation (k a multiple of frame_skip)
        singular = (k % self.frame_skip == 0) & ~jnp.all(jnp.isfinite(m_J))
        status = first_failure(fst, jnp.where(singular, float(K.STATUS_SINGULAR),
                                              float(K.STATUS_OK)))  # fmt: skip
        fresh = (m_th, meas[3:6], meas[6:9], meas[9:12], m_pose, m_J, status)
        again = c.sensed == k
        out = jax.tree.map(lambda a, b: jnp.where(again, a, b), c.cache, fresh)
        sensed = c._replace(st=st, mpose=m_pose, sensed=k, cache=fresh)
        chain = jax.tree.map(lambda a, b: jnp.where(again, a, b), c, sensed)
        return (*out, ps._replace(chain=chain))

    def actuate(self, ps: PhysState, command):
        """The applied torque of ``command`` [Nm]: command latency, torque limit, motor lag
        (:func:`realism.actuate`)."""
        if not self.real:
            return super().actuate(ps, command)
        c = ps.chain
        tau, st = rj.actuate(c.cfg, c.st, command)
        return tau, ps._replace(chain=c._replace(st=st))

    # ---- episodes
    def reset(self, key) -> PhysState:
        """An episode from the ``jax.random`` key: the law's and disturbance's draws of
        :meth:`Frame.reset`, then the robot (:func:`realism.draw_robot`: parameters,
        extras, signal chain and noise key)."""
        k_frame, k_robot, k_noise = jax.random.split(key, 3)
        return self.reset_with(k_frame, rj.draw_robot(k_robot, self.draw_config), k_noise)

    def reset_with(self, key, robot: tuple, noise_key: Any = None) -> PhysState:
        """The episode of ``robot`` = (pk (NPK,), X (NX,), cfg (CONFIG_SIZE,)) (e.g.
        :func:`numba_robot` of a reset numba env: then this robot runs the numba robot's
        episode, its noise included with ``noise="counter"``); ``key`` draws the law's and
        disturbance's random choices as :meth:`Frame.reset`, ``noise_key`` the noise with
        ``noise="random"`` (default: ``key``). The drawn robot starts at the nominal start
        angles, at the pose its FK reaches from the nominal start pose."""
        if not (isinstance(robot, tuple) and len(robot) == 3):
            raise InvalidInputError(f"robot must be a tuple (pk, X, cfg), got {type(robot)}")
        pk, X, cfg = rj._pk(robot[0]), rj._X(robot[1]), rj._cfg(robot[2])
        ps = super().reset(key)
        th, thd, pose0, tau0 = self.start
        pose, status = pose0, ps.status
        if self.per_robot:
            pose, fst = forward_kinematics(pk, th, pose0, K.FK_MAX_JUMP)
            status = first_failure(status, fst)
        st = rj.reset_state(cfg, tau0) if self.real else jnp.zeros(S.STATE_SIZE)
        z3 = jnp.zeros(3)
        chain = Chain(
            pk=pk, X=X, cfg=cfg, st=st, on=rj.payload_on(X, 0.0, self.dt)[0],
            mpose=self.start_mpose, sensed=jnp.int64(-1),
            cache=(z3, z3, z3, z3, z3, jnp.zeros(9), jnp.float64(K.STATUS_OK)),
            key=_key_data(key if noise_key is None else noise_key),
        )  # fmt: skip
        ps = ps._replace(pose=pose, status=status, chain=chain)
        return ps._replace(dyn=self.dynamics(ps, th, thd, pose))
