"""The realistic robot's parts in pure JAX (float64): the signal chain (sensors, actuators),
the plant extras (friction, payload and its pick-up) and the per-episode draw of the robot.

Each function mirrors a compiled numba one and reads the SAME packed rows the numba env
builds, so a JAX robot is configured by the numba side's Python objects
(:mod:`rrr3_gym.realism`) and no model number is declared twice:

- ``cfg`` (``_sensing.CONFIG_SIZE``,): :func:`rrr3_gym._sensing.config_row` (layout
  ``_sensing.C_*``); ``st`` (``_sensing.STATE_SIZE``,): :func:`reset_state` (``S_*``);
- ``X`` (``_kernels.NX``,): :func:`rrr3_gym.realism.plant_extras` (layout ``_kernels.X_*``);
- ``pk`` (``_kernels.NPK``,): :meth:`rrr3_gym.params.RRR3Params.packed`.

Every function takes one robot (1-D rows) and is pure: ``jax.jit`` and ``jax.vmap`` over
robots apply as they are. Shapes are checked when traced (:class:`InvalidInputError`
naming the argument). Run with ``jax.config.update("jax_enable_x64", True)``: the rows
are float64 and the parity with numba (<= 1e-9 relative, tests/test_jax_realism.py) holds
only then; under float32 every function raises.

Signal chain (module docstring of :mod:`rrr3_gym._sensing` for the model)
--------------------------------------------------------------------------
- :func:`sense` (cfg, st, x, noise) -> (measured (12,), st): x = true (theta, theta_dot,
  theta_ddot, applied torque); ``noise`` (NOISE_SIZE,) = the step's standard normals
  (encoder 0-2, rate 3-5, accelerometer 6-8) are an explicit input, so that:
  :func:`counter_noise` (cfg, k) gives numba's own counter-based draws of step k (the
  noise key is ``cfg[C_KEY]``: the JAX robot then measures what the numba robot measures),
  :func:`draw_noise` (key) the same distribution from a ``jax.random`` key.
- :func:`actuate` (cfg, st, command) -> (applied (3,), st): command latency, torque limit,
  motor lag.

Plant extras (the ``*_plant_*`` kernels of :mod:`rrr3_gym._kernels`)
--------------------------------------------------------------------
The frame's NOC forward dynamics of one robot at (theta, theta_dot, pose) gives M (3, 3),
h (3,) (M theta_ddot + h = tau, Eqs. 5-8), the platform Jacobian J (3, 3) (pose rate
= J theta_dot, rows x, y, phi) and the bias a_p (3,) (the platform's (x'', y'', phi'') at
theta_ddot = 0, i.e. J_dot theta_dot). With friction and payload the frame must, at EVERY
dynamics evaluation (the measurement and each of the 4 RK4 stages, at that stage's own
rates), do::

    dM, dh, tau_f = plant_extras(pk, X, on, th, thd, pose, J, a_p)
    thdd, status  = solve_sym3(M + dM, (tau + tau_f) - (h + dh))   # = accel_with_extras

where ``tau`` is the applied torque plus the disturbance, ``tau_f`` the motor friction
(:func:`motor_friction`), dM, dh the payload's NOC rows (:func:`payload_terms`) minus in
dh the passive joints' generalized friction (:func:`passive_friction`), and ``on`` the
payload's switch of this physics step. At the start of each physics step k (t_k = k dt),
before its measurement::

    on, pick = payload_on(X, t_k, dt)
    thd = jnp.where(pick, pickup_rates(X, M_minus, pose, J, thd), thd)

with ``M_minus`` the robot's own M at the committed state (payload off): the pick-up
conserves the generalized momentum, M+ thd+ = M- thd- (:func:`pickup_rates`). ``on`` then
holds for that step's measurement and RK4 stages.

Randomization (:meth:`rrr3_gym.realism.Randomization.draw`)
-----------------------------------------------------------
:func:`robot_draw_config` (params, realism, dt) -> :class:`RobotDrawConfig` (arrays, a
pytree) once in Python; :func:`draw_robot` (key, config) -> (pk, X, cfg): the episode's
robot from the same distributions as the numba env's draw, from a ``jax.random`` key (a
different stream: the same distribution, not the same numbers). The frame then starts the
drawn robot at the pose its FK gives at the start angles (as
:meth:`rrr3_gym.envs.plant.PlantPart.draw`) and its state with :func:`reset_state`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rrr3_gym import _kernels as K
from rrr3_gym import _sensing as S
from rrr3_gym._noise import KEY_LIMIT
from rrr3_gym._realism_parts import _STEP_TOL
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.jax import dynamics as jd
from rrr3_gym.params import RRR3Params

__all__ = [
    "NOISE_SIZE",
    "NOISE_ENCODER",
    "NOISE_RATE",
    "NOISE_ACCEL",
    "reset_state",
    "quantize",
    "sense",
    "actuate",
    "counter_noise",
    "draw_noise",
    "smooth_friction",
    "motor_friction",
    "passive_friction",
    "payload_mass_matrix",
    "payload_terms",
    "plant_extras",
    "solve_sym3",
    "accel_with_extras",
    "payload_on",
    "pickup_rates",
    "RobotDrawConfig",
    "robot_draw_config",
    "draw_robot",
]

NOISE_ENCODER, NOISE_RATE, NOISE_ACCEL, NOISE_SIZE = 0, 3, 6, 9
"""Layout of one step's standard normals ``noise`` (:func:`sense`): encoder, rate and
accelerometer noise of joints 0-2."""
# numba's stream of each entry (rrr3_gym._sensing.sense): the encoders' are streams 6-8,
# joint j's rate and accelerometer the two normals of pair j (streams 2 j, 2 j + 1)
NOISE_STREAMS = (6, 7, 8, 0, 2, 4, 1, 3, 5)

_SENSE_SIGNALS = S.SIGNALS
_RING = S.RING


# ----------------------------------------------------------------------------- checks
def _row(name: str, value, size: int):
    """``value`` as a float64 array of shape (size,), or InvalidInputError naming ``name``."""
    arr = jnp.asarray(value)
    if arr.shape != (size,):
        raise InvalidInputError(
            f"{name} must have shape ({size},) (one robot; jax.vmap for a batch), got "
            f"shape {arr.shape}"
        )
    if not jax.config.read("jax_enable_x64"):
        raise InvalidInputError(
            f"{name}: the JAX realism runs in float64: call "
            'jax.config.update("jax_enable_x64", True) first'
        )
    if not (jnp.issubdtype(arr.dtype, jnp.floating) or jnp.issubdtype(arr.dtype, jnp.integer)):
        raise InvalidInputError(f"{name} must be real numbers, got dtype {arr.dtype}")
    return arr.astype(jnp.float64)


def _matrix(name: str, value):
    arr = jnp.asarray(value)
    if arr.shape != (3, 3):
        raise InvalidInputError(f"{name} must have shape (3, 3), got shape {arr.shape}")
    return arr.astype(jnp.float64)


def _cfg(cfg):
    return _row("cfg (a _sensing.config_row)", cfg, S.CONFIG_SIZE)


def _st(st):
    return _row("st (a signal-chain state row, reset_state)", st, S.STATE_SIZE)


def _X(X):
    return _row("X (a realism.plant_extras row)", X, K.NX)


def _pk(pk):
    return _row("pk (RRR3Params.packed())", pk, K.NPK)


# ----------------------------------------------------------------------------- signal chain
def reset_state(cfg, tau0):
    """The signal chain's state row (STATE_SIZE,) at the start of an episode: no samples
    yet, the motors at ``tau0`` (3,) [Nm] clipped to the limit, which also fills the command
    ring (:func:`rrr3_gym._sensing.reset_state`)."""
    cfg, tau0 = _cfg(cfg), _row("tau0", tau0, 3)
    lim = cfg[S.C_LIMIT : S.C_LIMIT + 3]
    v = jnp.minimum(jnp.maximum(tau0, -lim), lim)
    st = jnp.zeros(S.STATE_SIZE)
    st = st.at[S.S_TAU : S.S_TAU + 3].set(v)
    return st.at[S.S_CRING : S.S_CRING + 3 * _RING].set(jnp.tile(v, _RING))


@jax.custom_jvp
def quantize(theta, q):
    """The encoder's reading q round(theta / q) [rad] of the angle ``theta`` [rad] on a grid
    of ``q`` [rad] (round half up: numba's ``q floor(theta / q + 0.5)``, bitwise). Its
    derivative is the straight-through estimator d reading / d theta = 1 (the true one is 0
    almost everywhere, which would cut every gradient through the measured angle); ``q``
    is a configuration, not differentiated."""
    return q * jnp.floor(theta / q + 0.5)


@quantize.defjvp
def _quantize_jvp(primals, tangents):
    theta, q = primals
    return quantize(theta, q), tangents[0]


def sense(cfg, st, x, noise):
    """One physics step of the sensors (:func:`rrr3_gym._sensing.sense`, same arithmetic).

    Args: ``cfg`` the robot's configuration row, ``st`` its state row, ``x`` (12,) the
    true theta [rad], theta_dot [rad/s], theta_ddot [rad/s^2] and applied torque [Nm],
    ``noise`` (NOISE_SIZE,) the step's standard normals (:func:`counter_noise` or
    :func:`draw_noise`). Returns (the measured x, ``latency`` steps old; the new state)::

        theta_m = q round(theta / q) + encoder_noise n_enc,   q = 2 pi / encoder_counts
        theta_dot_m = theta_dot + rate_noise n_rate
        y_k = y_{k-1} + alpha (theta_ddot + bias + accel_noise n_acc - y_{k-1})  (y_0 = a_0)
    """
    cfg, st = _cfg(cfg), _st(st)
    x, noise = (
        _row("x (theta, theta_dot, theta_ddot, torque)", x, 12),
        _row("noise", noise, NOISE_SIZE),
    )
    k = st[S.S_SCOUNT].astype(jnp.int64)
    counts, alpha = cfg[S.C_COUNTS], cfg[S.C_ACC_ALPHA]
    enc, rate, accn = cfg[S.C_ENC_NOISE], cfg[S.C_RATE_NOISE], cfg[S.C_ACC_NOISE]
    q = 2.0 * math.pi / jnp.where(counts > 0.0, counts, 1.0)
    th = jnp.where(counts > 0.0, quantize(x[0:3], q), x[0:3])
    th = jnp.where(enc > 0.0, th + enc * noise[NOISE_ENCODER : NOISE_ENCODER + 3], th)
    thd = jnp.where(rate > 0.0, x[3:6] + rate * noise[NOISE_RATE : NOISE_RATE + 3], x[3:6])
    acc = x[6:9] + cfg[S.C_ACC_BIAS : S.C_ACC_BIAS + 3]
    acc = jnp.where(accn > 0.0, acc + accn * noise[NOISE_ACCEL : NOISE_ACCEL + 3], acc)
    prev = st[S.S_ACC : S.S_ACC + 3]
    acc = jnp.where((k > 0) & (alpha < 1.0), prev + alpha * (acc - prev), acc)
    sample = jnp.concatenate([th, thd, acc, x[9:12]])
    ring = st[S.S_SRING : S.S_SRING + _RING * _SENSE_SIGNALS].reshape(_RING, _SENSE_SIGNALS)
    # before the first d samples the sensor holds its first reading
    ring = jnp.where(k == 0, jnp.broadcast_to(sample, ring.shape), ring.at[k % _RING].set(sample))
    out = ring[(k - cfg[S.C_SENSE_DELAY].astype(jnp.int64)) % _RING]
    st = st.at[S.S_SRING : S.S_SRING + _RING * _SENSE_SIGNALS].set(ring.ravel())
    st = st.at[S.S_ACC : S.S_ACC + 3].set(acc)
    return out, st.at[S.S_SCOUNT].set(k + 1)


def actuate(cfg, st, command):
    """One physics step of the actuators (:func:`rrr3_gym._sensing.actuate`, same
    arithmetic): the torque ``command`` (3,) [Nm] -> (the applied torque (3,) [Nm], the new
    state): u_k = clip(command_{k - d_a}), tau_k = clip(a tau_{k-1} + (1 - a) u_k) (a = 0:
    tau_k = u_k), clip to +-torque_limit."""
    cfg, st, command = _cfg(cfg), _st(st), _row("command", command, 3)
    k = st[S.S_CCOUNT].astype(jnp.int64)
    ring = st[S.S_CRING : S.S_CRING + 3 * _RING].reshape(_RING, 3).at[k % _RING].set(command)
    old = (k - cfg[S.C_CMD_DELAY].astype(jnp.int64)) % _RING
    a, lim = cfg[S.C_LAG], cfg[S.C_LIMIT : S.C_LIMIT + 3]
    u = jnp.minimum(jnp.maximum(ring[old], -lim), lim)
    tau = jnp.where(a > 0.0, a * st[S.S_TAU : S.S_TAU + 3] + (1.0 - a) * u, u)
    tau = jnp.minimum(jnp.maximum(tau, -lim), lim)
    st = st.at[S.S_CRING : S.S_CRING + 3 * _RING].set(ring.ravel())
    st = st.at[S.S_TAU : S.S_TAU + 3].set(tau)
    return tau, st.at[S.S_CCOUNT].set(k + 1)


# ----------------------------------------------------------------------------- noise
# splitmix64 (rrr3_gym._noise): uint64 arithmetic wraps modulo 2^64 in XLA as in numba
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


def _splitmix64(x):
    z = x + _GAMMA
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def _unit(base, counter):
    h = _splitmix64(base ^ counter.astype(jnp.uint64))
    return ((h >> np.uint64(11)) + np.uint64(1)).astype(jnp.float64) * 2.0**-53


def _normal_pair(base, pair: int):
    """:func:`rrr3_gym._noise.normal_pair`: Marsaglia's polar method, attempts a = 0, 1, ..."""

    def attempt(a):
        c = 64 * a + 2 * pair
        v0 = 2.0 * _unit(base, c) - 1.0
        v1 = 2.0 * _unit(base, c + 1) - 1.0
        return a + 1, v0, v1, v0 * v0 + v1 * v1

    def rejected(carry):
        s = carry[3]
        return ~((s > 0.0) & (s < 1.0))

    _, v0, v1, s = jax.lax.while_loop(
        rejected, lambda carry: attempt(carry[0]), attempt(jnp.int64(0))
    )
    f = jnp.sqrt(-2.0 * jnp.log(s) / s)
    return v0 * f, v1 * f


