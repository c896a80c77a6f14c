"""The closure of the 3-RRR in JAX (float64): the closure terms, the singularity measures,
inverse kinematics (Eqs. A.1-A.8) and forward kinematics by Newton's method on the loop
closures (Eq. A.19), one robot at a time (``jax.vmap`` for many).

A port of :mod:`rrr3_gym._kernels.closure` (same arithmetic, same order of operations, so
the results agree to round-off), reading the same packed parameters ``pk``
(:meth:`rrr3_gym.RRR3Params.packed`, layout in :mod:`rrr3_gym._kernels`) and the same
status codes and tolerances (imported from there, declared once). Every function is pure
and traceable: no Python branch on a traced value, failures are status codes (float64, the
``STATUS_*`` of :mod:`rrr3_gym._kernels`), never exceptions.

Forward kinematics iterates as the numba kernel does (a ``lax.while_loop``: at most
``FK_MAXIT`` Newton steps, stopping after the first step below ``FK_STEP_TOL``, an assembly
mode jump beyond ``max_jump`` from the guess is a failure), and is differentiable through
the implicit function theorem (``jax.custom_jvp``: d pose = J d theta, J = A^-1 diag(Bd) the
platform Jacobian at the solution), so ``jax.grad`` of a rollout never differentiates the
loop (reverse mode cannot go through a ``while_loop``).
"""

from __future__ import annotations

import importlib

import jax
import jax.numpy as jnp

from rrr3_gym._kernels import (
    FK_MAXIT,
    FK_NEAR_SINGULAR,
    FK_STEP_TOL,
    STATUS_ASSEMBLY,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_SINGULAR,
    STATUS_UNREACHABLE,
)

# the module (rrr3_gym._kernels re-exports a function of the same name, ``closure``)
_closure = importlib.import_module("rrr3_gym._kernels.closure")

__all__ = [
    "closure_terms",
    "elbows",
    "health",
    "inverse_kinematics",
    "forward_kinematics",
    "first_failure",
]


def first_failure(status, new):
    """``status`` if it is already a failure, else ``new`` (a robot keeps its first failure)."""
    return jnp.where(status != STATUS_OK, status, new)


def elbows(pk, theta):
    """The elbows B_i = O_i + l1 (cos, sin) theta_i [m] as (bx0, by0, bx1, by1, bx2, by2), and
    s_i = l1 (cos, sin) theta_i (6,) [m]."""
    l1 = pk[6]
    s = (l1 * jnp.cos(theta[0]), l1 * jnp.sin(theta[0]), l1 * jnp.cos(theta[1]),
         l1 * jnp.sin(theta[1]), l1 * jnp.cos(theta[2]), l1 * jnp.sin(theta[2]))  # fmt: skip
    b = (pk[0] + s[0], pk[1] + s[1], pk[2] + s[2], pk[3] + s[3], pk[4] + s[4], pk[5] + s[5])
    return b, s


def closure_terms(pk, x, y, cp, sp, b):
    """The closure geometry at the pose (x, y, phi) with (cp, sp) = l3 (cos, sin) phi and the
    elbows ``b`` (:func:`elbows`): r_i = C_i - P, u_i = C_i - B_i, the third column
    cross(r_i, u_i) of A (rows [u_i, cross(r_i, u_i)], Eqs. A.9-A.10), the cofactors of its
    first row and det A: the numba kernel's own Python function
    (:func:`rrr3_gym._kernels.closure._closure_terms`, pure arithmetic), traced by JAX."""
    geo = (pk[7] * pk[7], pk[31], pk[32], pk[33], pk[34], pk[35], pk[36])
    return _closure._closure_terms.py_func(geo, x, y, cp, sp, *b)


def adjugate_rows(ct):
    """The rows of A^-1 (9 entries, row-major) from the closure terms ``ct``."""
    (_, _, _, _, _, _, ux0, uy0, ux1, uy1, ux2, uy2, a02, a12, a22, c00, c01, c02,
     det) = ct  # fmt: skip
    inv = 1.0 / det
    return (
        c00 * inv, (a02 * uy2 - uy0 * a22) * inv, (uy0 * a12 - a02 * uy1) * inv,
        c01 * inv, (ux0 * a22 - a02 * ux2) * inv, (a02 * ux1 - ux0 * a12) * inv,
        c02 * inv, (uy0 * ux2 - ux0 * uy2) * inv, (ux0 * uy1 - uy0 * ux1) * inv,
    )  # fmt: skip


