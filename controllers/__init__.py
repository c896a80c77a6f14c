"""PID, AFC and AFCAIL controllers (batched, model-only).

Small stateful objects in the shape of stable-baselines3's ``ActionNoise``: ``reset(mask)``
for per-episode state and a call on one measurement returning joint torques [Nm]::

    tau = controller(t, theta, theta_dot, theta_ddot, tau_applied,
                     theta_d, theta_dot_d, theta_ddot_d, position_error=...)

Every array is ``(3,)`` for one robot or ``(N, 3)`` for ``num_robots=N`` (state per robot).
Gains and learning parameters are frozen dataclasses whose defaults are the paper's values
(Section 4). :mod:`controllers.afc` documents how the AFC algebraic loop is broken,
:mod:`controllers.afcail` how Eq. 13 is discretized.
"""

from controllers.afc import AFC, AFCConfig, loop_spectral_radius, proximal_link_inertia
from controllers.afcail import AFCAIL, AFCAILConfig
from controllers.pid import PID, PIDGains

__all__ = [
    "PID",
    "PIDGains",
    "AFC",
    "AFCConfig",
    "AFCAIL",
    "AFCAILConfig",
    "loop_spectral_radius",
    "proximal_link_inertia",
]