def counter_noise(cfg, step):
    """The standard normals (NOISE_SIZE,) numba's sensors draw at ``step`` (an int >= 0,
    the signal chain's call count ``st[S_SCOUNT]``) from the noise key ``cfg[C_KEY]``
    (:mod:`rrr3_gym._noise`: splitmix64 hashes and the polar method), so that
    :func:`sense` measures what the numba robot measures (to rounding of log and sqrt)."""
    cfg = _cfg(cfg)
    step = jnp.asarray(step)
    if step.shape != () or not jnp.issubdtype(step.dtype, jnp.integer):
        raise InvalidInputError(f"step must be a scalar int, got {step.dtype} {step.shape}")
    base = _splitmix64(_splitmix64(cfg[S.C_KEY].astype(jnp.uint64)) ^ step.astype(jnp.uint64))
    pairs = [_normal_pair(base, p) for p in range(5)]
    streams = [c for pair in pairs for c in pair]  # stream s = component s % 2 of pair s // 2
    return jnp.stack([streams[s] for s in NOISE_STREAMS])


def draw_noise(key, shape: tuple = ()):
    """``shape`` + (NOISE_SIZE,) independent standard normals from the ``jax.random`` key
    (the distribution of :func:`counter_noise`, another stream)."""
    if not isinstance(shape, tuple):
        raise InvalidInputError(f"shape must be a tuple of ints, got {shape!r}")
    return jax.random.normal(key, (*shape, NOISE_SIZE), dtype=jnp.float64)


