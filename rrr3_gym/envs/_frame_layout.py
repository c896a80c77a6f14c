"""The layouts of the frame kernels' arrays and the records they are passed in, declared once.

The kernels (:mod:`rrr3_gym.envs._frame_kernel`, :mod:`rrr3_gym.envs._frame_measure`) take
their arrays grouped in a few records, each a named tuple declared here (:class:`PlantRecord`,
:class:`LawRecord`, ...) whose fields the kernels read by name (``io.obs``, ``state.istate``,
``sc.command``). From Python they are passed as plain tuples in the order of the record's
fields, and the compiled entry points name them (:func:`named_records`): numba's dispatcher
types a plain tuple argument in C but a named one in Python, 3.5 us more per call for the six
records (measured: 2.1 us against 5.6 us, plus 2.2 us to build them), a tenth of an env
step. N robots, one row each:

- ``plant = (pk, pk_all, X)``: ``pk`` (NPK,) the nominal packed parameters
  (:meth:`rrr3_gym.RRR3Params.packed`: the geometry of the measured FK, and the plant of
  every robot with ``ecfg[E_PLANT] = 0``); ``pk_all`` (N, NPK) each robot's own plant
  parameters (``PLANT_PER_LANE``), ``X`` (N, NX) its friction and payload
  (``PLANT_EXTRAS``, layout ``X_*`` of :mod:`rrr3_gym._kernels`); (0, .) when unused.
- ``law = (law, ccfg, ctrl)``: the compiled base law
  (:func:`controllers._dispatch.kernel_law`: the index of a built-in law, all of them in
  one compiled kernel, or the token of another, a kernel of its own), ``ccfg`` its packed
  configuration (1-D), ``ctrl`` (N, the law's STATE_SIZE) its state rows.
- ``task = (ecfg, ref, dist)``: ``ecfg`` the env configuration (offsets ``E_*``);
  ``ref`` (R, L, REF_SIZE) per physics step pose_d [m, m, rad], theta_d [rad], theta_dot_d
  [rad/s], pose_rate_d [m/s, m/s, rad/s], theta_ddot_d [rad/s^2] (offsets ``REF_*``); R = 1
  for one shared periodic table (indexed k mod L), R = N for per-robot chunks starting at
  ``istate[:, I_REF_START]``; ``dist`` (N, Ld, 3) disturbance torques [Nm] per physics
  step from ``istate[:, I_DIST_START]``.
- ``state = (phys, istate)``: ``phys`` (N, PHYS_SIZE) float (offsets ``P_*``): theta,
  theta_dot, pose, last applied torque, measured acceleration, platform Jacobian J, and what
  the controllers see (``P_M*``); ``istate`` (N, ISTATE_SIZE) int64 (offsets ``I_*``):
  status (``STATUS_*``), physics step k since reset, start steps of the reference and the
  disturbance chunks.
- ``chain = (scfg, sst)``: the signal chain of ``realism`` (:mod:`rrr3_gym._sensing`):
  each robot's sensors' and actuators' configuration (N, CONFIG_SIZE) and state
  (N, STATE_SIZE); (0, .) when ``ecfg[E_REAL] = 0``.
- ``io = (action, active, obs, out, rec, flags, due)``: the agent's ``action`` (N, 3)
  (clipped to [-1, 1]), ``active`` (N,) bool (the robots that step); written: ``obs``
  (N, obs_dim) (:data:`OBS_FIELDS`; the law's entries after the base ones, as mapped by
  ``ecfg``), ``out`` (N, OUT_SIZE) (offsets ``O_*``), ``rec`` (frame_skip, N, REC_SIZE) the
  physics-rate rows (``REC_*``; (0, N, REC_SIZE): none), ``flags`` (FLAGS_SIZE,) int64
  (``F_*``), ``due`` (N,) int8 (``DUE_*`` bits).
- ``ws = (W, lane, sc)``: one thread's work arrays: ``W`` the lanes workspace
  (LANES_WS_SIZE,) (rows ``R_*`` of :mod:`rrr3_gym._kernels`), ``lane`` (LANES, LANE_SIZE)
  the torques of each lane's step (offsets ``LN_*``), ``sc`` the signal chain's scratch
  (:class:`Scratch`, :func:`rrr3_gym.envs._frame_measure.scratch`). Built inside the
  kernels, so named from the start.

Every flat layout is declared once with :func:`rrr3_gym._layout.offsets`; numba folds these
module-level ints into the machine code of the kernels that read them. The one compiled
function here, :func:`named_records`, is inlined into the kernels' entry points.
"""

