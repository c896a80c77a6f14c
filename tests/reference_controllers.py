"""Independent numpy oracles of the computed-torque and ADRC laws (:mod:`controllers.ctc`,
:mod:`controllers.adrc`), written for reading, not speed, as ``reference_dynamics`` is for
the physics.

They share no code with the compiled laws: the CTC oracle takes ``M`` and ``h = C theta_dot
+ G`` from the maximal-coordinate Lagrange model of :mod:`reference_dynamics` (not the NOC
kernels), the ADRC oracle writes the current discrete ESO in matrix form with its gain
placed by Ackermann's formula (not the closed-form gains).
"""

from __future__ import annotations

import math

import numpy as np
from reference_dynamics import reference_bias, reference_mass_matrix


def wrap(angle):
    """[-pi, pi) [rad]."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def ctc_torque(nominal, omega_n, zeta, theta, theta_dot, pose, theta_d, theta_dot_d,
               theta_ddot_d) -> np.ndarray:  # fmt: skip
    """tau = M(theta) v + h(theta, theta_dot) [Nm] of one robot, v = theta_ddot_d
    + 2 zeta omega_n (theta_dot_d - theta_dot) + omega_n^2 wrap(theta_d - theta)."""
    v = (
        np.asarray(theta_ddot_d)
        + 2.0 * zeta * omega_n * (np.asarray(theta_dot_d) - theta_dot)
        + omega_n**2 * wrap(np.asarray(theta_d) - theta)
    )
    mass = reference_mass_matrix(nominal, theta, pose)
    return mass @ v + reference_bias(nominal, theta, theta_dot, pose)


def current_eso_gain(omega_o: float, h: float) -> np.ndarray:
    """L (3,) of the current estimator z_k = z_bar + L (y_k - H z_bar): the poles of
    (I - L H) Phi = Phi - L (H Phi) at exp(-omega_o h), by Ackermann's formula for the pair
    (Phi, H Phi): L = alpha(Phi) O^-1 e_3, O = [H Phi; H Phi^2; H Phi^3]."""
    phi = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    hrow = np.array([1.0, 0.0, 0.0])
    beta = math.exp(-omega_o * h)
    coeffs = np.poly([beta, beta, beta])  # z^3 + a1 z^2 + a2 z + a3
    alpha = sum(c * np.linalg.matrix_power(phi, 3 - k) for k, c in enumerate(coeffs))
    obs = np.vstack([hrow @ np.linalg.matrix_power(phi, k) for k in (1, 2, 3)])
    return alpha @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0]))


class ReferenceADRC:
    """One robot's ADRC: per joint the state z = (theta^, theta_dot^, f^) of the model
    theta_ddot = f + b0 u, predicted exactly over the held torque and corrected by the
    current angle; u = (K_p e^ + K_d e_dot^ + theta_ddot_d - f^) / b0."""

    def __init__(self, omega_c: float, omega_o: float, inertia) -> None:
        self.kp, self.kd, self.omega_o = omega_c**2, 2.0 * omega_c, omega_o
        self.b0 = 1.0 / np.asarray(inertia, dtype=float)
        self.z = None  # (3 joints, 3 states)
        self.t_prev = None

    def __call__(self, t, theta, theta_dot, tau_applied, theta_d, theta_dot_d, theta_ddot_d):
        theta = np.asarray(theta, dtype=float)
        if self.z is None:
            self.z = np.column_stack([theta, theta_dot, np.zeros(3)])
        elif t > self.t_prev:
            h = t - self.t_prev
            phi = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
            gain = current_eso_gain(self.omega_o, h)
            for j in range(3):
                gamma = self.b0[j] * np.array([h * h / 2, h, 0.0])
                z_bar = phi @ self.z[j] + gamma * tau_applied[j]
                self.z[j] = z_bar + gain * wrap(theta[j] - z_bar[0])
        self.t_prev = t
        e = wrap(np.asarray(theta_d) - self.z[:, 0])
        e_dot = np.asarray(theta_dot_d) - self.z[:, 1]
        return (self.kp * e + self.kd * e_dot + theta_ddot_d - self.z[:, 2]) / self.b0