# ----------------------------------------------------------------------------- plant extras
def smooth_friction(viscous, coulomb, scale, w):
    """Friction torque [Nm] at a joint turning at ``w`` [rad/s]: -viscous w - coulomb
    s(w / scale), s(x) = x / sqrt(1 + x^2) (:class:`rrr3_gym.realism.Friction`)."""
    x = w / scale
    return -viscous * w - coulomb * (x / jnp.sqrt(1.0 + x * x))


def motor_friction(X, thd):
    """The motors' friction torques (3,) [Nm] at the rates ``thd`` (3,) [rad/s]; added to
    the joint torque before every dynamics evaluation (:func:`rrr3_gym._kernels.friction_lanes`)."""
    X, thd = _X(X), _row("thd", thd, 3)
    return smooth_friction(
        X[K.X_VISCOUS : K.X_VISCOUS + 3], X[K.X_COULOMB : K.X_COULOMB + 3], X[K.X_VSCALE], thd
    )


def passive_friction(pk, X, th, thd, pose, J):
    """The generalized torque (3,) [Nm] on the motors of the passive joints' friction
    (:func:`rrr3_gym._kernels._passive_lane`): elbow i turns at w_e = omega_d,i - thd_i, platform
    joint i at w_p = phid - omega_d,i, omega_d,i = cross(u_i, Cdot_i - Bdot_i) / l2^2; each
    rate is a theta_dot (columns a), so by virtual work the torque is sum a tau_f(a . thd).
    It enters as h - passive_friction (:func:`plant_extras`)."""
    pk, X = _pk(pk), _X(X)
    th, thd, pose, J = (
        _row("th", th, 3),
        _row("thd", thd, 3),
        _row("pose", pose, 3),
        _matrix("J", J),
    )
    l1, l2, l3 = pk[6], pk[7], pk[8]
    ca, sa = pk[31:34], pk[34:37]
    cp, sp = l3 * jnp.cos(pose[2]), l3 * jnp.sin(pose[2])
    sx, sy = l1 * jnp.cos(th), l1 * jnp.sin(th)
    rx, ry = -(cp * ca - sp * sa), -(sp * ca + cp * sa)
    ux = pose[0] + rx - (pk[0:6:2] + sx)
    uy = pose[1] + ry - (pk[1:6:2] + sy)
    eye = jnp.eye(3)
    # wd[i, j]: distal link i's rate per unit thd_j, with Bdot_ij = e_ij E s_i
    wd = (
        ux[:, None] * (J[1][None, :] + J[2][None, :] * rx[:, None] - eye * sx[:, None])
        - uy[:, None] * (J[0][None, :] - J[2][None, :] * ry[:, None] + eye * sy[:, None])
    ) * (1.0 / (l2 * l2))
    ae, ap = wd - eye, J[2][None, :] - wd
    pv, pc, vs = X[K.X_PVISCOUS], X[K.X_PCOULOMB], X[K.X_VSCALE]
    fe = smooth_friction(pv, pc, vs, ae @ thd)
    fp = smooth_friction(pv, pc, vs, ap @ thd)
    return ae.T @ fe + ap.T @ fp


