"""Kinematics of the 3-RRR manipulator (paper Section 2.1-2.2 and Appendix).

All functions take and return float64 arrays with leading batch axes: ``pose`` is
(..., 3) = (x [m], y [m], phi [rad]), ``theta`` is (..., 3) active joint angles [rad].
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from rrr3_gym import _kernels as K
from rrr3_gym._validate import as_batch, triple_batches
from rrr3_gym.errors import (
    AssemblyModeError,
    InvalidInputError,
    SingularityError,
    UnreachablePoseError,
)
from rrr3_gym.params import RRR3Params, check_params

__all__ = [
    "inverse_kinematics",
    "forward_kinematics",
    "forward_kinematics_all",
    "leg_points",
    "platform_jacobian",
    "passive_joint_angles",
    "singularity_measures",
]

# Samples of the four-bar input angle psi on [-pi, pi) when bracketing the roots of
# Eq. A.19. Roots closer than ~2pi/N are still separated by the sign test unless they are
# (near-)tangential, i.e. the manipulator is at a parallel singularity.
_FK_GRID = 4096


def inverse_kinematics(p: RRR3Params, pose) -> np.ndarray:
    """Active joint angles theta (..., 3) [rad] for platform poses (..., 3), Eqs. A.1-A.8:

        theta_i = alpha_i + branch_i psi_i,  alpha_i = atan2(y_2i, x_2i),
        psi_i = acos((l1^2 - l2^2 + x_2i^2 + y_2i^2) / (2 l1 sqrt(x_2i^2 + y_2i^2))),

    with (x_2i, y_2i) = C_i - O_i. (The paper prints atan2(x, y): read as atan2(y, x).)
    Raises UnreachablePoseError when a leg cannot reach its platform joint.
    """
    p = check_params(p)
    poses, batch = as_batch("pose", pose, (3,))
    theta = np.empty_like(poses)
    status = np.zeros(len(poses), dtype=np.int64)
    K.ik_batch(p.packed(), poses, theta, status)
    bad = np.flatnonzero(status)
    if bad.size:
        k = bad[0]
        raise UnreachablePoseError(
            f"pose {poses[k].tolist()} is unreachable: a leg would need a reach outside "
            f"[|l1 - l2|, l1 + l2] = [{abs(p.l1 - p.l2):.3g}, {p.l1 + p.l2:.3g}] m "
            f"({bad.size} of {len(poses)} poses unreachable)"
        )
    return theta.reshape((*batch, 3))


def leg_points(p: RRR3Params, theta, pose) -> tuple[np.ndarray, np.ndarray]:
    """Elbows B_i and platform joints C_i, each (..., 3, 2) [m]."""
    p = check_params(p)
    (th, ps), batch = triple_batches(theta=theta, pose=pose)
    elbow = p.base + p.l1 * np.stack([np.cos(th), np.sin(th)], axis=-1)
    ang = ps[:, 2:3] + p.platform_angles
    joint = ps[:, None, :2] - p.l3 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return elbow.reshape((*batch, 3, 2)), joint.reshape((*batch, 3, 2))


def passive_joint_angles(p: RRR3Params, theta, pose) -> np.ndarray:
    """Relative angles of the six passive joints (..., 6) [rad], the paper's q_4..q_9:
    elbows (distal angle beta_i minus theta_i), then platform joints (phi minus beta_i),
    each wrapped to (-pi, pi]."""
    elbow, joint = leg_points(p, theta, pose)
    th = np.broadcast_to(np.asarray(theta, dtype=float), elbow.shape[:-1])
    phi = np.asarray(pose, dtype=float)[..., 2:3]
    d = joint - elbow
    beta = np.arctan2(d[..., 1], d[..., 0])
    rel = np.concatenate([beta - th, phi - beta], axis=-1)
    return np.angle(np.exp(1j * rel))


def _closure_parts(p: RRR3Params, th: np.ndarray, ps: np.ndarray):
    s = p.l1 * np.stack([np.cos(th), np.sin(th)], axis=-1)
    ang = ps[:, 2:3] + p.platform_angles
    r = -p.l3 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    u = ps[:, None, :2] + r - (p.base + s)
    return s, r, u


def singularity_measures(p: RRR3Params, theta, pose) -> tuple[np.ndarray, np.ndarray]:
    """Distance to both singularity types, each (...,) in [0, 1] (0 = singular):

    - parallel (type II): sigma_min / sigma_max of the parallel Jacobian A with rows
      [u_i, u_i . E (C_i - P) / l3], u_i = C_i - B_i (A t_p = B theta_dot);
    - serial (type I): min_i |u_i . E (B_i - O_i)| / (l1 l2), the |sine| of the elbow angle.
    """
    p = check_params(p)
    (th, ps), batch = triple_batches(theta=theta, pose=pose)
    s, r, u = _closure_parts(p, th, ps)
    cross_ru = r[..., 0] * u[..., 1] - r[..., 1] * u[..., 0]
    A = np.concatenate([u, (cross_ru / p.l3)[..., None]], axis=-1)
    sv = np.linalg.svd(A, compute_uv=False)
    parallel = sv[:, -1] / sv[:, 0]
    serial = np.min(np.abs(s[..., 0] * u[..., 1] - s[..., 1] * u[..., 0]), axis=-1) / (p.l1 * p.l2)
    return parallel.reshape(batch), serial.reshape(batch)


def platform_jacobian(p: RRR3Params, theta, pose) -> np.ndarray:
    """J (..., 3, 3) with (xdot, ydot, phidot) = J theta_dot, J = A^-1 B from the
    differentiated loop closures u_i . (dC_i - dB_i) = 0. Raises SingularityError at a
    parallel singularity (Hadamard ratio of A below ``_kernels.PARALLEL_SINGULAR_TOL``)."""
    p = check_params(p)
    (th, ps), batch = triple_batches(theta=theta, pose=pose)
    n = len(th)
    T = np.empty((n, 21, 3))
    Td = np.empty((n, 21, 3))
    J = np.empty((n, 3, 3))
    health = np.empty((n, 2))
    K.noc_batch(p.packed(), th, np.zeros_like(th), ps, T, Td, J, health)
    if np.any(health[:, 0] < K.PARALLEL_SINGULAR_TOL):
        k = int(np.argmin(health[:, 0]))
        raise SingularityError(
            f"parallel singularity at theta={th[k].tolist()}, pose={ps[k].tolist()}"
        )
    return J.reshape((*batch, 3, 3))


# --------------------------------------------------------------------------- forward
def forward_kinematics(p: RRR3Params, theta, guess) -> np.ndarray:
    """The platform pose (..., 3) for active joint angles ``theta`` in the assembly mode
    reached from ``guess`` (e.g. the previous pose), by the paper's method (Section 2.2,
    Eqs. A.11-A.19): every real assembly is found on the coupler curve of the four-bar
    D-A-B-E (legs 1, 2 and the platform side C_1 C_2) intersected with the circle of leg 3,
    the one nearest ``guess`` is chosen and polished by Newton's method on all three loop
    closures to machine precision. The returned phi is the branch of the angle nearest the
    guess's phi (no 2 pi jumps).

    Raises AssemblyModeError if ``theta`` admits no assembly at all.
    """
    p = check_params(p)
    (th, gs), batch = triple_batches(theta=theta, guess=guess)
    out = np.empty_like(gs)
    scale = np.array([1.0, 1.0, p.l3])  # compare angles as arc lengths at the platform joints
    for k in range(len(th)):
        sols = _fk_all_one(p, th[k])
        if len(sols) == 0:
            raise AssemblyModeError(f"theta={th[k].tolist()} admits no assembly of the platform")
        sols[:, 2] += 2 * np.pi * np.round((gs[k, 2] - sols[:, 2]) / (2 * np.pi))
        best = np.argmin(np.linalg.norm((sols - gs[k]) * scale, axis=1))
        out[k] = sols[best]
    return out.reshape((*batch, 3))


def forward_kinematics_all(p: RRR3Params, theta) -> np.ndarray:
    """Every real assembly mode (k, 3), k <= 6, for one set of joint angles theta (3,),
    by the paper's coupler-curve method (Eqs. A.11-A.19) with dense bracketing of the
    roots of Eq. A.19 over the four-bar input angle, Brent refinement and a Newton polish.
    phi is wrapped to (-pi, pi]. Tangential (double) roots, i.e. configurations on a
    parallel singularity, may be missed."""
    p = check_params(p)
    th, batch = as_batch("theta", theta, (3,))
    if batch != ():
        raise InvalidInputError(
            f"theta must have shape (3,) for forward_kinematics_all, got {batch + (3,)}"
        )
    return _fk_all_one(p, th[0])


def _coupler(p: RRR3Params, th: np.ndarray, psi, sign: float):
    """The generalised Eqs. A.11-A.18: for the four-bar D-A-B-E (D, E the elbows of legs
    1, 2; DA, EB distal links of length l2; AB the platform side C_1 C_2), the input angle
    psi of link DA gives A = C_1, the circle-circle intersection gives B = C_2 on the
    branch ``sign`` (the paper's +-sqrt in A.14), hence the platform pose and the coupler
    point C_3. Returns (pose (n, 3), f (n,), disc (n,)) with f the residual of Eq. A.19
    |C_3 - F|^2 - l2^2 and disc < 0 where the four-bar cannot close."""
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    elbow = p.base + p.l1 * np.stack([np.cos(th), np.sin(th)], axis=-1)  # D, E, F
    c0 = -p.l3 * np.stack([np.cos(p.platform_angles), np.sin(p.platform_angles)], axis=-1)
    side = c0[1] - c0[0]
    s = math.hypot(*side)
    A = elbow[0] + p.l2 * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    dv = elbow[1] - A
    d = np.linalg.norm(dv, axis=-1)
    a = (s * s - p.l2 * p.l2 + d * d) / (2.0 * d)
    disc = s * s - a * a
    h = np.sqrt(np.maximum(disc, 0.0))
    ev = dv / d[:, None]
    B = A + a[:, None] * ev + sign * h[:, None] * np.stack([-ev[:, 1], ev[:, 0]], axis=-1)
    gamma = np.arctan2(B[:, 1] - A[:, 1], B[:, 0] - A[:, 0])
    phi = gamma - math.atan2(side[1], side[0])
    cphi, sphi = np.cos(phi), np.sin(phi)

    def rot(v):
        return np.stack([cphi * v[0] - sphi * v[1], sphi * v[0] + cphi * v[1]], axis=-1)

    P = A - rot(c0[0])
    C3 = P + rot(c0[2])
    f = np.sum((C3 - elbow[2]) ** 2, axis=-1) - p.l2 * p.l2
    return np.column_stack([P, np.angle(np.exp(1j * phi))]), f, disc


def _fk_all_one(p: RRR3Params, th: np.ndarray) -> np.ndarray:
    psi = np.linspace(-np.pi, np.pi, _FK_GRID, endpoint=False)
    dpsi = psi[1] - psi[0]
    roots: list[tuple[float, float]] = []
    for sign in (1.0, -1.0):

        def f(x, sign=sign):
            return float(_coupler(p, th, x, sign)[1][0])

        _, fv, disc = _coupler(p, th, psi, sign)
        valid = disc >= 0.0
        for k in range(_FK_GRID):
            k2 = (k + 1) % _FK_GRID
            x0, x1 = psi[k], psi[k] + dpsi
            if valid[k] and valid[k2]:
                if fv[k] == 0.0:
                    roots.append((x0, sign))
                elif fv[k] * fv[k2] < 0.0:
                    roots.append((brentq(f, x0, x1, xtol=1e-15), sign))
            elif valid[k] != valid[k2]:
                # An edge of the four-bar's range: both branches meet there, so a root
                # can sit between the last valid sample and the edge on either branch.
                good, bad_x = (x0, x1) if valid[k] else (x1, x0)
                edge = _valid_edge(p, th, good, bad_x)
                fg, fe = fv[k] if valid[k] else fv[k2], f(edge)
                if fg * fe < 0.0:
                    roots.append((brentq(f, min(good, edge), max(good, edge), xtol=1e-15), sign))
    poses = []
    pk = p.packed()
    for x, sign in roots:
        guess = _coupler(p, th, x, sign)[0][0]
        pose = np.empty(3)
        if K.fk_newton(pk, th, guess, pose, 1e9) != K.STATUS_OK:
            continue
        pose[2] = math.remainder(pose[2], 2 * math.pi)
        if not any(np.allclose(pose, q, atol=1e-8) for q in poses):
            poses.append(pose)
    out = np.array(poses, dtype=float).reshape(-1, 3)
    assert len(out) <= 6, "a 3-RRR has at most six assembly modes"  # internal invariant
    return out


def _valid_edge(p, th, good: float, bad: float) -> float:
    for _ in range(60):
        mid = 0.5 * (good + bad)
        if _coupler(p, th, mid, 1.0)[2][0] >= 0.0:
            good = mid
        else:
            bad = mid
    return good
