"""Compiled (numba) physics kernels: the single source of truth for the equations.

Read this first; the parts, each a module of this package, in the order they build on
each other:

- :mod:`.closure`: the closure geometry (s_i, r_i, u_i, A, Bd), singularity measures,
  IK (Eqs. A.1-A.8) and FK Newton (Eq. A.19) of one robot; the status codes and tolerances.
- :mod:`.noc`: the readable NOC dynamics of one robot with explicit T, T_dot (Eqs. 1-8;
  :func:`noc_matrices`, :func:`dynamics_one`): the reference the tests hold the rest to.
- :mod:`.fast`: the same dynamics in closed form on scalars (:func:`_accel_body`, the
  hot path's loop body; :func:`accel_fast` for one robot).
- :mod:`.layout`: the layouts of the fast kernels: the lanes workspace rows ``R_*``
  (:data:`LANES` robots per SIMD block), the plant extras row ``X_*``, the plant flags.
- :mod:`.plant`: the plant extras in lanes (:mod:`rrr3_gym.realism`): per-lane
  parameters, motor and passive-joint friction, payload.
- :mod:`.lanes`: the SIMD-lane kernels: dynamics, FK Newton and one RK4 step for up to
  LANES robots at once (:func:`rk4_plant_lanes`; plant flags 0: the ideal path).
- :mod:`.batch`: loops over N robots (``*_batch``, serial and over numba threads).

All take a flat parameter vector ``pk`` (:meth:`RRR3Params.packed`). The public,
validated, batched API is in :mod:`rrr3_gym.kinematics`, :mod:`rrr3_gym.dynamics` and
:mod:`rrr3_gym.simulator`. This module re-exports every part's names, the private helpers too
(callers import ``rrr3_gym._kernels``, as when it was one file).

Packed layout of ``pk``::

    0:6   base O_i (x0, y0, x1, y1, x2, y2) [m]     6,7,8  l1, l2, l3 [m]
    9:12  platform angles a_i [rad]                  12:19  masses [kg]
    19:26 inertias about CoM [kg m^2]                26:28  gravity [m/s^2]
    28:31 branch (+1/-1)                              31:34, 34:37 cos a_i, sin a_i

The plant (:mod:`rrr3_gym.realism`): ``*_plant_*`` entry points beside the kernels above
(whose signatures and bits are unchanged) take ``plant`` flags: PLANT_PER_LANE, each lane
reads its own packed parameters from rows R_PK of ``W`` (robots of different masses or
link lengths share one SIMD block: :func:`load_params_lanes`); PLANT_EXTRAS, each lane's
friction and payload from rows R_X (layout ``X_*``, :func:`load_extras_lanes`,
:func:`rrr3_gym.realism.plant_extras`): the motor friction is a torque of the stage's own
rates, added before every dynamics evaluation (:func:`friction_lanes`); the payload (an
8th body) and the passive joints' friction are added to (M, h) after it and solved again.
``plant = 0`` runs exactly the ideal code.

Notation (the paper's Appendix A): s_i = B_i - O_i = l1 (cos th_i, sin th_i) (proximal link),
r_i = C_i - P = -l3 (cos(phi + a_i), sin(phi + a_i)), u_i = C_i - B_i (distal link),
E = rotation by +90 deg, cross(a, b) = a_x b_y - a_y b_x. Twists of planar bodies are
ordered (omega, v_x, v_y) about each body's centre of mass.

Status codes returned by kernels (``STATUS_*``) are turned into typed exceptions by the
Python layer.
"""

from __future__ import annotations

from rrr3_gym._kernels.batch import (  # noqa: F401
    _rk4_range,
    _rk4_span,
    accel_batch,
    accel_plant_batch,
    chunk_bounds,
    dynamics_batch,
    ik_batch,
    next_block,
    noc_batch,
    rk4_batch,
    rk4_plant_batch,
    rk4_plant_batch_parallel,
)
from rrr3_gym._kernels.closure import (  # noqa: F401
    _JIT,
    FK_MAX_JUMP,
    FK_MAXIT,
    FK_NEAR_SINGULAR,
    FK_STEP_TOL,
    MAX_JOINT_RATE,
    PARALLEL_SINGULAR_TOL,
    SERIAL_SINGULAR_TOL,
    STATUS_ASSEMBLY,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_SINGULAR,
    STATUS_UNREACHABLE,
    _closure_terms,
    _cross,
    _fk_consts,
    _fk_core,
    _fk_failure,
    _newton_step,
    closure,
    fk_newton,
    geometry,
    health,
    ik_one,
    jacobian_parts,
    solve3,
)
from rrr3_gym._kernels.fast import (  # noqa: F401
    _accel_body,
    _consts,
    _distal,
    _solve_body,
    accel_fast,
)
from rrr3_gym._kernels.lanes import (  # noqa: F401
    _rotate,
    _solve_lane,
    accel_lanes,
    accel_plant_lanes,
    accel_rows,
    first_failure,
    fk_plant_lanes,
    load_plant_lanes,
    measure_plant_lanes,
    pickup_lanes,
    resolve_lanes,
    rk4_plant_lanes,
    solve_lanes,
    store_lanes,
)
from rrr3_gym._kernels.layout import (  # noqa: F401
    LANES,
    LANES_WS_SIZE,
    N_ROWS,
    NPK,
    NX,
    PAYLOAD_AT_TOL,
    PLANT_EXTRAS,
    PLANT_PER_LANE,
    R_ACS,
    R_AJ,
    R_AMH,
    R_AOUT,
    R_APB,
    R_APOSE,
    R_AS,
    R_AST,
    R_ATAU,
    R_ATHD,
    R_B0,
    R_CS,
    R_FDONE,
    R_FIX,
    R_FST,
    R_G,
    R_J0,
    R_K,
    R_NTH,
    R_NTHD,
    R_PK,
    R_POSE,
    R_S,
    R_ST,
    R_STH,
    R_TAU,
    R_TH,
    R_THD,
    R_X,
    R_XON,
    R_XPICK,
    SERIES_MAX_ANGLE,
    STATUS_CLASSIFY,
    X_COULOMB,
    X_PAT,
    X_PCOULOMB,
    X_PINERTIA,
    X_PMASS,
    X_PMOMENTUM,
    X_POFFSET,
    X_PVISCOUS,
    X_VISCOUS,
    X_VSCALE,
)
from rrr3_gym._kernels.noc import (  # noqa: F401
    dynamics_one,
    noc_matrices,
)
from rrr3_gym._kernels.plant import (  # noqa: F401
    _extras_needed,
    _lane_consts,
    _lane_fk_consts,
    _passive_lane,
    _payload_lane,
    _smooth_friction,
    friction_lanes,
    lane_pk,
    load_extras_lanes,
    load_params_lanes,
    payload_active,
    payload_mass,
)
