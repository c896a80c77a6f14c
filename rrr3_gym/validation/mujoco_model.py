"""The 3-RRR as a MuJoCo model: an independent engine to cross-check our dynamics.

The model and the state mapping import nothing of :mod:`rrr3_gym.kinematics` or
:mod:`rrr3_gym.dynamics`; the geometry (Eqs. A.1-A.8, IK included) is recomputed from
:class:`~rrr3_gym.params.RRR3Params` alone, so an agreement with
:func:`rrr3_gym.dynamics.forward_dynamics` (paper Eqs. 5-8, NOC) is a real check. The runs
and the comparisons with rrr3_gym are :mod:`rrr3_gym.validation.agreement`.

Model
-----
The plane of the robot is the world x-y plane and every hinge turns about z, so no
out-of-plane motion exists. The kinematic tree is

    world -> motor hinge at O_1 -> proximal 1 -> elbow hinge at B_1 -> distal 1
          -> platform hinge at C_1 -> platform                        (leg 1 + platform)
    world -> motor hinge at O_i -> proximal i -> elbow hinge at B_i -> distal i   (i = 2, 3)

and the loops are closed by two ``connect`` equality constraints that pin the tip of
distal 2 (3) to the platform point C_2 (C_3). ``qpos`` holds *relative* angles:
motor_i = theta_i, elbow_i = beta_i - theta_i, platform = phi - beta_1, with beta_i the
absolute angle of distal link i. Body frames have their x axis along the link, so each
centre of mass is at (l/2, 0, 0); the platform's frame is at C_1 with its x axis at the
absolute angle phi, so the platform centre is at l3 (cos a_1, sin a_1, 0) in that frame.
Inertias: the paper's value about z; I/2 about the in-plane axes (a thin plate, which also
satisfies MuJoCo's triangle inequality; with z hinges only it has no effect).

Soft closure
------------
MuJoCo never makes a constraint rigid. Per constraint row it imposes, in the one-row
picture of its Computation chapter ("Constraint model"; the solver's regularizer
R = (1 - d)/d diag(A) generalises it)

    J qacc = d a_ref + (1 - d) J a_0,        a_ref = -Jdot qvel - b (J qvel) - k r,

with a_0 the unconstrained acceleration, impedance d = solimp[0..1] <= 0.9999 (a hard
limit of MuJoCo, ``mujoco.mjMAXIMP``), b = 2 / (d_max tc), k = d / (d_max^2 tc^2 zeta^2)
from solref = (tc, zeta). (Measured in MuJoCo 4.0.1: at a state with r = 0 and J qvel = 0,
``efc_aref`` equals minus the velocity-only relative acceleration of the paired sites,
i.e. the curvature term Jdot qvel *is* in a_ref.) Consequences, measured in
``scripts/mujoco_compare.py``:

* the (1 - d) term leaves a relative error of order 1e-5..1e-4 in ``qacc``. It lies in the
  constraint-normal direction (it only makes J qacc miss -Jdot qvel), so along a
  trajectory the Baumgarte terms b, k absorb it as a closure gap of ~1e-8 m and the motion
  on the constraint manifold is unaffected;
* hence :func:`joint_accelerations` offers ``closure="soft"`` (MuJoCo's own ``qacc``) and
  ``closure="rigid"`` (the rigid-loop limit from MuJoCo's own mass matrix, bias forces,
  constraint Jacobian and velocity-product accelerations, solved as a KKT system in numpy).

The z rows of each ``connect`` are identically zero (all hinges are about z): they carry
no force and cost nothing.

Units: m, rad, kg, kg m^2, s, N m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from rrr3_gym._jit import wrap_angle
from rrr3_gym._validate import is_int, is_real
from rrr3_gym.errors import InvalidInputError, UnreachablePoseError
from rrr3_gym.params import RRR3Params

__all__ = [
    "DEFAULT_SOLREF",
    "DEFAULT_SOLIMP",
    "build_mjcf",
    "make_model",
    "set_state",
    "read_pose",
    "read_state",
    "joint_accelerations",
    "closure_residual",
    "mechanical_energy",
    "platform_velocity",
]

DEFAULT_SOLREF = (2e-3, 1.0)
"""(time constant [s], damping ratio) of the loop closures: critically damped, tc = 2 ms =
2 timestep, the stiffest MuJoCo allows with ``refsafe`` at dt = 1 ms. Stiffer closures
(tc <= 1 ms) are under-resolved by a 1 ms step and agree worse (RK4) or blow up
(implicit/Euler); tc from 1.5 ms to 20 ms all keep RK4 trajectories within 2e-8 m."""
DEFAULT_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
"""Constant impedance d = 0.9999, MuJoCo's maximum (mjMAXIMP)."""

