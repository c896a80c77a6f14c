"""Loops over N robots: the simulator's RK4 batches (serial and over numba threads, in
blocks of LANES through the lanes kernels), the batched measurement of the plant, and the
readable form's batches (NOC matrices, dynamics, IK) for the public API."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels.closure import _JIT, STATUS_OK, ik_one
from rrr3_gym._kernels.fast import accel_fast
from rrr3_gym._kernels.lanes import (
    load_plant_lanes,
    measure_plant_lanes,
    pickup_lanes,
    rk4_plant_lanes,
    store_lanes,
)
from rrr3_gym._kernels.layout import (
    LANES,
    LANES_WS_SIZE,
    NPK,
    NX,
    PLANT_EXTRAS,
    PLANT_PER_LANE,
    R_AOUT,
    R_AST,
    R_ATAU,
    R_ST,
    R_TAU,
)
from rrr3_gym._kernels.noc import dynamics_one, noc_matrices
from rrr3_gym._kernels.plant import load_extras_lanes, load_params_lanes, payload_active


@njit(**_JIT)
def next_block(live, i, hi, idx):
    """Gather the next block: the first up to LANES robots k in i..hi-1 with ``live[k]``
    into idx; returns (where the search stopped, how many were gathered)."""
    n = 0
    while i < hi and n < LANES:
        if live[i]:
            idx[n] = i
            n += 1
        i += 1
    return i, n


# Constants (no allocation per call) for the plain path: no per-robot rows, no extras.
_NO_PARAMS = np.zeros((1, NPK))
_NO_EXTRAS = np.zeros((0, NX))


@njit(**_JIT)
def _rk4_range(plant, pflags, state, dt, n_steps, lo, hi, W, idx):
    """:func:`rk4_plant_batch` for robots lo..hi-1 in blocks of LANES: ``plant`` = (pk,
    pk_all, X): the shared parameters pk (37,), or with PLANT_PER_LANE in ``pflags`` those
    of pk_all (N, 37); with PLANT_EXTRAS the extras X (N, NX), the payload switched on at its
    pick-up time. ``state`` = (th, thd, pose, tau, status, t) as in :func:`rk4_batch`."""
    pk, pk_all, X = plant
    th, thd, pose, tau, status, t = state
    L = LANES
    per_lane = (pflags & PLANT_PER_LANE) != 0
    extras = (pflags & PLANT_EXTRAS) != 0
    failed = 0
    live = status == STATUS_OK
    i, n = next_block(live, lo, hi, idx)
    while n > 0:
        if per_lane:
            load_params_lanes(pk_all, W, idx, n)
        if extras:
            load_extras_lanes(X, W, idx, n)
        load_plant_lanes(pk, W, th, thd, pose, idx, n, per_lane)
        for r in range(n):
            for q in range(3):
                W[(R_TAU + q) * L + r] = tau[idx[r], q]
        for _ in range(n_steps):
            if extras:
                for r in range(n):
                    payload_active(W, r, t[idx[r]], dt)
                pickup_lanes(pk, W, n, pflags)
            rk4_plant_lanes(pk, W, n, dt, False, pflags)
            alive = 0
            for r in range(n):
                if W[R_ST * L + r] == STATUS_OK:
                    t[idx[r]] += dt
                    alive += 1
            if alive == 0:
                break
        store_lanes(W, th, thd, pose, idx, n)
        for r in range(n):
            code = int(W[R_ST * L + r])
            if code != STATUS_OK:
                status[idx[r]] = code
                failed += 1
        i, n = next_block(live, i, hi, idx)
    return failed


@njit(**_JIT)
def _rk4_span(pk, X, th, thd, pose, tau, dt, n_steps, status, t, lo, hi):
    """:func:`rk4_plant_batch` for robots lo..hi-1, in blocks of LANES: a shared pk (37,),
    or a per-robot pk (N, 37) in the lanes' rows (PLANT_PER_LANE); X (N, NX) or (0, NX)."""
    W = np.zeros(LANES_WS_SIZE)
    idx = np.zeros(LANES, dtype=np.int64)
    plant = PLANT_EXTRAS if X.shape[0] > 0 else 0
    state = (th, thd, pose, tau, status, t)
    if pk.ndim == 1:
        return _rk4_range((pk, _NO_PARAMS, X), plant, state, dt, n_steps, lo, hi, W, idx)
    return _rk4_range((pk[0], pk, X), plant | PLANT_PER_LANE, state, dt, n_steps, lo, hi, W, idx)


# kept beside rk4_plant_batch (the same _rk4_span): the plant twin with X of shape (0, NX)
# costs +6.9 % to +9.9 % per call of one robot from Python (1.52 -> 1.67 us: one argument
# more to dispatch; two runs, scripts/twin_kernels.py), and Simulator.step of one robot is it
@njit(**_JIT)
def rk4_batch(pk, th, thd, pose, tau, dt, n_steps, status, t):
    """``n_steps`` RK4 steps of dt for N robots (arrays (N, 3)) under a torque held over
    them; ``pk`` is (37,) shared or (N, 37) per robot (then each lane has its own rows).
    Robots whose status is non-zero are skipped (frozen); t (N,) advances for the others.
    Returns the number of robots that failed during this call. No friction or payload:
    :func:`rk4_plant_batch`."""
    return _rk4_span(pk, _NO_EXTRAS, th, thd, pose, tau, dt, n_steps, status, t, 0,
                     th.shape[0])  # fmt: skip