def _payload_columns(X, on, pose, J):
    on = jnp.asarray(on, dtype=jnp.float64)
    mp, Ip = on * X[K.X_PMASS], on * X[K.X_PINERTIA]
    ofx, ofy = X[K.X_POFFSET], X[K.X_POFFSET + 1]
    cp, sp = jnp.cos(pose[2]), jnp.sin(pose[2])
    rcx, rcy = cp * ofx - sp * ofy, sp * ofx + cp * ofy
    return J[2], J[0] - J[2] * rcy, J[1] + J[2] * rcx, rcx, rcy, mp, Ip


def payload_mass_matrix(X, on, pose, J):
    """The payload's share (3, 3) [kg m^2] of the mass matrix, Ip J_phi J_phi^T + mp v v^T
    with v_j = J_p,j + J_phi,j E r_c, r_c = R(phi) offset (:func:`rrr3_gym._kernels.payload_mass`);
    zero while ``on`` is false."""
    X, pose, J = _X(X), _row("pose", pose, 3), _matrix("J", J)
    jphi, vx, vy, _, _, mp, Ip = _payload_columns(X, on, pose, J)
    return Ip * jnp.outer(jphi, jphi) + mp * (jnp.outer(vx, vx) + jnp.outer(vy, vy))


def payload_terms(pk, X, on, thd, pose, J, a_p):
    """(dM (3, 3), dh (3,)): the payload as an 8th rigid body on the platform
    (:func:`rrr3_gym._kernels._payload_lane`): M += Ip J_phi J_phi^T + mp v v^T,
    h += J_phi Ip aphi + v . mp (a_c - g), a_c = a_p + aphi E r_c - phid^2 r_c (Eqs. 5-8 for
    one more body); ``a_p`` (3,) the platform's acceleration at theta_ddot = 0."""
    pk, X = _pk(pk), _X(X)
    thd, pose, J = _row("thd", thd, 3), _row("pose", pose, 3), _matrix("J", J)
    a_p = _row("a_p", a_p, 3)
    jphi, vx, vy, rcx, rcy, mp, Ip = _payload_columns(X, on, pose, J)
    phid = jphi @ thd
    axp, ayp, aphi = a_p[0], a_p[1], a_p[2]
    fx = mp * (axp - aphi * rcy - phid * phid * rcx - pk[26])
    fy = mp * (ayp + aphi * rcx - phid * phid * rcy - pk[27])
    dM = Ip * jnp.outer(jphi, jphi) + mp * (jnp.outer(vx, vx) + jnp.outer(vy, vy))
    return dM, jphi * (Ip * aphi) + vx * fx + vy * fy


