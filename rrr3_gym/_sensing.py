"""Compiled sensor and actuator models of :mod:`rrr3_gym.realism`, per robot.

Two flat float64 rows per robot, laid out once with :func:`rrr3_gym._layout.offsets`:
a configuration row (``C_*``, :func:`config_row`, fixed over an episode) and a state row
(``S_*``, :func:`reset_state`). The frame loop calls, once per physics step and in this
order (module docstring of :mod:`rrr3_gym.realism` for the whole step):

- :func:`sense` (cfg, st, x, out): x = true (theta, theta_dot, theta_ddot, tau_applied)
  (12,), out = the measured ones, ``latency`` steps old;
- :func:`actuate` (cfg, st, command, out): the command (3,) [Nm] -> the applied torque (3,).

Sensor model (per joint j, step k; n = counter-based white noise, :mod:`rrr3_gym._noise`,
keyed by (key, k): joint j's rate and accelerometer noises are the two normals of one
Box-Muller pair, streams 2 j and 2 j + 1; the encoders' are streams 6-8):

    theta_m     = q round(theta / q) + encoder_noise n,   q = 2 pi / encoder_counts
    theta_dot_m = theta_dot + rate_noise n
    a           = theta_ddot + accel_bias_j + accel_noise n
    y_k         = y_{k-1} + alpha (a - y_{k-1}),  alpha = 1 - exp(-2 pi f dt)   (y_0 = a_0)
    tau_m       = tau_applied (the record AFC feeds back; exact)

then all four go through one ring buffer: the output at step k is the sample of step
k - d_s (before the first d_s steps: the first sample). Actuator model:

    u_k   = command_{k - d_a}           (the ring pre-filled with the initial torque)
    u_k   = clip(u_k, -limit, limit)
    tau_k = a tau_{k-1} + (1 - a) u_k,  a = exp(-dt / T)     (exact discretization of
            T tau' = u - tau for u held over a step; T = 0: a = 0, no lag)
    tau_k = clip(tau_k, -limit, limit)  (rounding can never exceed the limit)

so a unit step command reaches tau_k = 1 - exp(-(k + 1) dt / T) after k + 1 calls.
The counter k is the number of calls since :func:`reset_state` (one per physics step), so
the noise of a robot is a pure function of its key and its episode step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._jit import JIT
from rrr3_gym._layout import offsets
from rrr3_gym._noise import KEY_LIMIT, normal_pair, step_base
from rrr3_gym._validate import is_int
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "MAX_LATENCY_STEPS",
    "CONFIG_SIZE",
    "STATE_SIZE",
    "config_row",
    "reset_state",
    "sense",
    "actuate",
]

_JIT = JIT  # the one spelling of the options (rrr3_gym._jit)

MAX_LATENCY_STEPS = 32
"""Longest latency of either ring [physics steps] (32 ms at 1 ms)."""
RING = MAX_LATENCY_STEPS + 1  # slots: the newest sample and the MAX_LATENCY_STEPS before it
SIGNALS = 12  # theta (3), theta_dot (3), theta_ddot (3), applied torque (3)

# configuration row
(C_COUNTS, C_ENC_NOISE, C_RATE_NOISE, C_ACC_NOISE, C_ACC_BIAS, C_ACC_ALPHA, C_SENSE_DELAY,
 C_LIMIT, C_LAG, C_CMD_DELAY, C_KEY, CONFIG_SIZE) = offsets(
    counts=1, encoder_noise=1, rate_noise=1, accel_noise=1, accel_bias=3, accel_alpha=1,
    sense_delay=1, torque_limit=3, lag=1, command_delay=1, key=1)  # fmt: skip
# state row
(S_SCOUNT, S_SRING, S_ACC, S_CCOUNT, S_CRING, S_TAU, STATE_SIZE) = offsets(
    sense_count=1, sense_ring=RING * SIGNALS, accel_filter=3, command_count=1,
    command_ring=RING * 3, motor_torque=3)  # fmt: skip


def config_row(sensors, actuators, dt: float, key: int = 0) -> np.ndarray:
    """The (CONFIG_SIZE,) configuration of one robot from a
    :class:`~rrr3_gym.realism.Sensors` and an :class:`~rrr3_gym.realism.Actuators` (or dicts)
    at the physics step ``dt`` [s], with its noise ``key`` (:func:`rrr3_gym._noise.episode_key`).
    Raises InvalidParameterError for a latency that is not a whole number of steps or longer
    than MAX_LATENCY_STEPS."""
    from rrr3_gym.realism import Actuators, Sensors, latency_steps

    s, a = Sensors.make(sensors), Actuators.make(actuators)
    if not is_int(key) or not 0 <= key < KEY_LIMIT:
        raise InvalidInputError(f"key must be an int in [0, 2^53), got {key!r}")
    cfg = np.zeros(CONFIG_SIZE)
    cfg[C_COUNTS] = s.encoder_counts
    cfg[C_ENC_NOISE] = s.encoder_noise
    cfg[C_RATE_NOISE] = s.rate_noise
    cfg[C_ACC_NOISE] = s.accel_noise
    cfg[C_ACC_BIAS : C_ACC_BIAS + 3] = s.accel_bias
    cfg[C_ACC_ALPHA] = -math.expm1(-2.0 * math.pi * s.accel_bandwidth * dt)  # inf -> 1
    cfg[C_SENSE_DELAY] = latency_steps(s.latency, dt, "Sensors.latency")
    cfg[C_CMD_DELAY] = latency_steps(a.latency, dt, "Actuators.latency")
    cfg[C_LIMIT : C_LIMIT + 3] = a.torque_limit
    cfg[C_LAG] = math.exp(-dt / a.time_constant) if a.time_constant > 0.0 else 0.0
    cfg[C_KEY] = key
    return cfg


@njit(**_JIT)
def reset_state(cfg, st, tau0):
    """Start of an episode: no samples yet, the motors at the torque ``tau0`` (3,) [Nm]
    (clipped), which also fills the command ring (what the drive outputs until the first
    command arrives)."""
    st[:] = 0.0
    for j in range(3):
        lim = cfg[C_LIMIT + j]
        v = min(max(tau0[j], -lim), lim)
        st[S_TAU + j] = v
        for k in range(RING):
            st[S_CRING + 3 * k + j] = v


@njit(inline="always", **_JIT)  # per robot and physics step: no call, no refcounts
def sense(cfg, st, x, out):
    """One physics step of the sensors (module docstring): x (12,) = true theta [rad],
    theta_dot [rad/s], theta_ddot [rad/s^2], applied torque [Nm]; out (12,) = the same,
    measured, ``latency`` steps old."""
    k = int(st[S_SCOUNT])
    key = int(cfg[C_KEY])
    counts = cfg[C_COUNTS]
    alpha = cfg[C_ACC_ALPHA]
    base = S_SRING + SIGNALS * (k % RING)  # this step's slot of the ring
    b = step_base(key, k)
    e0 = e1 = e2 = 0.0
    if cfg[C_ENC_NOISE] > 0.0:
        e0, e1 = normal_pair(b, 3)
        e2 = normal_pair(b, 4)[0]
    rate_or_acc = cfg[C_RATE_NOISE] > 0.0 or cfg[C_ACC_NOISE] > 0.0
    for j in range(3):
        th = x[j]
        if counts > 0.0:
            q = 2.0 * math.pi / counts
            th = q * math.floor(th / q + 0.5)
        if cfg[C_ENC_NOISE] > 0.0:
            th += cfg[C_ENC_NOISE] * (e0 if j == 0 else (e1 if j == 1 else e2))
        n_rate, n_acc = normal_pair(b, j) if rate_or_acc else (0.0, 0.0)
        thd = x[3 + j]
        if cfg[C_RATE_NOISE] > 0.0:
            thd += cfg[C_RATE_NOISE] * n_rate
        acc = x[6 + j] + cfg[C_ACC_BIAS + j]
        if cfg[C_ACC_NOISE] > 0.0:
            acc += cfg[C_ACC_NOISE] * n_acc
        if k > 0 and alpha < 1.0:
            acc = st[S_ACC + j] + alpha * (acc - st[S_ACC + j])
        st[S_ACC + j] = acc
        st[base + j], st[base + 3 + j], st[base + 6 + j] = th, thd, acc
        st[base + 9 + j] = x[9 + j]
    if k == 0:  # before the first d samples the sensor holds its first reading
        for s in range(1, RING):
            for m in range(SIGNALS):
                st[S_SRING + SIGNALS * s + m] = st[S_SRING + m]
    old = (k - int(cfg[C_SENSE_DELAY])) % RING
    for m in range(SIGNALS):
        out[m] = st[S_SRING + SIGNALS * old + m]
    st[S_SCOUNT] = k + 1


@njit(inline="always", **_JIT)  # per robot and physics step: no call, no refcounts
def actuate(cfg, st, command, out):
    """One physics step of the actuators (module docstring): the torque command (3,) [Nm]
    -> the applied torque out (3,) [Nm], |out_j| <= torque_limit_j always."""
    k = int(st[S_CCOUNT])
    slot = k % RING
    for j in range(3):
        st[S_CRING + 3 * slot + j] = command[j]
    old = (k - int(cfg[C_CMD_DELAY])) % RING
    a = cfg[C_LAG]
    for j in range(3):
        lim = cfg[C_LIMIT + j]
        u = min(max(st[S_CRING + 3 * old + j], -lim), lim)
        tau = a * st[S_TAU + j] + (1.0 - a) * u if a > 0.0 else u
        tau = min(max(tau, -lim), lim)
        st[S_TAU + j] = tau
        out[j] = tau
    st[S_CCOUNT] = k + 1
