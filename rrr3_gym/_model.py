"""The robot's model for a controller: joint-space mass matrix and bias of one robot, in
scalars (no array is allocated), for the compiled control laws that invert the dynamics
(computed torque, :mod:`controllers.ctc`).

The paper's NOC form (Eqs. 5-8) gives ``M(theta) theta_ddot + h(theta, theta_dot) = tau``
with ``M = T^T M_total T`` [kg m^2] and ``h = C theta_dot + G = T^T M_total T_dot theta_dot
- T^T W^g`` [Nm]. :func:`mass_bias` evaluates both by the simulator's own fast form
(``rrr3_gym._kernels._accel_body``, inlined: every temporary a local scalar), so with the
exact model a law sees bitwise the ``M`` and ``h`` the plant integrates. The readable,
allocating form is :func:`rrr3_gym._kernels.dynamics_one`; ``tests/test_model.py`` holds this
one to it and to the independent maximal-coordinates reference
(``tests/reference_dynamics.py``).
"""

from __future__ import annotations

import math

from numba import njit

import rrr3_gym._numba_cache  # noqa: F401  (before any cache=True kernel: keys the cache)
from rrr3_gym._kernels import _JIT, STATUS_OK, STATUS_SINGULAR, _accel_body

__all__ = ["mass_bias"]


@njit(inline="always", **_JIT)
def _consts_at(v, o):
    """``rrr3_gym._kernels._consts`` of the packed parameters stored at ``v[o:o + 37]``
    (read in place: a slice would be an array view, reference-counted at every call)."""
    return (
        v[o], v[o + 1], v[o + 2], v[o + 3], v[o + 4], v[o + 5], v[o + 6], v[o + 7], v[o + 8],
        v[o + 31], v[o + 32], v[o + 33], v[o + 34], v[o + 35], v[o + 36],
        v[o + 12], v[o + 13], v[o + 14], v[o + 15], v[o + 16], v[o + 17], v[o + 18],
        v[o + 19], v[o + 20], v[o + 21], v[o + 22], v[o + 23], v[o + 24], v[o + 25],
        v[o + 26], v[o + 27],
    )  # fmt: skip


@njit(**_JIT)
def mass_bias(v, o, theta, theta_dot, pose):
    """Joint-space mass matrix and bias (Eq. 5) of the robot whose packed parameters
    (:meth:`RRR3Params.packed`) are ``v[o:o + 37]`` (``v`` a float64 vector, e.g. a law's
    configuration with the model at offset ``o``), at the joint angles ``theta`` [rad] and
    rates ``theta_dot`` [rad/s] and the platform pose ``(x, y, phi)`` [m, m, rad] of the
    assembly mode (3-tuples or arrays; scalars are read, nothing is written).

    Returns ``(M00, M01, M02, M11, M12, M22, h0, h1, h2, status)``: the upper triangle of
    the symmetric ``M`` [kg m^2], ``h = C theta_dot + G`` [Nm] and ``STATUS_OK``, or
    ``STATUS_SINGULAR`` where the simulator's health check fails (a Jacobian's measure below
    ``PARALLEL_SINGULAR_TOL`` / ``SERIAL_SINGULAR_TOL``, or ``M`` not positive definite):
    the plant itself stops there.
    """
    l1, l3 = v[o + 6], v[o + 8]
    res = _accel_body(
        _consts_at(v, o),
        (l1 * math.cos(theta[0]), l1 * math.sin(theta[0]), l1 * math.cos(theta[1]),
         l1 * math.sin(theta[1]), l1 * math.cos(theta[2]), l1 * math.sin(theta[2])),
        (pose[0], pose[1], l3 * math.cos(pose[2]), l3 * math.sin(pose[2])),
        (theta_dot[0], theta_dot[1], theta_dot[2]), (0.0, 0.0, 0.0),
    )  # fmt: skip
    status = STATUS_SINGULAR if res[24] == STATUS_SINGULAR else STATUS_OK
    return res[15], res[16], res[17], res[18], res[19], res[20], res[21], res[22], res[23], status