def plant_extras(pk, X, on, th, thd, pose, J, a_p):
    """(dM (3, 3), dh (3,), tau_f (3,)) of friction and payload at one dynamics evaluation
    (module docstring): theta_ddot = M_total^-1 ((tau + tau_f) - (h + dh)) with
    M_total = M + dM, as :func:`rrr3_gym._kernels.accel_plant_lanes` (``on``: the payload's
    switch, :func:`payload_on`)."""
    dM, dh = payload_terms(pk, X, on, thd, pose, J, a_p)
    return dM, dh - passive_friction(pk, X, th, thd, pose, J), motor_friction(X, thd)


def solve_sym3(M, q):
    """(M^-1 q (3,), status) for the symmetric M (3, 3) by the adjugate, as numba's
    ``_solve_body`` (:func:`rrr3_gym.jax.dynamics.solve`, the same arithmetic): status
    STATUS_SINGULAR unless det M > 0, STATUS_DIVERGED for a non-finite result, else
    STATUS_OK."""
    M, q = _matrix("M", M), _row("q", q, 3)
    upper = jnp.stack([M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2]])
    # h = 0: q - 0 is q exactly, so the solve is numba's on (tau + tau_f) - (h + dh)
    return jd.solve({"M": upper, "h": jnp.zeros(3), "healthy": jnp.bool_(True)}, q)