from __future__ import annotations

import math
from collections import namedtuple

from numba import njit

from rrr3_gym._jit import JIT
from rrr3_gym._layout import fields, offsets

# --- the records (their fields described in the module docstring) --------------------------
PlantRecord = namedtuple("PlantRecord", "pk pk_all X")
LawRecord = namedtuple("LawRecord", "law ccfg ctrl")
TaskRecord = namedtuple("TaskRecord", "ecfg ref dist")
StateRecord = namedtuple("StateRecord", "phys istate")
ChainRecord = namedtuple("ChainRecord", "scfg sst")
IORecord = namedtuple("IORecord", "action active obs out rec flags due")
WorkRecord = namedtuple("WorkRecord", "W lane sc")
Scratch = namedtuple(
    "Scratch", "sense_in sense_out fk_theta fk_guess fk_pose s r u A Bd b x command applied"
)
"""The signal chain's work arrays: sense in / out (12,), the measured theta, a guess and the
pose of its Jacobian (3,), geometry s, r, u (3, 2), A (3, 3), Bd, b, x (3,) of A x = b,
command and applied torque (3,). ``fk_guess`` is read by no kernel, but stays: without its
allocation the ideal frame of one robot ran 5 % slower (25.8-27.2 against 24.2-24.7 us,
interleaved runs; the heap layout of the arrays allocated after it, not its use)."""

RECORDS = (PlantRecord, LawRecord, TaskRecord, StateRecord, ChainRecord, IORecord)
"""The records a frame kernel takes from Python, in the order of its arguments."""


@njit(inline="always", **JIT)
def named_records(plant, law, task, state, chain, io):
    """The six records of a kernel's arguments (plain tuples, in the order of each record's
    fields) as the named tuples of :data:`RECORDS` (no copy: the same arrays)."""
    return (PlantRecord(*plant), LawRecord(*law), TaskRecord(*task), StateRecord(*state),
            ChainRecord(*chain), IORecord(*io))  # fmt: skip


# --- observation scales (documented in the env's docstring; tests hold them equal) --------
JOINT_ERROR_SCALE = 0.01  # [rad]
JOINT_RATE_ERROR_SCALE = 0.1  # [rad/s]
POSITION_ERROR_SCALE = 0.01  # [m]
ORIENTATION_ERROR_SCALE = 0.01  # [rad]
POSE_RATE_ERROR_SCALE = 0.1  # [m/s] for xdot, ydot; [rad/s] for phidot
JOINT_RATE_SCALE = 1.0  # [rad/s]
ACCELERATION_SCALE = 10.0  # [rad/s^2]
TORQUE_SCALE = 50.0  # [Nm]

# --- observation: the base entries of every mode (name, size, scale, unit) ------------------
_OBS_BASE = (
    ("joint_error", 3, JOINT_ERROR_SCALE, "rad"),
    ("joint_rate_error", 3, JOINT_RATE_ERROR_SCALE, "rad/s"),
    ("position_error_xy", 2, POSITION_ERROR_SCALE, "m"),
    ("orientation_error", 1, ORIENTATION_ERROR_SCALE, "rad"),
    ("pose_rate_error", 3, POSE_RATE_ERROR_SCALE, "m/s, m/s, rad/s"),
    ("phase", 2, 1.0, "-"),
    ("reference_joint_rate", 3, JOINT_RATE_SCALE, "rad/s"),
    ("measured_acceleration", 3, ACCELERATION_SCALE, "rad/s^2"),
    ("applied_torque", 3, TORQUE_SCALE, "Nm"),
)
(OB_JOINT_ERROR, OB_JOINT_RATE_ERROR, OB_POSITION_ERROR, OB_ORIENTATION_ERROR,
 OB_POSE_RATE_ERROR, OB_PHASE, OB_REF_JOINT_RATE, OB_ACCELERATION, OB_TORQUE,
 OBS_BASE_SIZE) = offsets(**{name: size for name, size, _, _ in _OBS_BASE})  # fmt: skip


