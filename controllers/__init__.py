"""PID, AFC, AFCAIL, computed-torque and ADRC controllers (batched, model-only), and the
controller registry.

Each law is one module (:mod:`controllers.pid`, :mod:`controllers.afc`,
:mod:`controllers.afcail`, :mod:`controllers.ctc`, :mod:`controllers.adrc`): its equations, its configuration, its compiled per-robot update
and the batched object, a thin stateful wrapper around that update in the shape of
stable-baselines3's ``ActionNoise``: ``reset(mask)`` for per-episode state and a call on
one measurement returning joint torques [Nm]::

    tau = controller(t, theta, theta_dot, theta_ddot, tau_applied,
                     theta_d, theta_dot_d, theta_ddot_d, position_error=...)

Every array is ``(3,)`` for one robot or ``(N, 3)`` for ``num_robots=N`` (state per robot).
Gains and learning parameters are frozen dataclasses whose defaults are the paper's values
(Section 4). :mod:`controllers.afc` documents how the AFC algebraic loop is broken,
:mod:`controllers.afcail` how Eq. 13 is discretized. The contract of a controller and of a
compiled law is in :mod:`controllers._base`; :func:`controllers.registry.register` makes a
law module the env's ``controller=<name>``.
"""

from controllers import afc as _afc_law
from controllers import afcail as _afcail_law
from controllers import pid as _pid_law
from controllers import registry
from controllers._base import CompiledController, Controller
from controllers.afc import AFC, AFCConfig, loop_spectral_radius, proximal_link_inertia
from controllers.afcail import AFCAIL, AFCAILConfig
from controllers.pid import PID, PIDGains

registry.register("pid", _pid_law)
registry.register("afc", _afc_law)
registry.register("afcail", _afcail_law)

# isort: split
# the laws beyond the paper's, registered after them (their order in the registry, the env's
# ids and the comparison's rows)
from controllers import adrc as _adrc_law  # noqa: E402
from controllers import ctc as _ctc_law  # noqa: E402
from controllers.adrc import ADRC, ADRCConfig  # noqa: E402
from controllers.ctc import CTC, CTCConfig  # noqa: E402

registry.register("ctc", _ctc_law)
registry.register("adrc", _adrc_law)

__all__ = [
    "Controller",
    "CompiledController",
    "registry",
    "PID",
    "PIDGains",
    "AFC",
    "AFCConfig",
    "AFCAIL",
    "AFCAILConfig",
    "CTC",
    "CTCConfig",
    "ADRC",
    "ADRCConfig",
    "loop_spectral_radius",
    "proximal_link_inertia",
]