def accel_with_extras(pk, X, on, th, thd, pose, tau, M, h, J, a_p):
    """(theta_ddot (3,) [rad/s^2], status) of the plant with friction and payload from the
    robot's own NOC terms M, h, J, a_p at (th, thd, pose) under ``tau`` (3,) [Nm] (applied
    torque plus disturbance): :func:`plant_extras` then :func:`solve_sym3`."""
    tau, M, h = _row("tau", tau, 3), _matrix("M", M), _row("h", h, 3)
    dM, dh, tau_f = plant_extras(pk, X, on, th, thd, pose, J, a_p)
    return solve_sym3(M + dM, (tau + tau_f) - (h + dh))


def payload_on(X, t, dt):
    """(on, pick) for the physics step of ``dt`` [s] starting at ``t`` [s]
    (:func:`rrr3_gym._kernels.payload_active`): the payload is on from its pick-up time
    ``at`` (within PAYLOAD_AT_TOL); ``pick`` at the step of a pick-up (at > 0) that
    conserves the generalized momentum (:func:`pickup_rates` then changes the rates)."""
    X = _X(X)
    at = X[K.X_PAT] - K.PAYLOAD_AT_TOL
    on = t >= at
    pick = on & (t - dt < at) & (at > 0.0) & (X[K.X_PMOMENTUM] != 0.0)
    return on, pick