@njit(**_JIT)
def rk4_plant_batch(pk, X, th, thd, pose, tau, dt, n_steps, status, t):
    """:func:`rk4_batch` of the plant with its extras X (N, NX) per robot (friction,
    payload; layout X_*, :func:`rrr3_gym.simulator.plant_extras`), or (0, NX) for none."""
    return _rk4_span(pk, X, th, thd, pose, tau, dt, n_steps, status, t, 0, th.shape[0])


@njit(**_JIT)
def chunk_bounds(n, n_chunks, c):
    """Robots lo..hi-1 of chunk c when n robots are split in ``n_chunks`` chunks over the
    threads: whole blocks of LANES each (a block split between two threads would run two
    half-empty SIMD loops)."""
    blocks = (n + LANES - 1) // LANES
    lo = (c * blocks // n_chunks) * LANES
    hi = min(n, ((c + 1) * blocks // n_chunks) * LANES)
    return lo, hi


@njit(parallel=True, **_JIT)
def rk4_plant_batch_parallel(pk, X, th, thd, pose, tau, dt, n_steps, status, t, n_chunks):
    """:func:`rk4_plant_batch` with the robots split in contiguous chunks of whole lane
    blocks over the numba threads (:func:`chunk_bounds`; each robot's result is bitwise the
    same as in the serial loop: robots are independent); X (0, NX): the ideal plant (its
    twin ``rk4_batch_parallel`` had no caller and cost no less: -0.8 % and -2.5 % at N = 256
    in two runs of scripts/twin_kernels.py). ``n_chunks``: how many chunks (a few per thread). Returns the
    number of new failures."""
    n = th.shape[0]
    n_chunks = max(1, min((n + LANES - 1) // LANES, n_chunks))
    failed = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        lo, hi = chunk_bounds(n, n_chunks, c)
        failed[c] = _rk4_span(pk, X, th, thd, pose, tau, dt, n_steps, status, t, lo, hi)
    return failed.sum()


# kept beside accel_plant_batch (the lanes): the plant twin with X (0, NX) costs +49 % to
# +57 % for one robot (1.09 -> 1.72 us: the lanes' workspace and loads; two runs,
# scripts/twin_kernels.py), forward_dynamics' common case; at N = 256 the twin is 37-41 %
# faster, bitwise the same (a size switch is left for a change of its own)
@njit(**_JIT)
def accel_batch(pk, th, thd, pose, tau, thdd, status):
    n = th.shape[0]
    shared = pk.ndim == 1
    J = np.empty((3, 3))
    for i in range(n):
        pki = pk if shared else pk[i]
        status[i] = accel_fast(pki, th[i], thd[i], pose[i], tau[i], thdd[i], J)


@njit(**_JIT)
def accel_plant_batch(pk, X, th, thd, pose, tau, t, thdd, status):
    """theta_ddot (N, 3) of the plant (friction, payload X (N, NX), the payload on for
    t >= its pick-up time) at the states (N, 3) under tau (N, 3), through the lanes
    (:func:`measure_plant_lanes`); pk (37,) shared or (N, 37); status (N,)."""
    W = np.zeros(LANES_WS_SIZE)
    idx = np.zeros(LANES, dtype=np.int64)
    N = th.shape[0]
    L = LANES
    live = np.ones(N, dtype=np.bool_)
    plant = PLANT_EXTRAS if X.shape[0] > 0 else 0
    shared = pk.reshape((-1, NPK))[0]
    if pk.ndim == 2:
        plant |= PLANT_PER_LANE
    i, n = next_block(live, 0, N, idx)
    while n > 0:
        if pk.ndim == 2:
            load_params_lanes(pk.reshape((-1, NPK)), W, idx, n)
        if plant & PLANT_EXTRAS:
            load_extras_lanes(X, W, idx, n)
            for r in range(n):
                payload_active(W, r, t[idx[r]], 0.0)  # an evaluation: no pick-up
        load_plant_lanes(shared, W, th, thd, pose, idx, n, pk.ndim == 2)
        for r in range(n):
            for q in range(3):
                W[(R_ATAU + q) * L + r] = tau[idx[r], q]
        measure_plant_lanes(shared, W, n, plant)
        for r in range(n):
            for q in range(3):
                thdd[idx[r], q] = W[(R_AOUT + q) * L + r]
            status[idx[r]] = int(W[R_AST * L + r])
        i, n = next_block(live, i, N, idx)


@njit(**_JIT)
def dynamics_batch(pk, th, thd, pose, M, C, G, J, health_out):
    n = th.shape[0]
    for i in range(n):
        par, ser = dynamics_one(pk, th[i], thd[i], pose[i], M[i], C[i], G[i], J[i])
        health_out[i, 0] = par
        health_out[i, 1] = ser


@njit(**_JIT)
def noc_batch(pk, th, thd, pose, T, Td, J, health_out):
    n = th.shape[0]
    for i in range(n):
        par, ser = noc_matrices(pk, th[i], thd[i], pose[i], T[i], Td[i], J[i])
        health_out[i, 0] = par
        health_out[i, 1] = ser


@njit(**_JIT)
def ik_batch(pk, pose, th, status):
    for i in range(pose.shape[0]):
        status[i] = ik_one(pk, pose[i], th[i])