def obs_fields(law_observation=()) -> tuple[tuple[str, int, int, float, str], ...]:
    """(name, start, size, scale, unit) of every observation entry: the base ones, then the
    law's ``OBSERVATION`` rows (name, state offset, size, scale, unit)."""
    rows = tuple((name, size, scale, unit) for name, size, scale, unit in _OBS_BASE) + tuple(
        (name, size, scale, unit) for name, _, size, scale, unit in law_observation
    )
    layout = fields(**{name: size for name, size, _, _ in rows})
    return tuple(
        (name, start, size, scale, unit)
        for (name, start, size), (_, _, scale, unit) in zip(layout, rows, strict=True)
    )


def observation_names(fields_=None) -> tuple[str, ...]:
    """One name per observation entry, in order: ``name`` for a field of size 1,
    ``name[i]`` (i from 0) for each entry of a longer one; ``fields_`` as :func:`obs_fields`
    returns them (default: AFC's / AFCAIL's observation)."""
    return tuple(
        name if size == 1 else f"{name}[{i}]"
        for name, _, size, _, _ in (OBS_FIELDS if fields_ is None else fields_)
        for i in range(size)
    )


def _paper_law_observation():
    from controllers import afcail

    return afcail.OBSERVATION


OBS_FIELDS = obs_fields(_paper_law_observation())
"""Observation slices (name, start, size, scale, unit) with AFC's / AFCAIL's base
controller (the largest observation; PID's ends after ``pid_integral``, the torque
action's after ``applied_torque``): raw value = obs[..., start:start + size] * scale."""
OBS_SLICES = {
    name: (slice(start, start + size), scale) for name, start, size, scale, _ in OBS_FIELDS
}
"""Observation field name -> (its slice of the observation, its scale)."""

# --- phys layout ---------------------------------------------------------------------------
(P_TH, P_THD, P_POSE, P_TAU, P_THDD, P_J, P_MTH, P_MTHD, P_MTHDD, P_MTAU, P_MPOSE, P_MJ,
 PHYS_SIZE) = offsets(
    theta=3, theta_dot=3, pose=3, tau=3, theta_ddot=3, jacobian=9,  # the true state
    # what the controllers and the observation see (``realism``; with ideal sensors copies
    # of the true ones): theta, theta_dot, theta_ddot, the record of the applied torque,
    # the pose = FK of the measured theta (nominal geometry) and J there
    m_theta=3, m_theta_dot=3, m_theta_ddot=3, m_tau=3, m_pose=3, m_jacobian=9,
)  # fmt: skip

# --- istate layout -------------------------------------------------------------------------
I_STATUS, I_STEP, I_REF_START, I_DIST_START, ISTATE_SIZE = offsets(
    status=1, step=1, ref_start=1, dist_start=1
)

# --- reference rows ------------------------------------------------------------------------
REF_POSE, REF_THETA, REF_THETA_DOT, REF_POSE_RATE, REF_THETA_DDOT, REF_SIZE = offsets(
    pose=3, theta=3, theta_dot=3, pose_rate=3, theta_ddot=3
)