def pickup_rates(X, M, pose, J, thd):
    """theta_dot+ (3,) [rad/s] after the payload, at rest, is caught by the platform: an
    inelastic impact through the closed chain conserves the generalized momentum,
    (M + dM) theta_dot+ = M theta_dot- (M: the robot's own mass matrix at the state, dM:
    :func:`payload_mass_matrix`; :func:`rrr3_gym._kernels.pickup_lanes`). A singular
    M + dM keeps the rates."""
    M, thd = _matrix("M", M), _row("thd", thd, 3)
    new, status = solve_sym3(M + payload_mass_matrix(X, True, pose, J), M @ thd)
    return jnp.where(status == K.STATUS_OK, new, thd)


# ----------------------------------------------------------------------------- randomization
class RobotDrawConfig(NamedTuple):
    """What :func:`draw_robot` needs (a pytree of float64 arrays, built by
    :func:`robot_draw_config`): the nominal rows and each randomized quantity's range
    (low, high); an unrandomized quantity has the degenerate range of its nominal value."""

    pk: jax.Array  # (NPK,) nominal packed parameters
    X: jax.Array  # (NX,) nominal plant extras
    cfg: jax.Array  # (CONFIG_SIZE,) nominal signal-chain configuration (key 0)
    mass: jax.Array  # (2,) factor range on each of the 7 masses
    inertia: jax.Array  # (2,) factor range on each of the 7 inertias
    length: jax.Array  # (2,) factor range on l1, l2, l3
    payload: jax.Array  # (2,) added payload mass range [kg]
    friction: jax.Array  # (2,) factor range on each friction coefficient
    noise: jax.Array  # (2,) factor range on the three noise levels
    sense_steps: jax.Array  # (2,) int range (inclusive) of the sensing latency [steps]
    command_steps: jax.Array  # (2,) int range (inclusive) of the command latency [steps]
    torque_limit: jax.Array  # (2,) range of the limit [Nm] of the three motors
    limit_drawn: jax.Array  # () bool: the torque limit is drawn (else the nominal rows)


def _latency_steps(rng_range, nominal: float, dt: float, name: str) -> tuple[int, int]:
    """The inclusive step range numba's ``_latency_draw`` draws from (its rule), checked
    against the rings' length."""
    lo, hi = (nominal, nominal) if rng_range is None else rng_range
    k_lo, k_hi = math.ceil(lo / dt - _STEP_TOL), math.floor(hi / dt + _STEP_TOL)
    if rng_range is None:
        k_lo = k_hi = int(round(nominal / dt))
    if k_lo > k_hi:
        raise InvalidParameterError(
            f"Randomization.{name} = {rng_range} contains no whole number of steps of dt={dt} s"
        )
    if k_hi > S.MAX_LATENCY_STEPS:
        raise InvalidParameterError(
            f"Randomization.{name} = {rng_range} reaches {k_hi} steps of dt = {dt} s; at "
            f"most {S.MAX_LATENCY_STEPS} steps are supported"
        )
    return k_lo, k_hi


def robot_draw_config(params: RRR3Params, realism, dt: float = 1e-3) -> RobotDrawConfig:
    """The :class:`RobotDrawConfig` of the nominal ``params`` and a resolved
    :class:`rrr3_gym.realism.Realism` (its ``randomize`` may be None: every draw is then
    the nominal robot) at the physics step ``dt`` [s], validated by the numba side's own
    checks (:meth:`Realism.check_dt`, :func:`rrr3_gym._sensing.config_row`)."""
    from rrr3_gym.realism import Realism, plant_extras

    if not isinstance(params, RRR3Params):
        raise InvalidInputError(f"params must be an RRR3Params, got {type(params).__name__}")
    if not isinstance(realism, Realism):
        raise InvalidInputError(
            f"realism must be a Realism (rrr3_gym.realism.resolve), got {type(realism).__name__}"
        )
    realism.check_dt(dt)
    rz = realism.randomize
    one = (1.0, 1.0)

    def rng_range(name, default=one):
        value = None if rz is None else getattr(rz, name)
        return jnp.asarray(default if value is None else value, dtype=jnp.float64)

    s, a = realism.sensors, realism.actuators
    return RobotDrawConfig(
        pk=jnp.asarray(params.packed()),
        X=jnp.asarray(plant_extras(realism.friction, realism.payload)),
        cfg=jnp.asarray(S.config_row(s, a, dt, 0)),
        mass=rng_range("mass_scale"),
        inertia=rng_range("inertia_scale"),
        length=rng_range("link_length_scale"),
        payload=rng_range("payload_mass", (0.0, 0.0)),
        friction=rng_range("friction_scale"),
        noise=rng_range("sensor_noise_scale"),
        sense_steps=jnp.asarray(
            _latency_steps(
                None if rz is None else rz.sensor_latency, s.latency, dt, "sensor_latency"
            )
        ),  # fmt: skip
        command_steps=jnp.asarray(
            _latency_steps(
                None if rz is None else rz.actuator_latency, a.latency, dt, "actuator_latency"
            )
        ),  # fmt: skip
        torque_limit=rng_range("torque_limit"),
        limit_drawn=jnp.asarray(rz is not None and rz.torque_limit is not None),
    )