def health(pk, theta, pose):
    """(parallel, serial) singularity measures in [0, 1] (:func:`rrr3_gym._kernels.health`):
    the Hadamard ratio |det A_n| of the row-normalised parallel Jacobian and the smallest
    |sin| of the angle between proximal and distal links, |Bd_i| / (l1 l2)."""
    l3 = pk[8]
    b, s = elbows(pk, theta)
    ct = closure_terms(pk, pose[0], pose[1], l3 * jnp.cos(pose[2]), l3 * jnp.sin(pose[2]), b)
    ux = (ct[6], ct[8], ct[10])
    uy = (ct[7], ct[9], ct[11])
    a2 = (ct[12], ct[13], ct[14])
    prod = 1.0
    for i in range(3):
        prod = prod * jnp.sqrt(ux[i] ** 2 + uy[i] ** 2 + (a2[i] / l3) ** 2)
    par = jnp.where(prod > 0.0, jnp.abs(ct[18] / l3) / jnp.where(prod > 0.0, prod, 1.0), 0.0)
    ser = 1.0
    for i in range(3):
        bd = s[2 * i] * uy[i] - s[2 * i + 1] * ux[i]
        ser = jnp.minimum(ser, jnp.abs(bd) / (pk[6] * pk[7]))
    return par, ser


def inverse_kinematics(pk, pose):
    """Eqs. A.1-A.8: theta_i = alpha_i + branch_i psi_i, alpha_i = atan2(y_2i, x_2i),
    psi_i = acos((l1^2 - l2^2 + r^2) / (2 l1 r)) [rad] of the pose (x, y, phi) [m, m, rad];
    returns (theta (3,), status): STATUS_UNREACHABLE if a leg cannot reach (theta then NaN
    in that leg)."""
    l1, l2, l3 = pk[6], pk[7], pk[8]
    theta, ok = [], True
    for i in range(3):
        ang = pose[2] + pk[9 + i]
        x2 = pose[0] - l3 * jnp.cos(ang) - pk[2 * i]
        y2 = pose[1] - l3 * jnp.sin(ang) - pk[2 * i + 1]
        rr = jnp.sqrt(x2 * x2 + y2 * y2)
        c = (l1 * l1 - l2 * l2 + rr * rr) / (2.0 * l1 * rr)
        ok = ok & (rr != 0.0) & (jnp.abs(c) <= 1.0)
        theta.append(jnp.arctan2(y2, x2) + pk[28 + i] * jnp.arccos(c))
    return jnp.stack(theta), jnp.where(ok, float(STATUS_OK), float(STATUS_UNREACHABLE))


def _newton_step(pk, x, y, phi, b):
    """One Newton step (dx, dy, dphi) on f_i = |C_i - B_i|^2 - l2^2 = 0 (Jacobian 2 A), with
    whether the residuals were finite and det A (:func:`rrr3_gym._kernels._newton_step`)."""
    l3 = pk[8]
    ct = closure_terms(pk, x, y, l3 * jnp.cos(phi), l3 * jnp.sin(phi), b)
    ux0, uy0, ux1, uy1, ux2, uy2 = ct[6:12]
    l2sq = pk[7] * pk[7]
    f0 = -0.5 * (ux0 * ux0 + uy0 * uy0 - l2sq)
    f1 = -0.5 * (ux1 * ux1 + uy1 * uy1 - l2sq)
    f2 = -0.5 * (ux2 * ux2 + uy2 * uy2 - l2sq)
    i = adjugate_rows(ct)
    dx = i[0] * f0 + i[1] * f1 + i[2] * f2
    dy = i[3] * f0 + i[4] * f1 + i[5] * f2
    dp = i[6] * f0 + i[7] * f1 + i[8] * f2
    finite = (f0 == f0) & (f1 == f1) & (f2 == f2)
    return dx, dy, dp, finite, ct[18]