# --- env configuration vector --------------------------------------------------------------
(E_FS, E_DT, E_GAIN, E_W_POS, E_W_ORI, E_W_EFF, E_S_POS, E_S_ORI, E_S_TAU, E_PHASE_PERIOD,
 E_REF_PERIODIC, E_REAL, E_PLANT, E_SAFETY, E_OBS_COUNT, E_OBS_MAP) = offsets(
    frame_skip=1,
    dt=1,  # physics step [s]
    gain=1,  # Nm per action unit (residual_scale or action_scale)
    w_pos=1, w_ori=1, w_eff=1,  # reward weights
    s_pos=1, s_ori=1, s_tau=1,  # reward scales [m], [rad], [Nm]
    phase_period=1,  # [s]
    ref_periodic=1,  # 1: ref is one table indexed k mod L
    real=1,  # 1: the signal chain of ``realism`` runs (sense / actuate); 0: ideal, copies
    plant=1,  # plant flags of rrr3_gym._kernels (PLANT_PER_LANE | PLANT_EXTRAS; 0: today's)
    safety=1,  # 1: the frame records the safety quantities (Q_PEAK_TORQUE ...; constraints on)
    obs_count=1,  # number of law observation entries
)  # fmt: skip
"""ecfg[E_OBS_MAP + 2 q], ecfg[E_OBS_MAP + 2 q + 1]: state offset (-1: 0) and scale of the
law's q-th observation entry (after OBS_BASE_SIZE); ecfg's size is E_OBS_MAP + 2 count."""
ECFG_REWARD = (
    (E_W_POS, "position_weight"), (E_W_ORI, "orientation_weight"),
    (E_W_EFF, "effort_weight"), (E_S_POS, "position_scale"),
    (E_S_ORI, "orientation_scale"), (E_S_TAU, "torque_scale"),
)  # fmt: skip
"""(ecfg offset, :class:`~rrr3_gym.envs.configs.TrackingReward` field) of each of the
reward's constants: ``ecfg`` is packed from the reward's fields by these names."""

# --- per-frame quantities (``out[:, O_QUANTITIES + Q_*]``) ---------------------------------
QUANTITIES = (
    # name, reduction over the frame's physics steps, unit, safety (recorded only with
    # ``ecfg[E_SAFETY]``), neutral value (a frame start; after a reset), meaning
    ("effort", "mean", "-", False, 0.0, "mean_j (applied tau_j / s_tau)^2"),
    ("position_error", "last", "m", False, 0.0, "||(x, y) - (x_d, y_d)|| at the frame's end"),
    ("orientation_error", "last", "rad", False, 0.0, "wrap(phi - phi_d) at the frame's end"),
    ("peak_torque", "max", "Nm", True, 0.0, "max_j |applied tau_j| of each physics step"),
    ("peak_joint_speed", "max", "rad/s", True, 0.0, "max_j |theta_dot_j| after each step"),
    (
        "min_parallel_conditioning",
        "min",
        "-",
        True,
        1.0,
        "sigma_min / sigma_max of A_n (rows [u_i, cross(r_i, u_i) / l3]) after each step",
    ),
    (
        "min_elbow_margin",
        "min",
        "rad",
        True,
        0.5 * math.pi,
        "min_i min(|beta_i|, pi - |beta_i|), beta_i the passive elbow angle, after each step",
    ),
    ("peak_position_error", "max", "m", True, 0.0, "||(x, y) - (x_d, y_d)|| after each step"),
)
"""The named per-frame quantities the frame kernel records for every robot and agent step
(the reward's terms and the constraints' are functions of them: :mod:`rrr3_gym.envs.terms`).
The safety ones are over the states after each physics step of the frame (t_{k+1} ..
t_{k+fs}) and the torques applied over them; with ``ecfg[E_SAFETY] = 0`` they are not
computed (left at their neutral values). A failed step's cover the steps before it."""
(Q_EFFORT, Q_POSITION_ERROR, Q_ORIENTATION_ERROR, Q_PEAK_TORQUE, Q_PEAK_JOINT_SPEED,
 Q_MIN_PARALLEL, Q_MIN_ELBOW, Q_PEAK_POSITION_ERROR, Q_SIZE) = offsets(
    **{name: 1 for name, *_ in QUANTITIES})  # fmt: skip
Q_NEUTRAL_PARALLEL = QUANTITIES[Q_MIN_PARALLEL][4]  # kappa <= 1: the start of a minimum
Q_NEUTRAL_ELBOW = QUANTITIES[Q_MIN_ELBOW][4]  # the margin <= pi / 2