def draw_robot(key, config: RobotDrawConfig):
    """One episode's robot (pk (NPK,), X (NX,), cfg (CONFIG_SIZE,)) drawn from the
    ``jax.random`` key as :meth:`rrr3_gym.realism.Randomization.draw` draws it (the same
    distributions: 7 mass, 7 inertia and 3 link-length factors, the added payload mass,
    3 viscous and 3 Coulomb friction factors (the passive joints take the first of each),
    3 noise factors, the two latencies as uniform whole numbers of steps, one torque limit
    for the three motors), and the noise key ``cfg[C_KEY]`` uniform in [0, 2^53) as
    :func:`rrr3_gym._noise.episode_key`."""
    if not isinstance(config, RobotDrawConfig):
        raise InvalidInputError(
            f"config must be a RobotDrawConfig (robot_draw_config), got {type(config).__name__}"
        )
    keys = jax.random.split(key, 11)

    def u(k, rng_range, size=()):
        return jax.random.uniform(k, size, jnp.float64, minval=rng_range[0], maxval=rng_range[1])

    pk = config.pk
    pk = pk.at[12:19].multiply(u(keys[0], config.mass, (7,)))
    pk = pk.at[19:26].multiply(u(keys[1], config.inertia, (7,)))
    pk = pk.at[6:9].multiply(u(keys[2], config.length, (3,)))
    visc_f, coul_f = u(keys[4], config.friction, (3,)), u(keys[5], config.friction, (3,))
    X = config.X
    X = X.at[K.X_PMASS].add(u(keys[3], config.payload))
    X = X.at[K.X_VISCOUS : K.X_VISCOUS + 3].multiply(visc_f)
    X = X.at[K.X_COULOMB : K.X_COULOMB + 3].multiply(coul_f)
    X = X.at[K.X_PVISCOUS].multiply(visc_f[0]).at[K.X_PCOULOMB].multiply(coul_f[0])
    noise_f = u(keys[6], config.noise, (3,))
    cfg = config.cfg
    for row, f in ((S.C_ENC_NOISE, 0), (S.C_RATE_NOISE, 1), (S.C_ACC_NOISE, 2)):
        cfg = cfg.at[row].multiply(noise_f[f])

    def steps(k, rng_range):
        return jax.random.randint(k, (), rng_range[0], rng_range[1] + 1).astype(jnp.float64)

    cfg = cfg.at[S.C_SENSE_DELAY].set(steps(keys[7], config.sense_steps))
    cfg = cfg.at[S.C_CMD_DELAY].set(steps(keys[8], config.command_steps))
    limit = u(keys[9], config.torque_limit)
    nominal = cfg[S.C_LIMIT : S.C_LIMIT + 3]
    cfg = cfg.at[S.C_LIMIT : S.C_LIMIT + 3].set(jnp.where(config.limit_drawn, limit, nominal))
    # 53 random bits: an integer in [0, KEY_LIMIT), exact in the float64 row
    bits = jax.random.bits(keys[10], (), jnp.uint64) >> np.uint64(64 - int(math.log2(KEY_LIMIT)))
    return pk, X, cfg.at[S.C_KEY].set(bits.astype(jnp.float64))
