"""The ideal kernels beside their plant twins run with zero extras, all in one run.

    python scripts/twin_kernels.py [--repeats 5] [--calls 20000]

Each pair of :mod:`rrr3_gym._kernels` (``rk4_lanes`` / ``rk4_plant_lanes``, and the same for
fk, load, accel, measure, batch, parallel, accel batch) is timed on the ideal path: the
ideal kernel, and the plant kernel with no per-robot parameters and no extras (plant flags
0, ``X`` of shape (0, NX)) on the same inputs. The ideal twins that cost no more were merged
away (``rk4_lanes``, ``fk_lanes``, ``load_lanes``, ``measure_lanes``, ``rk4_batch_parallel``):
their rows time the wrapper each was, kept here verbatim, against the plant kernel. The lanes kernels are timed inside compiled
loops (no Python in between, ns per call of LANES robots); the batch kernels as their
callers call them from Python (:meth:`rrr3_gym.plant.PlantPart.stepper`, ``acceleration``),
so the dispatch of the one argument more counts. Each row prints both times, the plant
twin's extra cost in percent (the min of ``--repeats`` interleaved runs; this machine is
shared: CPU time of this process, compare the rows of one run) and whether the two results are bitwise equal.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from numba import njit

from rrr3_gym import RRR3Params
from rrr3_gym import _kernels as K
from rrr3_gym.kinematics import inverse_kinematics

START = np.array([0.5, 0.3, -np.pi / 2])
NO_EXTRAS = np.zeros((0, K.NX))


# --- the merged ideal twins, as they were (one-line wrappers over the plant kernels) --------
@njit(inline="always")
def rk4_lanes(pk, W, n, dt, warm):
    K.rk4_plant_lanes(pk, W, n, dt, warm, np.int64(0))


@njit(inline="always")
def fk_lanes(pk, W, n, max_jump):
    K.fk_plant_lanes(pk, W, n, max_jump, np.bool_(False))


@njit(inline="always")
def load_lanes(pk, W, th, thd, pose, idx, n):
    K.load_plant_lanes(pk, W, th, thd, pose, idx, n, False)


@njit(inline="always")
def measure_lanes(pk, W, n):
    K.measure_plant_lanes(pk, W, n, np.int64(0))


@njit
def rk4_batch_parallel(pk, th, thd, pose, tau, dt, n_steps, status, t, n_chunks):
    return K.rk4_plant_batch_parallel(pk, NO_EXTRAS, th, thd, pose, tau, dt, n_steps,
                                      status, t, n_chunks)  # fmt: skip


def _state(n, seed=0):
    p = RRR3Params()
    rng = np.random.default_rng(seed)
    pose = START + rng.uniform(-0.02, 0.02, (n, 3))
    th = inverse_kinematics(p, pose)
    thd = rng.normal(0.0, 0.5, (n, 3))
    tau = rng.normal(0.0, 2.0, (n, 3))
    return p.packed(), th, thd, pose, tau


# --- the lanes kernels, inside compiled loops -----------------------------------------------
@njit
def _lanes_loop(which, plant, calls, pk, W, th, thd, pose, idx, n):
    """``calls`` calls of lanes kernel ``which`` (0 rk4, 1 fk, 2 load, 3 accel, 4 measure),
    the ideal one (``plant`` False) or its plant twin with zero flags; back at the start
    state every 200 calls (away from singularities). The zero flags are values made here
    (constants would compile other copies of the plant kernels)."""
    zero, no = np.int64(0), np.bool_(False)
    for k in range(calls):
        if k % 200 == 0:
            load_lanes(pk, W, th, thd, pose, idx, n)
            measure_lanes(pk, W, n)
        if which == 0:
            if plant:
                K.rk4_plant_lanes(pk, W, n, 1e-3, False, zero)
            else:
                rk4_lanes(pk, W, n, 1e-3, False)
        elif which == 1:
            if plant:
                K.fk_plant_lanes(pk, W, n, K.FK_MAX_JUMP, no)
            else:
                fk_lanes(pk, W, n, K.FK_MAX_JUMP)
        elif which == 2:
            if plant:
                K.load_plant_lanes(pk, W, th, thd, pose, idx, n, no)
            else:
                load_lanes(pk, W, th, thd, pose, idx, n)
        elif which == 3:
            if plant:
                K.accel_plant_lanes(pk, W, n, zero)
            else:
                K.accel_lanes(pk, W, n)
        else:
            if plant:
                K.measure_plant_lanes(pk, W, n, zero)
            else:
                measure_lanes(pk, W, n)


LANES_PAIRS = ("rk4_lanes", "fk_lanes", "load_lanes", "accel_lanes", "measure_lanes")


def lanes_rows(calls, repeats):
    pk, th, thd, pose, _ = _state(K.LANES)
    idx = np.arange(K.LANES)
    rows = []
    for which, name in enumerate(LANES_PAIRS):
        best = {False: math.inf, True: math.inf}
        W = {}
        for plant in (False, True):  # compile, and the bitwise check from the same start
            W[plant] = np.zeros(K.LANES_WS_SIZE)
            _lanes_loop(which, plant, 1000, pk, W[plant], th, thd, pose, idx, K.LANES)
        for _ in range(repeats):
            for plant in (False, True):
                w = np.zeros(K.LANES_WS_SIZE)
                start = time.process_time()
                _lanes_loop(which, plant, calls, pk, w, th, thd, pose, idx, K.LANES)
                best[plant] = min(best[plant], time.process_time() - start)
        equal = np.array_equal(W[False], W[True], equal_nan=True)
        rows.append((name, best[False] / calls * 1e9, best[True] / calls * 1e9, equal))
    return rows


# --- the batch kernels, called from Python as their callers call them ------------------------
def _rk4(plant, pk, tau, out, th, thd, pose, status, t):
    if plant:
        return K.rk4_plant_batch(pk, NO_EXTRAS, th, thd, pose, tau, 1e-3, 1, status, t)
    return K.rk4_batch(pk, th, thd, pose, tau, 1e-3, 1, status, t)


def _accel(plant, pk, tau, out, th, thd, pose, status, t):
    if plant:
        K.accel_plant_batch(pk, NO_EXTRAS, th, thd, pose, tau, t, out, status)
    else:
        K.accel_batch(pk, th, thd, pose, tau, out, status)


def _parallel(plant, pk, tau, out, th, thd, pose, status, t):
    if plant:
        return K.rk4_plant_batch_parallel(pk, NO_EXTRAS, th, thd, pose, tau, 1e-3, 1, status,
                                          t, 8)  # fmt: skip
    return rk4_batch_parallel(pk, th, thd, pose, tau, 1e-3, 1, status, t, 8)


def batch_rows(calls, repeats):
    rows = []
    for n in (1, 256):
        pk, th, thd, pose, tau = _state(n)
        for name, fn in (("rk4_batch", _rk4), ("accel_batch", _accel),
                         ("rk4_batch_parallel", _parallel)):  # fmt: skip
            k = max(50, calls // max(1, n // 4))
            best = {False: math.inf, True: math.inf}
            results = {}
            for _ in range(repeats):
                for plant in (False, True):
                    out = np.zeros((n, 3))
                    state = (th.copy(), thd.copy(), pose.copy(), np.zeros(n, np.int64),
                             np.zeros(n))  # fmt: skip
                    fn(plant, pk, tau, out, *state)  # compile / warm
                    start = time.process_time()
                    for _ in range(k):
                        fn(plant, pk, tau, out, *state)
                    best[plant] = min(best[plant], time.process_time() - start)
                    results[plant] = (*state, out)
            equal = all(
                np.array_equal(a, b) for a, b in zip(results[False], results[True], strict=True)
            )
            rows.append((f"{name} (N={n})", best[False] / k * 1e9, best[True] / k * 1e9, equal))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args(argv)
    rows = lanes_rows(args.calls, args.repeats) + batch_rows(args.calls // 4, args.repeats)
    print(
        f"{'pair (ideal path)':34s} {'ideal ns':>10s} {'plant(0) ns':>12s} {'extra':>8s}  bitwise"
    )
    for name, ideal, plant, equal in rows:
        extra = 100.0 * (plant / ideal - 1.0)
        print(f"{name:34s} {ideal:10.0f} {plant:12.0f} {extra:+7.1f}%  {equal}")


if __name__ == "__main__":
    main()
