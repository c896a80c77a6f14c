"""The joint reference of a Cartesian trajectory, analytically: the table the env, the
closed-loop runner and the scripted policies track (Eqs. A.1-A.8 for the angles)."""

from __future__ import annotations

import numpy as np

from rrr3_gym.errors import UnreachablePoseError
from rrr3_gym.kinematics import inverse_kinematics, leg_points
from rrr3_gym.params import RRR3Params
from rrr3_gym.trajectories import make_trajectory

__all__ = ["joint_reference"]


def joint_reference(params: RRR3Params, trajectory, t) -> tuple[np.ndarray, ...]:
    """Joint reference of a Cartesian trajectory at times ``t`` (shape (T,) or scalar) [s].

    Returns ``(pose_d, theta_d, theta_dot_d, theta_ddot_d)``, each ``t.shape + (3,)``.
    Per leg, with ``u = C - B``, ``e = (cos theta, sin theta)``, ``n = (-sin theta, cos theta)``
    and the platform joint's velocity and acceleration ``C_dot``, ``C_ddot`` from the pose
    rates (``C = P - l3 e(phi + a_i)``)::

        theta_dot  = u . C_dot / (l1 u . n)                              (= J^-1 xdot)
        theta_ddot = (u . C_ddot + l1 theta_dot^2 u . e + |C_dot - B_dot|^2) / (l1 u . n)

    (first and second time derivatives of ``|C - B|^2 = l2^2``, ``B_dot = l1 theta_dot n``).
    """
    traj = make_trajectory(trajectory)
    t = np.asarray(t, dtype=np.float64)
    pose = traj.pose(t)
    vel = traj.velocity(t)
    acc = traj.acceleration(t)
    try:
        theta = inverse_kinematics(params, pose)
    except UnreachablePoseError as exc:
        # the user's argument is the trajectory (or the robot), not a pose
        raise UnreachablePoseError(
            f"trajectory {traj!r} leaves the workspace of the robot: {exc}"
        ) from exc
    if theta.ndim > 1:
        # IK returns angles in (-pi, pi]; joint 2 crosses pi on the paper's path. A motor angle
        # is continuous, so the reference is unwrapped along time.
        theta = np.unwrap(theta, axis=0)
    elbow, joint = leg_points(params, theta, pose)
    u = joint - elbow
    ang = pose[..., 2:3] + params.platform_angles
    ea = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # e(phi + a_i)
    na = np.stack([-np.sin(ang), np.cos(ang)], axis=-1)
    phid, phidd = vel[..., 2:3, None], acc[..., 2:3, None]
    c_dot = vel[..., None, :2] - params.l3 * phid * na
    c_ddot = acc[..., None, :2] - params.l3 * phidd * na + params.l3 * phid**2 * ea
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    n = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    u_n = params.l1 * np.sum(u * n, axis=-1)
    theta_dot = np.sum(u * c_dot, axis=-1) / u_n
    u_dot = c_dot - params.l1 * theta_dot[..., None] * n
    theta_ddot = (
        np.sum(u * c_ddot, axis=-1)
        + params.l1 * theta_dot**2 * np.sum(u * e, axis=-1)
        + np.sum(u_dot**2, axis=-1)
    ) / u_n
    return pose, theta, theta_dot, theta_ddot
