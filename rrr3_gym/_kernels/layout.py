"""Layouts of the fast kernels: the packed parameter vector's length, the plant extras
row (``X_*``) and the plant flags, and the rows of the lanes workspace ``W`` (``R_*``).

The hot loops run LANES robots at once in "lanes" (structure of arrays): every per-robot
scalar is a row of LANES floats of one flat workspace ``W`` (index row * LANES + lane), so
that LLVM turns each loop over the lanes into SIMD instructions. One robot (the public
scalar API) goes through the same loop body, so a robot's result does not depend on the
lane or the batch it is computed in (bitwise: no fast-math, no reassociation)."""

from __future__ import annotations

from rrr3_gym._layout import offsets

NPK = 37
"""Length of the packed parameter vector (:meth:`RRR3Params.packed`)."""
# The plant extras of one robot, a flat row (:func:`rrr3_gym.realism.plant_extras`):
# friction at the motors [Nm s/rad, Nm], the sigmoid's rate scale [rad/s], at the passive
# joints, and the payload (mass [kg], inertia about its CoM [kg m^2], CoM offset in the
# platform frame [m], pick-up time [s], 1.0 if a pick-up conserves the generalized momentum).
(X_VISCOUS, X_COULOMB, X_VSCALE, X_PVISCOUS, X_PCOULOMB, X_PMASS, X_PINERTIA, X_POFFSET,
 X_PAT, X_PMOMENTUM, NX) = offsets(
    viscous=3, coulomb=3, velocity_scale=1, passive_viscous=1, passive_coulomb=1,
    payload_mass=1, payload_inertia=1, payload_offset=2, payload_at=1, payload_momentum=1)  # fmt: skip
PLANT_PER_LANE = 1  # flag: each lane's parameters in rows R_PK (robots differ in a block)
PLANT_EXTRAS = 2  # flag: friction and payload of each lane in rows R_X
PAYLOAD_AT_TOL = 1e-9  # [s]: a step starting within this before ``at`` carries the payload

LANES = 8
"""Robots per SIMD block (two AVX2 vectors of 4 doubles; measured faster than 4 and 16)."""

# Rows of the lanes workspace (each LANES floats).
R_TH, R_THD, R_POSE = 0, 3, 6  # committed state: theta, theta_dot, pose
R_S, R_CS = 9, 15  # l1 (cos, sin) theta_i (6) and l3 (cos, sin) phi (2) of the state, exact
R_TAU = 17  # joint torque held over the step [Nm]
R_ST = 21  # status code of the last call (float)
# inputs and outputs of one dynamics evaluation
R_AS, R_APOSE, R_ACS, R_ATHD, R_ATAU = 22, 28, 31, 33, 36
R_AOUT, R_AJ, R_APB, R_AMH, R_AST = 39, 42, 51, 54, 63  # thdd, J, bias a_p, (M, h), status
# RK4
R_K = 64  # k1a k1b k2a k2b k3a k3b k4a k4b, 3 rows each
R_J0, R_B0 = 88, 97  # J and bias at the step's start (the pose predictor)
R_NTH, R_NTHD, R_STH = 100, 103, 106  # new theta, theta_dot; a stage's theta
R_G = 109  # FK guess (3)
R_FDONE, R_FST, R_FIX = 112, 113, 114  # FK: lane finished, its status, trig to recompute
# Plant mode (``plant`` flags of the ``*_plant_*`` entry points): per-lane parameters and the
# plant extras (friction, payload), rows appended after the ones above.
R_PK = 115  # NPK rows: the packed parameter vector of each lane (PLANT_PER_LANE)
R_X = R_PK + NPK  # NX rows: the plant extras of each lane (layout X_*, PLANT_EXTRAS)
R_XON = R_X + NX  # 1.0 while the payload is on the platform (Payload.at), else 0.0
R_XPICK = R_XON + 1  # 1.0 at the step of a momentum-conserving pick-up (until it is done)
N_ROWS = R_XPICK + 1
LANES_WS_SIZE = N_ROWS * LANES

STATUS_CLASSIFY = 99  # FK lanes: failed to converge or jumped; classified by _fk_failure
SERIES_MAX_ANGLE = 0.1  # [rad] below this a rotation's cos/sin come from their series