def _fk_primal(pk, theta, guess, max_jump):
    """Newton from ``guess`` as :func:`rrr3_gym._kernels.fk_newton` (pose, status)."""
    b, _ = elbows(pk, theta)
    gx, gy, gphi = guess[0], guess[1], guess[2]

    def cond(c):
        return (c[3] < FK_MAXIT) & (c[4] == 0)

    def body(c):
        x, y, phi, it, _, st = c
        dx, dy, dp, finite, det = _newton_step(pk, x, y, phi, b)
        bad = ~finite | (det == 0.0)
        xn, yn, pn = x + dx, y + dy, phi + dp
        conv = jnp.maximum(jnp.maximum(jnp.abs(dx), jnp.abs(dy)), jnp.abs(dp)) < FK_STEP_TOL
        jump = jnp.maximum(jnp.maximum(jnp.abs(xn - gx), jnp.abs(yn - gy)), jnp.abs(pn - gphi))
        st = jnp.where(
            ~finite, float(STATUS_DIVERGED),
            jnp.where(det == 0.0, float(STATUS_SINGULAR),
                      jnp.where(jump <= max_jump, float(STATUS_OK), -1.0)),
        )  # fmt: skip
        x, y, phi = jnp.where(bad, x, xn), jnp.where(bad, y, yn), jnp.where(bad, phi, pn)
        return x, y, phi, it + 1, (bad | conv).astype(jnp.int32), st

    zero = jnp.zeros((), dtype=guess.dtype)
    x, y, phi, _, done, st = jax.lax.while_loop(
        cond, body, (gx, gy, gphi, jnp.int32(0), jnp.int32(0), zero)
    )
    # not converged in FK_MAXIT steps, or converged to another assembly mode: near a
    # singularity two modes merge (a singularity), else an assembly-mode jump (_fk_failure)
    par, ser = health(pk, theta, guess)
    classified = jnp.where(
        (par < FK_NEAR_SINGULAR) | (ser < FK_NEAR_SINGULAR),
        float(STATUS_SINGULAR),
        float(STATUS_ASSEMBLY),
    )
    st = jnp.where((done == 0) | (st < 0.0), classified, st)
    return jnp.stack([x, y, phi]), st


def platform_jacobian(pk, theta, pose):
    """J = A^-1 diag(Bd) (3, 3): (xdot, ydot, phidot) = J theta_dot at (theta, pose)."""
    l3 = pk[8]
    b, s = elbows(pk, theta)
    ct = closure_terms(pk, pose[0], pose[1], l3 * jnp.cos(pose[2]), l3 * jnp.sin(pose[2]), b)
    ux, uy = (ct[6], ct[8], ct[10]), (ct[7], ct[9], ct[11])
    bd = jnp.stack([s[2 * i] * uy[i] - s[2 * i + 1] * ux[i] for i in range(3)])
    return jnp.stack(adjugate_rows(ct)).reshape(3, 3) * bd[None, :]


@jax.custom_jvp
def forward_kinematics(pk, theta, guess, max_jump):
    """The pose (x, y, phi) [m, m, rad] of the assembly reached by Newton from ``guess``
    (Eq. A.19 for all legs at once) and a status (float): STATUS_OK, or STATUS_DIVERGED,
    STATUS_SINGULAR, STATUS_ASSEMBLY (no convergence in FK_MAXIT steps, or a jump farther
    than ``max_jump`` [m, rad] from the guess). Tangent: d pose = J d theta (the implicit
    function theorem on the closures; the guess does not move the solution)."""
    return _fk_primal(pk, theta, guess, max_jump)


@forward_kinematics.defjvp
def _forward_kinematics_jvp(primals, tangents):
    pk, theta, guess, max_jump = primals
    _, dtheta, _, _ = tangents
    pose, st = _fk_primal(pk, theta, guess, max_jump)
    dpose = platform_jacobian(pk, theta, pose) @ dtheta
    return (pose, st), (dpose, jnp.zeros_like(st))