_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
_SOLVERS = ("Newton", "CG", "PGS")
_MOTORS = ("motor1", "motor2", "motor3")
_ELBOWS = ("elbow1", "elbow2", "elbow3")
_PLATFORM_JOINT = "platform_hinge"


def _fmt(values: Sequence[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _check_build_options(
    p, timestep, integrator, solver, solref, solimp, iterations, tolerance
) -> tuple[np.ndarray, np.ndarray]:
    """Check :func:`build_mjcf`'s arguments; (solref, solimp) as float arrays.

    Raises InvalidInputError naming the first bad argument.
    """
    if not isinstance(p, RRR3Params):
        raise InvalidInputError(f"p must be an RRR3Params, got {type(p).__name__}")
    if not (is_real(timestep) and math.isfinite(timestep) and timestep > 0):
        raise InvalidInputError(f"timestep must be a positive number of seconds, got {timestep!r}")
    if integrator not in _INTEGRATORS:
        raise InvalidInputError(f"integrator must be one of {_INTEGRATORS}, got {integrator!r}")
    if solver not in _SOLVERS:
        raise InvalidInputError(f"solver must be one of {_SOLVERS}, got {solver!r}")
    solref = np.asarray(solref, dtype=float)
    if solref.shape != (2,) or not np.all(np.isfinite(solref)):
        raise InvalidInputError(f"solref must be 2 finite numbers (tc [s], zeta), got {solref}")
    solimp = np.asarray(solimp, dtype=float)
    if solimp.shape not in ((3,), (5,)) or not np.all(np.isfinite(solimp)):
        raise InvalidInputError(f"solimp must be 3 or 5 finite numbers, got {solimp}")
    if not (is_int(iterations) and iterations > 0):
        raise InvalidInputError(f"iterations must be a positive int, got {iterations!r}")
    if not (is_real(tolerance) and tolerance >= 0):
        raise InvalidInputError(f"tolerance must be a number >= 0, got {tolerance!r}")
    return solref, solimp


def _inertial_xml(p: RRR3Params, pos_x: float, k: int) -> str:
    """``<inertial>`` of link body ``k`` (0-5 as in ``p.masses``), centre of mass at x = pos_x [m]."""
    i_z = p.inertias[k]
    return (
        f'<inertial pos="{pos_x!r} 0 0" mass="{float(p.masses[k])!r}" '
        f'diaginertia="{_fmt([i_z / 2, i_z / 2, i_z])}"/>'
    )


def _leg_xml(p: RRR3Params, i: int, inner: str) -> str:
    """Bodies of leg ``i`` (0-2): proximal, distal and its tip site; ``inner`` nests in distal."""
    l1, l2 = p.l1, p.l2
    ox, oy = p.base[i]
    return f"""
    <body name="proximal{i + 1}" pos="{_fmt([ox, oy, 0.0])}">
      <joint name="motor{i + 1}" type="hinge" axis="0 0 1"/>
      {_inertial_xml(p, l1 / 2, i)}
      <geom type="capsule" fromto="0 0 0 {l1!r} 0 0" size="0.015" rgba="0.2 0.4 0.8 1"/>
      <body name="distal{i + 1}" pos="{l1!r} 0 0">
        <joint name="elbow{i + 1}" type="hinge" axis="0 0 1"/>
        {_inertial_xml(p, l2 / 2, 3 + i)}
        <geom type="capsule" fromto="0 0 0 {l2!r} 0 0" size="0.01" rgba="0.8 0.5 0.2 1"/>
        <site name="tip{i + 1}" pos="{l2!r} 0 0" size="0.01"/>{inner}
      </body>
    </body>"""


def _platform_xml(p: RRR3Params, payload) -> str:
    """Platform body (hinged at C_1, the tip of distal 1), its sites and the welded payload."""
    l2, l3, a = p.l2, p.l3, p.platform_angles
    inertia = p.inertias
    to_centre = l3 * np.array([math.cos(a[0]), math.sin(a[0])])  # C_1 -> P, platform frame
    plat_sites = []
    for j in range(3):
        c_local = to_centre - l3 * np.array([math.cos(a[j]), math.sin(a[j])])
        pos = _fmt([c_local[0], c_local[1], 0.0])
        plat_sites.append(f'<site name="platform_c{j + 1}" pos="{pos}" size="0.012"/>')
    load = ""
    if not payload.is_zero:
        at = to_centre + np.asarray(payload.offset)
        i_z = payload.inertia
        load = f"""
          <body name="payload" pos="{_fmt([at[0], at[1], 0.0])}">
            <inertial pos="0 0 0" mass="{payload.mass!r}" diaginertia="{_fmt([i_z / 2, i_z / 2, i_z])}"/>
          </body>"""
    return f"""
        <body name="platform" pos="{l2!r} 0 0">
          <joint name="{_PLATFORM_JOINT}" type="hinge" axis="0 0 1"/>
          <inertial pos="{_fmt([to_centre[0], to_centre[1], 0.0])}" mass="{float(p.masses[6])!r}"
                    diaginertia="{_fmt([inertia[6] / 2, inertia[6] / 2, inertia[6]])}"/>
          <site name="platform_centre" pos="{_fmt([to_centre[0], to_centre[1], 0.0])}" size="0.02"/>
          {" ".join(plat_sites)}{load}
        </body>"""


def build_mjcf(
    p: RRR3Params,
    *,
    timestep: float = 1e-3,
    solref: Sequence[float] = DEFAULT_SOLREF,
    solimp: Sequence[float] = DEFAULT_SOLIMP,
    integrator: str = "RK4",
    solver: str = "Newton",
    tolerance: float = 1e-12,
    iterations: int = 100,
    refsafe: bool = True,
    payload=None,
) -> str:
    """MJCF text of the 3-RRR ``p`` (see the module docstring for the tree and the closure).

    Parameters
    ----------
    timestep : float
        ``mj_step`` step [s].
    solref : (2,) floats
        (time constant [s], damping ratio) of both ``connect`` closures.
    solimp : (3,) or (5,) floats
        Impedance (d_min, d_max, width [m], midpoint, power); d <= 0.9999 in MuJoCo.
    integrator : {"Euler", "RK4", "implicit", "implicitfast"}
    solver : {"Newton", "CG", "PGS"}
    tolerance, iterations :
        Constraint solver stopping rule.
    refsafe : bool
        MuJoCo's clamp of the time constant to >= 2 timestep (its default, kept on: a
        closure stiffer than the step can resolve is unstable).

    payload : :class:`~rrr3_gym.realism.Payload`, a dict of its fields, or None
        An extra body welded to the platform: mass, inertia about its centre of mass (z;
        half of it about x and y, as the links), centre of mass at P + R(phi) offset (the
        platform frame's x axis is at the absolute angle phi). Its ``at`` is not modelled
        (the payload is on from the start).

    Motors: ``motor`` actuators on the three base hinges, gear 1, no control limits, so
    ``data.ctrl`` is the joint torque tau [N m]. No damping, armature, limits or contacts.
    """
    from rrr3_gym.realism import Payload

    payload = Payload.make(payload)
    solref, solimp = _check_build_options(
        p, timestep, integrator, solver, solref, solimp, iterations, tolerance
    )
    eq_attrs = f'solref="{_fmt(solref)}" solimp="{_fmt(solimp)}"'
    gx, gy = p.gravity
    return f"""<mujoco model="rrr3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{float(timestep)!r}" gravity="{_fmt([gx, gy, 0.0])}" integrator="{integrator}"
          solver="{solver}" tolerance="{float(tolerance)!r}" iterations="{iterations}"
          jacobian="dense" cone="pyramidal">
    <flag contact="disable" refsafe="{"enable" if refsafe else "disable"}" energy="enable"
          warmstart="enable"/>
  </option>
  <default>
    <joint damping="0" armature="0" limited="false" frictionloss="0"/>
    <geom contype="0" conaffinity="0" mass="0"/>
  </default>
  <worldbody>{_leg_xml(p, 0, _platform_xml(p, payload))}{_leg_xml(p, 1, "")}{_leg_xml(p, 2, "")}
  </worldbody>
  <equality>
    <connect name="close2" site1="platform_c2" site2="tip2" {eq_attrs}/>
    <connect name="close3" site1="platform_c3" site2="tip3" {eq_attrs}/>
  </equality>
  <actuator>
    <motor name="tau1" joint="motor1" gear="1" ctrllimited="false"/>
    <motor name="tau2" joint="motor2" gear="1" ctrllimited="false"/>
    <motor name="tau3" joint="motor3" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def make_model(p: RRR3Params, **options) -> mujoco.MjModel:
    """Compiled :func:`build_mjcf` model; ``options`` are :func:`build_mjcf`'s keywords."""
    return mujoco.MjModel.from_xml_string(build_mjcf(p, **options))


# --- state mapping ----------------------------------------------------------------------


def _perp(v: np.ndarray) -> np.ndarray:
    """E v: v turned by +90 degrees."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _vector(name: str, value, size: int = 3) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be {size} finite floats, got {value!r}")
    return arr


def _leg_points(p: RRR3Params, theta: np.ndarray, pose: np.ndarray):
    """(O, B, C), each (3, 2): motors, elbows and platform joints (Eqs. A.1-A.8)."""
    centre, phi = pose[:2], pose[2]
    heading = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    elbows = p.base + p.l1 * heading
    offsets = phi + p.platform_angles
    joints = centre - p.l3 * np.stack([np.cos(offsets), np.sin(offsets)], axis=-1)
    return p.base, elbows, joints


def _joint_addresses(model: mujoco.MjModel) -> tuple:
    """qpos addresses (motors, elbows, platform), then dof addresses (same order)."""
    qmot = np.array([model.joint(n).qposadr[0] for n in _MOTORS])
    qelb = np.array([model.joint(n).qposadr[0] for n in _ELBOWS])
    qplat = int(model.joint(_PLATFORM_JOINT).qposadr[0])
    vmot = np.array([model.joint(n).dofadr[0] for n in _MOTORS])
    velb = np.array([model.joint(n).dofadr[0] for n in _ELBOWS])
    vplat = int(model.joint(_PLATFORM_JOINT).dofadr[0])
    return qmot, qelb, qplat, vmot, velb, vplat


def platform_velocity(p: RRR3Params, theta, theta_dot, pose) -> np.ndarray:
    """(xdot, ydot, phidot) from theta_dot by the velocity closure of each leg.

    Differentiating |C_i - B_i|^2 = l2^2 gives, with u_i = C_i - B_i and E the +90 degree
    rotation, u_i . (Pdot + phidot E (C_i - P)) = l1 theta_dot_i u_i . E (B_i - O_i) / l1,
    three linear equations in the platform twist.
    """
    theta, theta_dot, pose = (
        _vector("theta", theta),
        _vector("theta_dot", theta_dot),
        _vector("pose", pose),
    )
    base, elbows, joints = _leg_points(p, theta, pose)
    u = joints - elbows
    lhs = np.column_stack([u, np.einsum("ij,ij->i", u, _perp(joints - pose[:2]))])
    rhs = theta_dot * np.einsum("ij,ij->i", u, _perp(elbows - base))
    return np.linalg.solve(lhs, rhs)


def set_state(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    p: RRR3Params,
    theta,
    theta_dot,
    pose,
    pose_dot=None,
    *,
    tol: float = 1e-9,
) -> None:
    """Write our state into ``data.qpos``/``data.qvel`` (and run ``mj_forward``).

    theta, theta_dot : (3,) active joint angles [rad] and rates [rad/s].
    pose : (3,) platform (x [m], y [m], phi [rad]) of the same assembly as ``theta``.
    pose_dot : (3,) platform twist, or None to solve it from theta_dot
        (:func:`platform_velocity`); when given it must satisfy the velocity closure.

    The passive relative angles follow from the geometry: beta_i = atan2 of C_i - B_i,
    elbow_i = beta_i - theta_i, platform = phi - beta_1, and their rates from
    Cdot_i = Bdot_i + beta_dot_i E (C_i - B_i).
    Raises UnreachablePoseError if |C_i - B_i| differs from l2 by more than ``tol`` [m].
    """
    theta, theta_dot, pose = (
        _vector("theta", theta),
        _vector("theta_dot", theta_dot),
        _vector("pose", pose),
    )
    base, elbows, joints = _leg_points(p, theta, pose)
    u = joints - elbows
    lengths = np.linalg.norm(u, axis=1)
    if np.any(np.abs(lengths - p.l2) > tol):
        raise UnreachablePoseError(
            f"theta {theta.tolist()} and pose {pose.tolist()} do not close the loops: "
            f"|C_i - B_i| = {lengths.tolist()} m, expected l2 = {p.l2} m"
        )
    if pose_dot is None:
        pose_dot = platform_velocity(p, theta, theta_dot, pose)
    else:
        pose_dot = _vector("pose_dot", pose_dot)
    beta = np.arctan2(u[:, 1], u[:, 0])
    elbow_vel = theta_dot[:, None] * _perp(elbows - base)
    joint_vel = pose_dot[:2] + pose_dot[2] * _perp(joints - pose[:2])
    rel_vel = joint_vel - elbow_vel
    closure_rate = np.einsum("ij,ij->i", u, rel_vel) / p.l2
    if np.any(np.abs(closure_rate) > 1e-9 * (1.0 + np.abs(rel_vel).max())):
        raise InvalidInputError(
            f"pose_dot {pose_dot.tolist()} is inconsistent with theta_dot {theta_dot.tolist()}: "
            f"distal links would stretch at {closure_rate.tolist()} m/s"
        )
    beta_dot = np.einsum("ij,ij->i", _perp(u), rel_vel) / p.l2**2

    qmot, qelb, qplat, vmot, velb, vplat = _joint_addresses(model)
    data.qpos[qmot] = theta
    data.qpos[qelb] = wrap_angle(beta - theta)
    data.qpos[qplat] = wrap_angle(pose[2] - beta[0])
    data.qvel[vmot] = theta_dot
    data.qvel[velb] = beta_dot - theta_dot
    data.qvel[vplat] = pose_dot[2] - beta_dot[0]
    data.qacc_warmstart[:] = 0.0
    mujoco.mj_forward(model, data)


def read_pose(data: mujoco.MjData) -> np.ndarray:
    """Platform (x [m], y [m], phi [rad]) from MuJoCo's kinematics (phi in (-pi, pi])."""
    centre = data.site("platform_centre").xpos
    rot = data.body("platform").xmat
    return np.array([centre[0], centre[1], math.atan2(rot[3], rot[0])])


def read_state(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
    """(theta [rad], theta_dot [rad/s], pose) of the MuJoCo state."""
    qmot, _, _, vmot, _, _ = _joint_addresses(model)
    return data.qpos[qmot].copy(), data.qvel[vmot].copy(), read_pose(data)


def closure_residual(data: mujoco.MjData) -> np.ndarray:
    """(2, 3) gap [m] between platform joints C_2, C_3 and the distal tips (needs kinematics)."""
    return np.array([data.site(f"platform_c{j}").xpos - data.site(f"tip{j}").xpos for j in (2, 3)])


def mechanical_energy(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Kinetic + gravitational potential energy [J] at the current state (mj_forward'ed)."""
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy[0] + data.energy[1])


_CLOSURES = ("soft", "rigid")


def joint_accelerations(
    model: mujoco.MjModel, data: mujoco.MjData, *, closure: str = "soft"
) -> np.ndarray:
    """theta_ddot (3,) [rad/s^2] of the motor hinges at the current state and ``data.ctrl``.

    ``closure="soft"``: MuJoCo's ``qacc`` from ``mj_forward`` (soft closure, no Jdot qvel
    term; see the module docstring). ``closure="rigid"``: the rigid-loop limit

        [ M  J^T ] [ qacc ]   [ qfrc_actuator - qfrc_bias ]
        [ J   0  ] [ -f   ] = [ -Jdot qvel                ]

    with M (``mj_mulM``), qfrc_bias, the in-plane rows of ``efc_J`` and Jdot qvel (the
    relative acceleration of the paired sites at qacc = 0, ``mj_rnePostConstraint``) all
    taken from MuJoCo.
    """
    if closure not in _CLOSURES:
        raise InvalidInputError(f"closure must be one of {_CLOSURES}, got {closure!r}")
    mujoco.mj_forward(model, data)
    _, _, _, vmot, _, _ = _joint_addresses(model)
    if closure == "soft":
        return data.qacc[vmot].copy()

    nv = model.nv
    mass = np.zeros((nv, nv))
    for k, unit in enumerate(np.eye(nv)):  # mj_mulM: one signature across MuJoCo 3.x and 4.x
        column = np.zeros(nv)
        mujoco.mj_mulM(model, data, column, unit)
        mass[:, k] = column
    if data.nefc != 6:
        raise AssertionError(f"expected the 6 rows of two connect constraints, found {data.nefc}")
    in_plane = [0, 1, 3, 4]  # the z rows are identically zero: all hinges turn about z
    jac = data.efc_J.reshape(data.nefc, nv)[in_plane]

    saved_qacc = data.qacc.copy()
    data.qacc[:] = 0.0
    mujoco.mj_rnePostConstraint(model, data)  # body accelerations from velocities alone
    velocity_acc = []
    for j in (2, 3):
        acc = []
        for site in (f"platform_c{j}", f"tip{j}"):
            res = np.zeros(6)
            mujoco.mj_objectAcceleration(
                model, data, mujoco.mjtObj.mjOBJ_SITE, model.site(site).id, res, 0
            )
            acc.append(res[3:])
        velocity_acc.append(acc[0] - acc[1])  # same order as efc rows: site1 - site2
    data.qacc[:] = saved_qacc
    mujoco.mj_rnePostConstraint(model, data)
    jdot_qvel = np.concatenate(velocity_acc)[in_plane]

    kkt = np.block([[mass, jac.T], [jac, np.zeros((4, 4))]])
    rhs = np.concatenate([data.qfrc_actuator - data.qfrc_bias, -jdot_qvel])
    return np.linalg.solve(kkt, rhs)[vmot]