# --- out layout ----------------------------------------------------------------------------
(O_POSITION_ERROR, O_ORIENTATION_ERROR, O_JOINT_ERROR, O_TORQUE, O_BASE_TORQUE, O_DISTURBANCE,
 O_REWARD, O_R_POS, O_R_ORI, O_R_EFF, O_POSE, O_POSE_D, O_MEASURED_JOINT_ERROR, O_QUANTITIES,
 OUT_SIZE) = offsets(
    position_error=1,  # [m]
    orientation_error=1,  # [rad]
    joint_error=3,  # [rad]
    torque=3,  # control torque of the last physics step [Nm]
    base_torque=3,  # base controller torque of the last physics step [Nm]
    disturbance=3,  # disturbance at the end of the step [Nm]
    reward=1,
    r_pos=1, r_ori=1, r_eff=1,  # reward terms (their sum is the reward)
    pose=3,  # platform pose at the end of the step
    pose_d=3,  # desired pose at the end of the step
    measured_joint_error=3,  # theta_d - measured theta [rad] (the controllers' view)
    quantities=Q_SIZE,  # the frame's quantities (Q_*)
)  # fmt: skip

# --- physics-rate record rows (``rec`` (frame_skip, N, REC_SIZE), optional) --------------------
(REC_STEP, REC_THETA, REC_THETA_DOT, REC_POSE, REC_THETA_DDOT, REC_DISTURBANCE, REC_TORQUE,
 REC_BASE_TORQUE, REC_POSITION_ERROR, REC_PRE_OK, REC_NEXT_POSE, REC_NEXT_POSITION_ERROR,
 REC_NEXT_ORIENTATION_ERROR, REC_NEXT_JOINT_ERROR, REC_NEXT_POSE_D, REC_NEXT_OK, REC_NEXT_THETA,
 REC_NEXT_THETA_DOT, REC_SIZE) = offsets(
    step=1,  # physics step k of the sample (t_k = k dt)
    theta=3, theta_dot=3, pose=3,  # the state at t_k [rad, rad/s, (m, m, rad)]
    theta_ddot=3,  # true at t_k under tau_{k-1} + d(t_k) (the law saw it through the sensors)
    disturbance=3,  # d(t_k) [Nm]
    torque=3,  # applied torque tau_k (base + action after the actuators) [Nm]
    base_torque=3,  # the base controller's part [Nm]
    position_error=1,  # ||(x, y) - (x_d, y_d)|| at t_k, as given to the law [m]
    pre_ok=1,  # 1: the sample at t_k was taken (the fields above are valid)
    next_pose=3,  # the state at t_{k+1} after the step: pose
    next_position_error=1,  # [m]
    next_orientation_error=1,  # phi - phi_d [rad]
    next_joint_error=3,  # theta_d - theta [rad]
    next_pose_d=3,  # desired pose at t_{k+1}
    next_ok=1,  # 1: the step to t_{k+1} and the measurement there succeeded
    next_theta=3, next_theta_dot=3,  # the state at t_{k+1}: theta [rad], theta_dot [rad/s]
)  # fmt: skip
"""One row per robot and physics step of a frame, written when ``rec.shape[0] > 0`` (the
caller zeroes it before each call; a robot's rows stop at its failure)."""

# flags
F_FAILED, F_REF_REFILL, F_DIST_REFILL, F_BAD_ACTION, FLAGS_SIZE = offsets(
    failed=1, ref_refill=1, dist_refill=1, bad_action=1
)
# per-robot bits of ``due``: its reference / disturbance chunk must be refilled before the
# next frame
DUE_REF, DUE_DIST = 1, 2

# --- per-lane torques of one step (``lane`` (LANES, LANE_SIZE) of the ``ws`` record) -------
(LN_ACTION, LN_BASE, LN_COMMAND, LN_EFFORT, LN_APPLIED, LN_PEAK_TORQUE, LN_PEAK_JOINT_SPEED,
 LN_MIN_PARALLEL, LN_MIN_ELBOW, LN_PEAK_POSITION_ERROR, LANE_SIZE) = offsets(
    action=3,  # the clipped action [-1, 1]
    base=3,  # the base controller's torque [Nm]
    command=3,  # base + gain action [Nm]
    effort=1,  # sum over the frame's steps of mean_j (applied_j / s_tau)^2
    applied=3,  # the applied torque after the actuators [Nm]
    # the frame's safety quantities so far (Q_PEAK_TORQUE ... Q_PEAK_POSITION_ERROR)
    peak_torque=1, peak_joint_speed=1, min_parallel=1, min_elbow=1, peak_position_error=1,
)  # fmt: skip
