"""The env's agent step in JAX: ``frame_skip`` x (measurement, base law, actuation, RK4) as
one ``lax.scan``, then the observation, the errors and the reward; a port of
:mod:`rrr3_gym.envs._frame_kernel` (whose module docstring gives the order of operations)
for one robot (``jax.vmap`` for many).

Per physics step k (t_k = k dt), as the numba frame:

1. the state at t_k and the disturbance d(t_k);
2. the measured joint acceleration under the torque applied in the previous step,
   theta_ddot_k = M^-1 (tau_{k-1} + d(t_k) - h) (AFC's one-sample delay), and what the law
   sees (:meth:`Frame.sense`; ideal: the true signals);
3. u_k = base(t_k, measured, reference(k)) + gain * action, and the applied torque
   (:meth:`Frame.actuate`; ideal: = u_k);
4. RK4 over [t_k, t_k + dt] with tau_k + d(t_k) held, the pose re-solved by FK Newton at
   every stage from the second-order predictor pose0 + J0 (theta - theta0) + h^2 bias0 / 2.

The numba frame reuses the end-of-frame measurement for the first sample of the next frame
(the same state, the same torque: the same number); here every sample measures, which
gives the same value. The dynamics at the sample's state (:func:`dynamics.terms`) serve
both the measurement and RK4's first stage.

Everything config-derived comes from the numba env's own objects (:class:`Frame` is built
from a reset :class:`rrr3_gym.envs.core.TrackingCore`): the packed parameters ``pk``, the
configuration vector ``ecfg`` (``E_*``: frame_skip, dt, gain, reward, phase, the law's
observation map), the reference table (``REF_*`` rows, indexed ``k mod L`` when periodic
as :func:`rrr3_gym.envs._frame_measure._ref_index`), the disturbance (the harmonic
coefficients of :func:`rrr3_gym.disturbances.harmonic_coefficients`, else a table of the
numba disturbance object on the physics grid), the start state and the law's reset row
and packed configuration ``ccfg``.

Failures are status codes (``rrr3_gym._kernels.STATUS_*``), never exceptions: a robot keeps
its first failure and its last valid state, a step that fails earns 0, and a robot that
has failed is left as it is by further steps (the numba frame skips it).

Hooks of the realistic robot (:mod:`rrr3_gym.jax.realism`): :meth:`Frame.sense` (step 2:
the true signals -> what the law and the observation see; carries its state in
``PhysState.chain``), :meth:`Frame.actuate` (step 3: command -> applied torque), and
:meth:`Frame.dynamics` (every dynamics evaluation: the measurement and RK4's stages; the
plant extras go there). The ideal frame is these three with no extras.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rrr3_gym._kernels import FK_MAX_JUMP, MAX_JOINT_RATE, STATUS_DIVERGED, STATUS_OK
from rrr3_gym.disturbances import HarmonicRange, harmonic_coefficients
from rrr3_gym.envs import _frame_layout as FL
from rrr3_gym.jax import dynamics as jd
from rrr3_gym.jax.kinematics import first_failure, forward_kinematics
from rrr3_gym.jax.laws import wrap

__all__ = ["PhysState", "Frame", "ZERO_LAW"]


class PhysState(NamedTuple):
    """One robot's state between agent steps (a pytree; brax's ``pipeline_state``)."""

    theta: jax.Array  # (3,) [rad]
    theta_dot: jax.Array  # (3,) [rad/s]
    pose: jax.Array  # (3,) (x, y, phi) [m, m, rad]
    tau: jax.Array  # (3,) torque applied in the last physics step [Nm]
    law: jax.Array  # (STATE_SIZE,) the law's state row (the numba law's layout S_*)
    step: jax.Array  # () int64: physics steps since reset, k
    status: jax.Array  # () float64: STATUS_OK or the first failure
    disturbance: jax.Array  # (4, 3) harmonic amplitude, frequency, phase, offset; or (0, 3)
    dyn: dict  # dynamics.terms at (theta, theta_dot, pose): J, bias, M, h, healthy
    chain: Any = ()  # the signal chain's state (realism; () ideal)


class _ZeroLaw(NamedTuple):
    """The law of ``controller=None`` (:mod:`controllers.torque`): zero base torque."""

    name: str = "torque"

    @staticmethod
    def update(ccfg, state, t, measured, reference, position_error):
        return jnp.zeros(3), state, jnp.int32(STATUS_OK)


ZERO_LAW = _ZeroLaw()


def _rows(fields) -> list[tuple[int, float]]:
    return [(int(fields[2 * q]), float(fields[2 * q + 1])) for q in range(len(fields) // 2)]


class Frame:
    """The agent step of the robots of a numba ``core`` (a :class:`TrackingCore` after
    ``reset``, robot 0), with the JAX law ``law`` (:mod:`rrr3_gym.jax.laws`; ``ZERO_LAW``
    for the torque action). ``table_steps``: physics steps of the disturbance and
    non-periodic reference tables (past them the last row holds)."""

    def __init__(self, core, law, table_steps: int) -> None:
        ecfg = core.ecfg
        self.law = law
        self.pk = jnp.asarray(core.plant.pk)
        self.frame_skip = int(ecfg[FL.E_FS])
        self.dt = float(ecfg[FL.E_DT])
        self.gain = float(ecfg[FL.E_GAIN])
        self.w_pos, self.w_ori, self.w_eff = (float(ecfg[q]) for q in (FL.E_W_POS, FL.E_W_ORI,
                                                                      FL.E_W_EFF))  # fmt: skip
        self.s_pos, self.s_ori, self.s_tau = (float(ecfg[q]) for q in (FL.E_S_POS, FL.E_S_ORI,
                                                                      FL.E_S_TAU))  # fmt: skip
        self.phase_period = float(ecfg[FL.E_PHASE_PERIOD])
        count = int(ecfg[FL.E_OBS_COUNT])
        self.obs_map = _rows(ecfg[FL.E_OBS_MAP : FL.E_OBS_MAP + 2 * count])
        self.obs_size = FL.OBS_BASE_SIZE + count
        self.ccfg = jnp.asarray(core.law_binding.ccfg)
        task = core.task
        self.periodic = bool(task.periodic_table)
        if self.periodic:
            ref = task.ref[0]
        else:
            ref = task.reference_rows(np.arange(table_steps) * self.dt)
        self.ref = jnp.asarray(ref)
        d = task.disturbance_spec
        self.harmonic = None if d.is_random else harmonic_coefficients(d)
        self.harmonic_range = d if isinstance(d, HarmonicRange) else None
        self.dist_table = None
        if self.harmonic is None and not d.is_random:  # any other pure function of t
            self.dist_table = jnp.asarray(d(np.arange(table_steps) * self.dt))
        start = task.start
        self.start = tuple(
            jnp.asarray(start[o : o + 3]) for o in (FL.P_TH, FL.P_THD, FL.P_POSE, FL.P_TAU)
        )
        self.law_row = jnp.asarray(core.ctrl[0])
        lb = core.law_binding
        self.random_inertia = None  # (S_IN0, S_IN, lo, hi) of initial_inertia="random"
        if isinstance(lb.initial_inertia_spec, str):
            lo, hi = lb.module.random_range(lb.law_config)
            self.random_inertia = (lb.module.S_IN0, lb.module.S_IN, lo, hi)

    # ---- the tables
    def reference(self, k):
        """The reference row (REF_SIZE,) of physics step k."""
        n = self.ref.shape[0]
        return self.ref[k % n] if self.periodic else self.ref[jnp.minimum(k, n - 1)]

    def disturbance(self, ps: PhysState, k):
        """d(t_k) (3,) [Nm]: ``offset + amplitude sin(frequency t + phase)`` of the robot's
        harmonic coefficients, or the table's row."""
        if self.dist_table is not None:
            return self.dist_table[jnp.minimum(k, self.dist_table.shape[0] - 1)]
        a, w, p, o = ps.disturbance
        return o + a * jnp.sin(w * (k * self.dt) + p)

    # ---- hooks (realism)
    def dynamics(self, ps: PhysState, theta, theta_dot, pose):
        """:func:`dynamics.terms` of the plant at a state (exact trigonometry)."""
        l1, l3 = self.pk[6], self.pk[8]
        s = tuple(l1 * f(theta[q]) for q in range(3) for f in (jnp.cos, jnp.sin))
        platform = (pose[0], pose[1], l3 * jnp.cos(pose[2]), l3 * jnp.sin(pose[2]))
        return jd.terms(self.pk, s, platform, (theta_dot[0], theta_dot[1], theta_dot[2]))

    def sense(self, ps: PhysState, theta, theta_dot, theta_ddot, tau, pose, jacobian):
        """What the law and the observation see of the true signals (ideal: the signals);
        returns (theta, theta_dot, theta_ddot, tau, pose, jacobian, status, ps)."""
        return theta, theta_dot, theta_ddot, tau, pose, jacobian, jnp.float64(STATUS_OK), ps

    def actuate(self, ps: PhysState, command):
        """The applied torque of the command [Nm] (ideal: the command) and ``ps``."""
        return command, ps

    # ---- one physics step
    def _rk4(self, ps, tau):
        """One RK4 step of (theta, theta_dot) under ``tau`` (3,) held [Nm], the pose by FK
        Newton at every stage from the predictor (:func:`rrr3_gym._kernels.rk4_plant_lanes`), from
        the dynamics ``ps.dyn`` at the step's start. Returns (theta, theta_dot, pose, dyn,
        status): ``dyn`` the dynamics at the new state (the next step's measurement).

        The stages are a ``fori_loop``, unrolled (a rolled loop made the agent step 1.4x
        slower on XLA's CPU, 98 against 68 ms of CPU for 1024 robots): stages
        2-4 at h = dt/2, dt/2, dt from the previous stage's (k_a, k_b), then the new state
        th + dt/6 (k1 + 2 k2 + 2 k3 + k4) (summed in that order), re-solved by FK, with its
        dynamics for the next step."""
        dt, th, thd, pose, tm0 = self.dt, ps.theta, ps.theta_dot, ps.pose, ps.dyn
        kb, st = jd.solve(tm0, tau)
        J0, b0 = tm0["J"], tm0["bias"]
        c6 = dt / 6.0
        hs = jnp.array([0.5 * dt, 0.5 * dt, dt, dt])
        weights = jnp.array([2.0, 2.0, 1.0, 0.0])

        def stage(i, carry):
            _, ka, kb, sum_a, sum_b, _, _, st = carry
            last = i == 3
            h = hs[i]
            th_s = jnp.where(last, th + c6 * sum_a, th + h * ka)
            thd_s = jnp.where(last, thd + c6 * sum_b, thd + h * kb)
            bad = last & ~jnp.all(jnp.abs(thd_s) < MAX_JOINT_RATE)
            st = first_failure(st, jnp.where(bad, float(STATUS_DIVERGED), float(STATUS_OK)))
            d = th_s - th
            hh = 0.5 * h * h
            guess = jnp.stack([pose[q] + J0[3 * q] * d[0] + J0[3 * q + 1] * d[1]
                               + J0[3 * q + 2] * d[2] + hh * b0[q] for q in range(3)])  # fmt: skip
            pose_s, fst = forward_kinematics(self.pk, th_s, guess, FK_MAX_JUMP)
            st = first_failure(st, fst)
            tm = self.dynamics(ps, th_s, thd_s, pose_s)
            kb_s, ast = jd.solve(tm, tau)
            # the new state's own dynamics are checked by the next measurement, not here
            st = first_failure(st, jnp.where(last, float(STATUS_OK), ast))
            w = weights[i]
            return th_s, thd_s, kb_s, sum_a + w * thd_s, sum_b + w * kb_s, pose_s, tm, st

        init = (th, thd, kb, thd, kb, pose, tm0, st)
        th_n, thd_n, _, _, _, pose_n, tm_n, st = jax.lax.fori_loop(0, 4, stage, init, unroll=True)
        return th_n, thd_n, pose_n, tm_n, st

    def _measure(self, ps: PhysState):
        """Step 2 at the committed state: the true theta_ddot under the previous torque
        plus d(t_k) from the state's dynamics ``ps.dyn``, then what the law sees;
        (thdd, measured, status, ps)."""
        thdd, st = jd.solve(ps.dyn, ps.tau + self.disturbance(ps, ps.step))
        *measured, mst, ps = self.sense(
            ps, ps.theta, ps.theta_dot, thdd, ps.tau, ps.pose, ps.dyn["J"]
        )
        return thdd, tuple(measured), first_failure(st, mst), ps

    def _physics_step(self, carry, _):
        ps, action, effort, base = carry
        k = ps.step
        _, (m_th, m_thd, m_thdd, m_tau, m_pose, _), st, ps1 = self._measure(ps)
        st = first_failure(ps.status, st)
        r = self.reference(k)
        ex = m_pose[0] - r[FL.REF_POSE]
        ey = m_pose[1] - r[FL.REF_POSE + 1]
        u, law_state, law_st = self.law.update(
            self.ccfg, ps.law, k * self.dt, (m_th, m_thd, m_thdd, m_tau, m_pose),
            (r[FL.REF_THETA : FL.REF_THETA + 3], r[FL.REF_THETA_DOT : FL.REF_THETA_DOT + 3],
             r[FL.REF_THETA_DDOT : FL.REF_THETA_DDOT + 3]),
            jnp.sqrt(ex * ex + ey * ey),
        )  # fmt: skip
        called = st == STATUS_OK  # the law ran (and changed its state) only then
        law_state = jnp.where(called, law_state, ps.law)
        st = first_failure(st, jnp.where(called, law_st.astype(jnp.float64), float(STATUS_OK)))
        applied, ps1 = self.actuate(ps1, u + self.gain * action)
        th, thd, pose, dyn, rk_st = self._rk4(ps, applied + self.disturbance(ps, k))
        st = first_failure(st, rk_st)
        ok = st == STATUS_OK

        def keep(new, old):
            return jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, old)

        c = applied / self.s_tau
        new = ps1._replace(
            theta=th, theta_dot=thd, pose=pose, dyn=dyn, tau=applied, step=k + 1, law=law_state
        )
        ps_out = keep(new, ps._replace(law=law_state))._replace(status=st)
        effort = jnp.where(ok, effort + (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) / 3.0, effort)
        return (ps_out, action, effort, jnp.where(ok, u, base)), None

    # ---- the agent step
    def step(self, ps: PhysState, action):
        """One agent step of ``ps`` under ``action`` (3,) (clipped to [-1, 1]); returns
        (ps, obs, reward, terms): ``terms`` the reward's terms, the errors and the base
        torque (:meth:`observe`'s ``out``)."""
        a = jnp.clip(action, -1.0, 1.0)
        init = (ps, a, jnp.float64(0.0), jnp.zeros(3))
        (ps_n, _, effort, base), _ = jax.lax.scan(
            self._physics_step, init, None, length=self.frame_skip
        )
        obs, out, mst, ps_n = self.observe(ps_n)
        st = first_failure(ps_n.status, mst)
        ps_n = ps_n._replace(status=st)
        ok = st == STATUS_OK
        r_pos = self.w_pos * jnp.exp(-out["tracking_error"] / self.s_pos)
        r_ori = self.w_ori * jnp.exp(-jnp.abs(out["orientation_error"]) / self.s_ori)
        r_eff = -self.w_eff * (effort / self.frame_skip)
        terms = {
            "reward_position": jnp.where(ok, r_pos, 0.0),
            "reward_orientation": jnp.where(ok, r_ori, 0.0),
            "reward_effort": jnp.where(ok, r_eff, 0.0),
        }
        out = {**out, **terms, "base_torque": base}
        return (
            ps_n,
            obs,
            terms["reward_position"] + terms["reward_orientation"] + terms["reward_effort"],
            out,
        )

    def observe(self, ps: PhysState):
        """The observation (OBS_FIELDS' layout and scales, from the measured signals) and
        the error entries (from the true state) at the current step
        (:func:`rrr3_gym.envs._frame_measure.observe_one`); (obs, out, status, ps)."""
        k = ps.step
        r = self.reference(k)
        _, (m_th, m_thd, m_thdd, m_tau, m_pose, m_J), st, ps = self._measure(ps)
        known = st == STATUS_OK
        m_thdd = jnp.where(known, m_thdd, 0.0)  # no measurement at a singular state
        rate_d = r[FL.REF_POSE_RATE : FL.REF_POSE_RATE + 3]
        v = jnp.stack([m_J[3 * a] * m_thd[0] + m_J[3 * a + 1] * m_thd[1] + m_J[3 * a + 2]
                       * m_thd[2] for a in range(3)])  # fmt: skip
        v = jnp.where(known, v, rate_d)  # J unknown: the reference's rate, error 0
        pose_d = r[FL.REF_POSE : FL.REF_POSE + 3]
        theta_d = r[FL.REF_THETA : FL.REF_THETA + 3]
        theta_dot_d = r[FL.REF_THETA_DOT : FL.REF_THETA_DOT + 3]
        ex, ey = ps.pose[0] - pose_d[0], ps.pose[1] - pose_d[1]
        mjoint = wrap(theta_d - m_th)
        out = {
            "tracking_error": jnp.sqrt(ex * ex + ey * ey),
            "orientation_error": wrap(ps.pose[2] - pose_d[2]),
            "joint_error": wrap(theta_d - ps.theta),
            "measured_joint_error": mjoint,
            "torque": ps.tau,
            "disturbance": self.disturbance(ps, k),
            "pose": ps.pose,
            "pose_d": pose_d,
        }
        angle = 2.0 * math.pi * jnp.mod(k * self.dt, self.phase_period) / self.phase_period
        law_entries = [
            (ps.law[src] if src >= 0 else jnp.float64(0.0)) / scale for src, scale in self.obs_map
        ]
        obs = jnp.concatenate(
            [
                mjoint / FL.JOINT_ERROR_SCALE,
                (theta_dot_d - m_thd) / FL.JOINT_RATE_ERROR_SCALE,
                jnp.stack([m_pose[0] - pose_d[0], m_pose[1] - pose_d[1]]) / FL.POSITION_ERROR_SCALE,
                wrap(m_pose[2] - pose_d[2])[None] / FL.ORIENTATION_ERROR_SCALE,
                (v - rate_d) / FL.POSE_RATE_ERROR_SCALE,
                jnp.stack([jnp.cos(angle), jnp.sin(angle)]),
                theta_dot_d / FL.JOINT_RATE_SCALE,
                m_thdd / FL.ACCELERATION_SCALE,
                m_tau / FL.TORQUE_SCALE,
                jnp.stack(law_entries) if law_entries else jnp.zeros(0),
            ]
        )
        return obs, out, st, ps

    # ---- episodes
    def reset(self, key) -> PhysState:
        """The start state of an episode (the numba env's: the trajectory's start pose, the
        law's reset row); ``key`` draws what is random (a random disturbance)."""
        th, thd, pose, tau = self.start
        key_d, key_in = jax.random.split(key)
        ps = PhysState(
            theta=th, theta_dot=thd, pose=pose, tau=tau, law=self._draw_law_row(key_in),
            step=jnp.int64(0), status=jnp.float64(STATUS_OK),
            disturbance=self._draw_disturbance(key_d), dyn={},
        )  # fmt: skip
        return ps._replace(dyn=self.dynamics(ps, th, thd, pose))

    def _draw_disturbance(self, key):
        """The harmonic coefficients (4, 3) of the episode: the task's, or drawn from a
        :class:`HarmonicRange` (uniform in each range, in its order amplitude, frequency,
        phase, offset; one draw shared by the joints unless ``per_joint``: its
        distribution, from a ``jax.random`` stream, not numpy's numbers)."""
        if self.harmonic is not None:
            return jnp.asarray(self.harmonic)
        d = self.harmonic_range
        if d is None:
            return jnp.zeros((0, 3))
        size = 3 if d.per_joint else 1
        rows = []
        for k, name in zip(jax.random.split(key, 4), ("amplitude", "frequency", "phase",
                                                       "offset")):  # fmt: skip
            lo, hi = getattr(d, name)
            rows.append(jnp.broadcast_to(jax.random.uniform(k, (size,), minval=lo, maxval=hi),
                                         (3,)))  # fmt: skip
        return jnp.stack(rows)

    def _draw_law_row(self, key):
        """The law's reset row; with ``initial_inertia="random"`` IN (and its initial
        value) uniform in the law's ``random_range`` (the numba env's distribution)."""
        if self.random_inertia is None:
            return self.law_row
        s_in0, s_in, lo, hi = self.random_inertia
        inertia = jax.random.uniform(key, (3,), minval=lo, maxval=hi)
        return self.law_row.at[s_in0 : s_in0 + 3].set(inertia).at[s_in : s_in + 3].set(inertia)
