"""Audit of bad input at every public entry point.

Every case is one call a user can make with one bad argument (NaN/inf, a wrong shape or
type, an unreachable pose, a non-physical parameter, an unknown name or keyword, a NaN
action, a step before reset). Each must raise a ValueError or TypeError subclass whose
message names the argument, the offending value and what was expected; ``match`` checks
all three where the message can carry them.

The inputs already checked by the module's own tests (``tests/test_<module>.py``) are not
repeated here; :func:`test_every_public_entry_point_is_audited` keeps this table complete.
"""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import agents.scripted
import controllers
import rrr3_gym
from agents.scripted import ScriptedPolicy
from controllers import (
    ADRC,
    AFC,
    AFCAIL,
    CTC,
    PID,
    ADRCConfig,
    AFCAILConfig,
    AFCConfig,
    CTCConfig,
    PIDGains,
    loop_spectral_radius,
    proximal_link_inertia,
)
from rrr3_gym import RRR3Params
from rrr3_gym import closed_loop as CL
from rrr3_gym import disturbances as D
from rrr3_gym import dynamics as DYN
from rrr3_gym import kinematics as KIN
from rrr3_gym import plant as PL
from rrr3_gym import simulator as SIM
from rrr3_gym import trajectories as TR
from rrr3_gym.envs.rrr3_track import RRR3TrackEnv
from rrr3_gym.envs.vector import RRR3TrackVectorEnv
from rrr3_gym.errors import (
    InvalidInputError,
    InvalidParameterError,
    ResetNeededError,
    StiffFrictionError,
    UnreachablePoseError,
)

P = RRR3Params()
POSE = np.array([0.5, 0.3, -np.pi / 2])  # start of the paper's path
THETA = KIN.inverse_kinematics(P, POSE)
Z = np.zeros(3)
NAN3 = [0.0, np.nan, 0.0]
INF3 = [np.inf, 0.0, 0.0]
FAR = [3.0, 3.0, 0.0]  # no leg reaches it


def _sim(**kw):
    sim = SIM.Simulator(P, **kw)
    sim.reset(pose=POSE)
    return sim


def _env(**kw):
    env = gym.make("RRR3Track-v0", **kw)
    env.reset(seed=0)
    return env


def _vec(n=2, **kw):
    env = gym.make_vec("RRR3Track-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    env.reset(seed=0)
    return env


def _measure(controller, **changes):
    """One controller call at rest with some arguments replaced."""
    args = dict(t=0.0, theta=Z, theta_dot=Z, theta_ddot=Z, tau=Z, theta_d=Z, theta_dot_d=Z)
    args["theta_ddot_d"] = Z
    position_error = changes.pop("position_error", 0.0)
    pose = changes.pop("pose", None)
    args.update(changes)
    return controller(*args.values(), position_error=position_error, pose=pose)


def _policy(controller="pid", **kw):
    return ScriptedPolicy(controller, gym.make("RRR3Track-v0"), **kw)


def case(entry, call, error, match, desc):
    return pytest.param(entry, call, error, match, id=f"{entry}: {desc}")


# fmt: off
CASES = [
    # ---------------------------------------------------------------- kinematics
    case("kinematics.inverse_kinematics", lambda: KIN.inverse_kinematics(P, POSE + 1j),
         InvalidInputError, r"pose must be a real float array of shape \(\.\.\., 3\), got complex",
         "complex pose"),
    case("kinematics.inverse_kinematics", lambda: KIN.inverse_kinematics(P, FAR),
         UnreachablePoseError,
         r"pose \[3.0, 3.0, 0.0\] is unreachable: a leg would need a reach outside "
         r"\[\|l1 - l2\|, l1 \+ l2\] = \[0.2, 1\] m", "unreachable pose: value and range"),
    case("kinematics.forward_kinematics", lambda: KIN.forward_kinematics(P, THETA, INF3),
         InvalidInputError, r"guess must be finite, got non-finite values in \[inf, 0.0, 0.0\]",
         "inf guess"),
    case("kinematics.forward_kinematics_all", lambda: KIN.forward_kinematics_all(P, NAN3),
         InvalidInputError, r"theta must be finite, got non-finite values in \[0.0, nan, 0.0\]",
         "nan theta"),
    case("kinematics.leg_points", lambda: KIN.leg_points(P, NAN3, POSE),
         InvalidInputError, r"theta must be finite, got .*nan", "nan theta"),
    case("kinematics.passive_joint_angles", lambda: KIN.passive_joint_angles(P, THETA, [0, 0]),
         InvalidInputError, r"pose must have shape \(\.\.\., 3\), got shape \(2,\)",
         "pose of shape (2,)"),
    case("kinematics.platform_jacobian", lambda: KIN.platform_jacobian(P, THETA, INF3),
         InvalidInputError, r"pose must be finite, got .*inf", "inf pose"),
    case("kinematics.singularity_measures",
         lambda: KIN.singularity_measures(P, THETA, np.zeros(4)),
         InvalidInputError, r"pose must have shape \(\.\.\., 3\), got shape \(4,\)",
         "pose of shape (4,)"),
    # ---------------------------------------------------------------- dynamics
    case("dynamics.joint_space_dynamics",
         lambda: DYN.joint_space_dynamics(P, THETA, Z, np.zeros((2, 2))),
         InvalidInputError, r"pose must have shape \(\.\.\., 3\), got shape \(2, 2\)",
         "pose of shape (2, 2)"),
    case("dynamics.forward_dynamics", lambda: DYN.forward_dynamics(P, THETA, INF3, Z, POSE),
         InvalidInputError, r"theta_dot must be finite, got .*inf", "inf theta_dot"),
    case("dynamics.noc_matrices", lambda: DYN.noc_matrices(P, NAN3, Z, POSE),
         InvalidInputError, r"theta must be finite, got .*nan", "nan theta"),
    case("dynamics.noc_matrices", lambda: DYN.noc_matrices("paper", THETA, Z, POSE),
         InvalidParameterError, r"p must be an RRR3Params, got str", "params of the wrong type"),
    case("dynamics.kinetic_energy", lambda: DYN.kinetic_energy(P, THETA, [1.0, 2.0], POSE),
         InvalidInputError, r"theta_dot must have shape \(\.\.\., 3\), got shape \(2,\)",
         "theta_dot of shape (2,)"),
    case("dynamics.potential_energy", lambda: DYN.potential_energy(P, THETA, [np.nan, 0, 0]),
         InvalidInputError, r"pose must be finite, got .*nan", "nan pose"),
    # ---------------------------------------------------------------- plant
    case("plant.Plant", lambda: PL.Plant(P, 0, 1e-3),
         InvalidInputError, r"num_robots must be a positive int, got 0", "num_robots=0"),
    case("plant.Plant", lambda: PL.Plant(P, 2, 0.5),
         InvalidInputError, r"dt must be a step in seconds in \(0, 0.1\], got 0.5", "dt=0.5"),
    case("plant.Plant", lambda: PL.Plant([P], 2, 1e-3),
         InvalidInputError, r"params must be an RRR3Params or a sequence of num_robots=2 "
         r"RRR3Params, got list of length 1", "one params for two robots"),
    case("plant.Plant", lambda: PL.Plant(P, 2, 1e-3, payload=[{"mass": 1.0}]),
         InvalidInputError, r"payload must be None, a Payload, a dict of its fields or a "
         r"sequence of num_robots=2 of them", "one payload for two robots"),
    case("plant.Plant", lambda: PL.Plant(P, 2, 1e-3, per_robot=1),
         InvalidInputError, r"per_robot must be a bool, got 1", "per_robot=1"),
    case("plant.Plant",
         lambda: PL.Plant(P, 1, 1e-3, friction={"coulomb": (5.0,) * 3, "velocity_scale": 1e-4}),
         StiffFrictionError, r"friction: the motor friction's stiffness", "stiff friction"),
    # ---------------------------------------------------------------- simulator
    case("simulator.Simulator", lambda: SIM.Simulator(5),
         InvalidInputError, r"params must be an RRR3Params or a sequence of num_robots=1 "
         r"RRR3Params, got 5", "params of the wrong type"),
    case("simulator.Simulator", lambda: SIM.Simulator(P, num_robots=True),
         InvalidInputError, r"num_robots must be None or a positive int, got True",
         "num_robots=True"),
    case("simulator.Simulator", lambda: SIM.Simulator(P, dt=np.nan),
         InvalidInputError, r"dt must be a step in seconds in \(0, 0.1\], got nan", "nan dt"),
    case("simulator.Simulator", lambda: SIM.Simulator(P, parallel="yes"),
         InvalidInputError, r"parallel must be None, True or False, got 'yes'", "parallel='yes'"),
    case("simulator.Simulator", lambda: SIM.Simulator(P, dtt=1e-3),
         TypeError, r"unexpected keyword argument 'dtt'", "unknown keyword"),
    case("simulator.Simulator.reset", lambda: SIM.Simulator(P).reset(theta=THETA),
         InvalidInputError, r"reset needs pose", "no pose"),
    case("simulator.Simulator.reset", lambda: SIM.Simulator(P).reset(pose=FAR),
         UnreachablePoseError, r"pose \[3.0, 3.0, 0.0\] is unreachable", "unreachable pose"),
    case("simulator.Simulator.reset",
         lambda: SIM.Simulator(P).reset(pose=POSE, theta_dot=INF3),
         InvalidInputError, r"theta_dot must be finite, got .*inf", "inf theta_dot"),
    case("simulator.Simulator.step", lambda: _sim().step(Z, n_steps=0),
         InvalidInputError, r"n_steps must be a positive int, got 0", "n_steps=0"),
    case("simulator.Simulator.step", lambda: _sim().step(Z, n_steps=1.5),
         InvalidInputError, r"n_steps must be a positive int, got 1.5", "n_steps=1.5"),
    case("simulator.Simulator.step", lambda: _sim().step("abc"),
         InvalidInputError, r"tau must be a float array of shape \(3,\) \[Nm\], got 'abc'",
         "tau of strings"),
    case("simulator.Simulator.step", lambda: _sim().step(INF3),
         InvalidInputError, r"tau must be finite \[Nm\], got \[inf, 0.0, 0.0\]", "inf tau"),
    case("simulator.Simulator.acceleration", lambda: SIM.Simulator(P).acceleration(Z),
         InvalidInputError, r"Simulator.acceleration called before reset\(\)", "before reset"),
    case("simulator.Simulator.acceleration", lambda: _sim().acceleration(NAN3),
         InvalidInputError, r"tau must be finite \[Nm\], got \[0.0, nan, 0.0\]", "nan tau"),
    case("simulator.Simulator.pose_rate", lambda: SIM.Simulator(P).pose_rate(),
         InvalidInputError, r"Simulator.pose_rate called before reset\(\)", "before reset"),
    case("simulator.status_reason", lambda: SIM.status_reason(99),
         InvalidInputError, r"code must be a kernel status code, one of \[0, 1, 2, 3, 4\], got 99",
         "unknown code"),
    # ---------------------------------------------------------------- params
    case("params.RRR3Params", lambda: RRR3Params(base=[[0, 0], [1, np.nan], [0.5, 0.8]]),
         InvalidParameterError, r"base must be finite, got \[\[0.0, 0.0\], \[1.0, nan\]",
         "nan base"),
    case("params.RRR3Params", lambda: RRR3Params(l1=np.inf),
         InvalidParameterError, r"l1 must be a positive finite length in metres, got inf",
         "inf l1"),
    case("params.RRR3Params", lambda: RRR3Params(inertias=[np.nan] * 7),
         InvalidParameterError, r"inertias must be finite, got \[nan", "nan inertias"),
    case("params.RRR3Params", lambda: RRR3Params(mass=1.0),
         TypeError, r"unexpected keyword argument 'mass'", "unknown keyword"),
    # ---------------------------------------------------------------- disturbances
    case("disturbances.make_disturbance", lambda: D.make_disturbance("paper", nme="x"),
         TypeError, r"unexpected keyword argument 'nme'", "unknown keyword"),
    case("disturbances.Zero", lambda: D.Zero(1.0),
         TypeError, r"takes 1 positional argument but 2 were given", "an argument"),
    case("disturbances.Harmonic", lambda: D.Harmonic(np.nan),
         InvalidInputError, r"amplitude must be finite \[Nm\], got nan", "nan amplitude"),
    case("disturbances.Harmonic", lambda: D.Harmonic(1.0, freq=2.0),
         TypeError, r"unexpected keyword argument 'freq'", "unknown keyword"),
    case("disturbances.Step", lambda: D.Step(np.nan, 0.0, 1.0),
         InvalidInputError, r"time must be finite \[s\], got nan", "nan time"),
    case("disturbances.Step", lambda: D.Step(1.0, 0.0, [1.0, np.inf, 0.0]),
         InvalidInputError, r"after must be finite \[Nm\], got \[1.0, inf, 0.0\]", "inf after"),
    case("disturbances.Switch", lambda: D.Switch(1.0, "paper", "nope"),
         InvalidInputError, r"after: unknown disturbance name 'nope'; expected one of \['none'",
         "unknown name"),
    case("disturbances.Sum", lambda: D.Sum("paper", 3),
         TypeError, r"terms\[1\] must be None, a name in \[.*\], a Disturbance, or a callable.*"
         r"got int", "term of the wrong type"),
    case("disturbances.CallableDisturbance", lambda: D.CallableDisturbance(3.0),
         TypeError, r"disturbance must be callable d\(t\) -> \(3,\) joint torques \[Nm\], got 3.0",
         "not callable"),
    case("disturbances.CallableDisturbance", lambda: D.CallableDisturbance(lambda t: INF3),
         InvalidInputError, r"disturbance: callable .* returned non-finite \[inf, 0.0, 0.0\] at t=0.0",
         "returns inf"),
    case("disturbances.HarmonicRange", lambda: D.HarmonicRange(amplitude=(np.nan, 1.0)),
         InvalidInputError, r"amplitude\[0\] must be finite \[Nm\], got nan", "nan range"),
    case("disturbances.OneOf", lambda: D.OneOf("paper", "none", weights="ab"),
         InvalidInputError, r"weights must be 2 non-negative numbers, got 'ab'", "weights 'ab'"),
    case("disturbances.OneOf", lambda: D.OneOf("paper", "none", weights=[np.nan, 1.0]),
         InvalidInputError, r"weights must be 2 non-negative numbers, not all 0, got \[nan, 1.0\]",
         "nan weight"),
    case("disturbances.Batched", lambda: D.Batched(["paper", "none"])([0.0, np.nan]),
         InvalidInputError, r"t must be finite \(s\), got \[0.0, nan\]", "nan time"),
    case("disturbances.Disturbance.__call__", lambda: D.PAPER("abc"),
         InvalidInputError, r"t must be a time in s \(a number or an array\), got 'abc'",
         "time 'abc'"),
    case("disturbances.Disturbance.sample", lambda: D.RANDOM.sample(3),
         TypeError, r"rng must be a numpy.random.Generator .*got int", "rng of the wrong type"),
    # ---------------------------------------------------------------- trajectories
    case("trajectories.make_trajectory", lambda: TR.make_trajectory(None),
         InvalidInputError, r"trajectory: None lacks callable method\(s\) \['pose', 'velocity', "
         r"'acceleration'\]", "None"),
    case("trajectories.Pulsating", lambda: TR.Pulsating(amplitude=(np.inf, 0.1)),
         InvalidInputError, r"amplitude\[0\] must be finite \[m\], got inf", "inf amplitude"),
    case("trajectories.Circle", lambda: TR.Circle(centre=(np.nan, 0.3)),
         InvalidInputError, r"centre\[0\] must be finite \[m\], got nan", "nan centre"),
    case("trajectories.Circle", lambda: TR.Circle(center=(0.6, 0.3)),
         TypeError, r"unexpected keyword argument 'center'", "unknown keyword"),
    case("trajectories.Lissajous", lambda: TR.Lissajous(period=np.inf),
         InvalidInputError, r"period must be positive and finite \[s\], got inf", "inf period"),
    case("trajectories.Hold", lambda: TR.Hold(target=(0.6, np.nan, 0.0)),
         InvalidInputError, r"target\[1\] must be finite \[m\], got nan", "nan target"),
    case("trajectories.CustomTrajectory", lambda: TR.CustomTrajectory(3.0),
         InvalidInputError, r"trajectory: 3.0 lacks callable method\(s\)", "no methods"),
    case("trajectories.Trajectory.velocity", lambda: TR.PAPER.velocity([0.0, np.inf]),
         InvalidInputError, r"t must be finite \(s\), got \[0.0, inf\]", "inf time"),
    # ---------------------------------------------------------------- closed loop
    case("closed_loop.run_closed_loop", lambda: CL.run_closed_loop(None, None, duration=0.01),
         InvalidInputError, r"controller must be a controller of `controllers` \(PID, AFC, "
         r"AFCAIL\) or an object with reset\(\) and the same call, got None", "controller None"),
    case("closed_loop.run_closed_loop", lambda: CL.run_closed_loop(None, "pid", duration=0.01),
         InvalidInputError, r"controller must be a controller .*got 'pid'", "controller name"),
    case("closed_loop.run_closed_loop",
         lambda: CL.run_closed_loop(None, PID(), disturbance=lambda t: [1.0, 2.0], duration=0.01),
         InvalidInputError, r"disturbance: callable .* returned shape \(2,\) at t=0.0; expected "
         r"\(3,\) joint torques \[Nm\]", "disturbance callable of shape (2,)"),
    case("closed_loop.run_closed_loop",
         lambda: CL.run_closed_loop(None, PID(), disturbance=lambda t: NAN3, duration=0.01),
         InvalidInputError, r"disturbance: callable .* returned non-finite \[0.0, nan, 0.0\] at t=0.0",
         "disturbance callable returning nan"),
    case("closed_loop.run_closed_loop",
         lambda: CL.run_closed_loop(None, PID(), trajectory=TR.Circle(radius=2.0), duration=0.01),
         UnreachablePoseError, r"trajectory Circle\(.*radius=2.0.*\) leaves the workspace of the "
         r"robot: pose \[2.6, 0.3, .*\] is unreachable", "unreachable trajectory"),
    case("closed_loop.run_closed_loop",
         lambda: CL.run_closed_loop(None, PID(), duration=0.01, dt=np.nan),
         InvalidInputError, r"dt must be a step in seconds in \(0, 0.01\], got nan", "nan dt"),
    case("closed_loop.run_closed_loop", lambda: CL.run_closed_loop(None, PID(), duration=np.inf),
         InvalidInputError, r"duration must be a positive number of seconds, got inf",
         "inf duration"),
    case("closed_loop.run_closed_loop", lambda: CL.run_closed_loop("paper", PID()),
         InvalidInputError, r"params must be an RRR3Params or None, got str", "params 'paper'"),
    case("closed_loop.joint_reference", lambda: CL.joint_reference(P, "paper", np.nan),
         InvalidInputError, r"t must be finite \(s\), got .*nan", "nan time"),
    case("closed_loop.joint_reference",
         lambda: CL.joint_reference(P.replace(l1=0.1, l2=0.2), "paper", 0.0),
         UnreachablePoseError, r"trajectory Pulsating\(.*\) leaves the workspace of the robot: "
         r".*\[0.1, 0.3\] m", "robot too small for the path"),
    case("closed_loop.summarize", lambda: CL.summarize({"t": np.zeros(3)}),
         InvalidInputError, r"result must be a dict returned by run_closed_loop \(keys \['t', "
         r"'position_error'.*\]\), got dict with keys \['t'\]", "missing keys"),
    case("closed_loop.summarize", lambda: CL.summarize(3),
         InvalidInputError, r"result must be a dict returned by run_closed_loop .*got int",
         "not a dict"),
    # ---------------------------------------------------------------- controllers
    case("controllers.PIDGains", lambda: PIDGains(kd=np.inf),
         InvalidParameterError, r"kd must be finite and >= 0 \[Nm s/rad\], got inf", "inf kd"),
    case("controllers.PIDGains", lambda: PIDGains(ki="1"),
         InvalidParameterError, r"ki must be a real number \[Nm/\(rad s\)\], got '1'", "ki '1'"),
    case("controllers.PID", lambda: PID({"kp": 1.0}),
         TypeError, r"gains must be a PIDGains, got dict", "gains of the wrong type"),
    case("controllers.PID", lambda: PID(num_robots=1.5),
         InvalidParameterError, r"num_robots must be None \(one robot\) or a positive int, got 1.5",
         "num_robots=1.5"),
    case("controllers.PID.__call__", lambda: _measure(PID(), t=np.nan),
         InvalidInputError, r"t must be finite \[s\], got nan", "nan time"),
    case("controllers.PID.__call__", lambda: _measure(PID(), tau=INF3),
         InvalidInputError, r"tau must be finite \[Nm\], got \[inf, 0.0, 0.0\]", "inf tau"),
    case("controllers.PID.__call__", lambda: _measure(PID(num_robots=2), theta=np.zeros((3, 3))),
         InvalidInputError, r"theta must have shape \(2, 3\) or \(3,\) \[rad\], got shape \(3, 3\)",
         "batch of the wrong size"),
    case("controllers.PID.reset", lambda: PID(num_robots=2).reset([1, 0]),
         InvalidInputError, r"mask must be None or a bool array of shape \(2,\), got \[1, 0\]",
         "int mask"),
    case("controllers.AFCConfig", lambda: AFCConfig(inertia=(np.nan, 1.0, 1.0)),
         InvalidParameterError, r"inertia\[0\] must be a finite real number \[kg m\^2\], got nan",
         "nan inertia"),
    case("controllers.AFC", lambda: AFC(config=AFCAILConfig()),
         TypeError, r"config must be an AFCConfig, got AFCAILConfig", "config of the wrong type"),
    case("controllers.AFC", lambda: AFC(inertia=NAN3),
         InvalidInputError, r"inertia must be finite \[kg m\^2\], got \[0.0, nan, 0.0\]",
         "nan inertia"),
    case("controllers.AFC.__call__", lambda: _measure(AFC(), theta_ddot=NAN3),
         InvalidInputError, r"theta_ddot must be finite \[rad/s\^2\], got \[0.0, nan, 0.0\]",
         "nan acceleration"),
    case("controllers.AFCAILConfig", lambda: AFCAILConfig(goal=np.nan),
         InvalidParameterError, r"goal must be finite and > 0 \[m\], got nan", "nan goal"),
    case("controllers.AFCAILConfig", lambda: AFCAILConfig(inertia_bounds=(0.1, np.inf)),
         InvalidParameterError, r"inertia_bounds\[1\] must be finite and > 0 \[kg m\^2\], got inf",
         "inf bound"),
    case("controllers.AFCAILConfig", lambda: AFCAILConfig().replace(gaol=1.0),
         TypeError, r"unexpected keyword argument 'gaol'", "unknown keyword"),
    case("controllers.AFCAIL", lambda: AFCAIL(initial_inertia="rand"),
         InvalidParameterError, r"initial_inertia must be an array \[kg m\^2\], None or 'random', "
         r"got 'rand'", "unknown initial_inertia name"),
    case("controllers.AFCAIL", lambda: AFCAIL(initial_inertia="random", seed="a"),
         InvalidParameterError, r"seed must be None or an int >= 0, got 'a'", "seed 'a'"),
    case("controllers.AFCAIL", lambda: AFCAIL(num_robots="a", initial_inertia="random"),
         InvalidParameterError, r"num_robots must be None \(one robot\) or a positive int, got 'a'",
         "num_robots 'a' with a random draw"),
    case("controllers.AFCAIL.__call__", lambda: _measure(AFCAIL(), position_error=np.nan),
         InvalidInputError, r"position_error must be finite \[m\], got nan", "nan position_error"),
    case("controllers.AFCAIL.__call__",
         lambda: _measure(AFCAIL(num_robots=2), position_error=np.zeros(3)),
         InvalidInputError, r"position_error must be a number or shape \(2,\) \[m\], got shape "
         r"\(3,\)", "position_error of shape (3,)"),
    case("controllers.loop_spectral_radius", lambda: loop_spectral_radius(NAN3, np.eye(3)),
         InvalidInputError, r"inertia must be finite, got .*nan", "nan inertia"),
    case("controllers.loop_spectral_radius", lambda: loop_spectral_radius(Z + 1, np.eye(2)),
         InvalidInputError, r"mass_matrix must have shape \(\.\.\., 3, 3\), got shape \(2, 2\)",
         "mass matrix of shape (2, 2)"),
    case("controllers.loop_spectral_radius",
         lambda: loop_spectral_radius(Z + 1, np.zeros((3, 3))),
         InvalidInputError, r"mass_matrix must be invertible .*got \[\[0.0, 0.0, 0.0\]",
         "singular mass matrix"),
    case("controllers.proximal_link_inertia", lambda: proximal_link_inertia("paper"),
         InvalidParameterError, r"params must be an RRR3Params, got str", "params 'paper'"),
    case("controllers.CTCConfig", lambda: CTCConfig(natural_frequency=0),
         InvalidParameterError, r"natural_frequency must be finite and > 0 \[rad/s\], got 0.0",
         "zero natural frequency"),
    case("controllers.CTCConfig", lambda: CTCConfig(nominal="paper"),
         InvalidParameterError, r"nominal must be an RRR3Params or None .*got str", "nominal str"),
    case("controllers.CTC", lambda: CTC({"natural_frequency": 20.0}),
         InvalidParameterError, r"config must be a CTCConfig, got dict", "config of the wrong type"),
    case("controllers.CTC.__call__", lambda: _measure(CTC(num_robots=2), pose=np.zeros((3, 3))),
         InvalidInputError, r"pose must have shape \(2, 3\) or \(3,\) \[m, m, rad\], got shape "
         r"\(3, 3\)", "pose of the wrong shape"),
    case("controllers.ADRCConfig", lambda: ADRCConfig(inertia=(1, 0, 1)),
         InvalidParameterError, r"inertia must be > 0 \[kg m\^2\], got \(1.0, 0.0, 1.0\)",
         "zero inertia"),
    case("controllers.ADRC", lambda: ADRC(num_robots=0),
         InvalidParameterError, r"num_robots must be None \(one robot\) or a positive int, got 0",
         "num_robots=0"),
    case("controllers.ADRC.__call__", lambda: _measure(ADRC(), theta_dot=np.zeros(4)),
         InvalidInputError, r"theta_dot must have shape \(3,\) \[rad/s\], got shape \(4,\)",
         "theta_dot of the wrong shape"),
    # ---------------------------------------------------------------- gym.make
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", controller="lqr"),
         InvalidInputError, r"controller must be one of \[None, 'pid', 'afc', 'afcail', 'ctc', 'adrc'\], "
         r"got 'lqr'",
         "unknown controller"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", disturbance="papr"),
         InvalidInputError, r"disturbance: unknown disturbance name 'papr'; expected one of",
         "unknown disturbance"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", trajectory=TR.Circle(radius=2.0)),
         UnreachablePoseError, r"trajectory Circle\(.*radius=2.0.*\) leaves the workspace",
         "unreachable trajectory"),
    case("envs.RRR3TrackEnv",
         lambda: gym.make("RRR3Track-v0", params=RRR3Params(l1=0.1, l2=0.2)),
         UnreachablePoseError, r"trajectory Pulsating\(.*\) leaves the workspace of the robot",
         "robot too small for the path"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", controller="pid", action_scale=5.0),
         InvalidInputError, r"action_scale is only used with controller in \[None\], got "
         r"controller='pid'", "action_scale with a base controller"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", residual_scale=5.0),
         InvalidInputError, r"residual_scale is only used with controller in \['pid', 'afc', "
         r"'afcail', 'ctc', 'adrc'\], got controller=None", "residual_scale without a base controller"),
    case("envs.RRR3TrackEnv",
         lambda: gym.make("RRR3Track-v0", controller="pid", residual_scale=np.inf),
         InvalidInputError, r"residual_scale must be finite and in > 0 \[Nm\], got inf",
         "inf residual_scale"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", dt=np.nan),
         InvalidInputError, r"dt must be a step in seconds in \(0, 0.01\], got nan", "nan dt"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", reward={"pos_weight": 1.0}),
         InvalidInputError, r"TrackingReward: unknown field\(s\) \['pos_weight'\]", "unknown reward field"),
    case("envs.RRR3TrackEnv",
         lambda: gym.make("RRR3Track-v0", reward={"position_weight": np.nan}),
         InvalidInputError, r"reward.position_weight must be finite and >= 0, got nan",
         "nan reward weight"),
    case("envs.RRR3TrackEnv",
         lambda: gym.make("RRR3Track-v0", controller="afc", initial_inertia=NAN3),
         InvalidInputError, r"initial_inertia must be 3 positive finite values \[kg m\^2\], got "
         r"\[0.0, nan, 0.0\]", "nan initial_inertia"),
    case("envs.RRR3TrackEnv", lambda: gym.make("RRR3Track-v0", controller="afc",
                                                afc_config=AFCAILConfig()),
         TypeError, r"afc_config must be a AFCConfig or None, got AFCAILConfig",
         "afc_config of the wrong type"),
    # ---------------------------------------------------------------- env.step / reset
    case("envs.RRR3TrackEnv.step", lambda: gym.make("RRR3Track-v0").step(Z),
         ResetNeededError, r"step\(\) before reset\(\); call reset\(\) first", "before reset"),
    case("envs.RRR3TrackEnv.step", lambda: _env().step(["a", "b", "c"]),
         InvalidInputError, r"action must be a float array \(Box\(-1, 1, \(3,\)\)\), got "
         r"\['a', 'b', 'c'\]", "action of strings"),
    case("envs.RRR3TrackEnv.step", lambda: _env(controller="afc").step(INF3),
         InvalidInputError, r"action must be finite .*got \[\[inf, 0.0, 0.0\]\]",
         "inf residual action"),
    case("envs.RRR3TrackEnv.step", lambda: _env().step(np.zeros((1, 3))),
         InvalidInputError, r"action must have shape \(3,\) \(Box\(-1, 1, \(3,\)\)\), got shape "
         r"\(1, 3\)", "action of shape (1, 3)"),
    case("envs.RRR3TrackEnv.render",
         lambda: gym.make("RRR3Track-v0", render_mode="rgb_array").render(),
         ResetNeededError, r"render\(\) before reset\(\)", "before reset"),
    case("envs.RRR3TrackEnv.reset", lambda: gym.make("RRR3Track-v0").reset(seed="a"),
         InvalidInputError, r"seed must be None or an int >= 0, got 'a'", "seed 'a'"),
    case("envs.RRR3TrackEnv.reset", lambda: gym.make("RRR3Track-v0").reset(seed=-1),
         InvalidInputError, r"seed must be None or an int >= 0, got -1", "negative seed"),
    case("envs.RRR3TrackEnv.reset", lambda: gym.make("RRR3Track-v0").reset(options=[1]),
         InvalidInputError, r"options must be a dict or None, got list", "options list"),
    # ---------------------------------------------------------------- gym.make_vec
    case("envs.RRR3TrackVectorEnv",
         lambda: gym.make_vec("RRR3Track-v0", num_envs=0, vectorization_mode="vector_entry_point"),
         InvalidInputError, r"num_envs must be a positive int, got 0", "num_envs=0"),
    case("envs.RRR3TrackVectorEnv", lambda: _vec(controller="lqr"),
         InvalidInputError, r"controller must be one of \[None, 'pid', 'afc', 'afcail', 'ctc', 'adrc'\], "
         r"got 'lqr'",
         "unknown controller"),
    case("envs.RRR3TrackVectorEnv", lambda: _vec(parallel="yes"),
         InvalidInputError, r"parallel must be None, True or False, got 'yes'", "parallel='yes'"),
    case("envs.RRR3TrackVectorEnv", lambda: _vec(trajectory="spiral"),
         InvalidInputError, r"trajectory: unknown trajectory name 'spiral'; expected one of",
         "unknown trajectory"),
    case("envs.RRR3TrackVectorEnv.step",
         lambda: gym.make_vec("RRR3Track-v0", num_envs=2,
                              vectorization_mode="vector_entry_point").step(np.zeros((2, 3))),
         ResetNeededError, r"step\(\) before reset\(\) of robots \[0, 1\]", "before reset"),
    case("envs.RRR3TrackVectorEnv.step", lambda: _vec().step(np.full((2, 3), np.inf)),
         InvalidInputError, r"action must be finite .*got \[\[inf, inf, inf\]", "inf actions"),
    case("envs.RRR3TrackVectorEnv.step", lambda: _vec().step(np.array([["a"] * 3] * 2)),
         InvalidInputError, r"actions must be a float array \(Box\(-1, 1, \(3,\)\) per robot\)",
         "actions of strings"),
    case("envs.RRR3TrackVectorEnv.reset", lambda: _vec().reset(seed=1.5),
         InvalidInputError, r"seed must be None, an int >= 0, or a list of 2 seeds, got 1.5",
         "seed 1.5"),
    case("envs.RRR3TrackVectorEnv.reset", lambda: _vec().reset(seed=[1, "a"]),
         InvalidInputError, r"seed\[1\] must be None or an int >= 0, got 'a'", "seed list of str"),
    case("envs.RRR3TrackVectorEnv.reset", lambda: _vec().reset(seed=-5),
         InvalidInputError, r"seed must be None or an int >= 0, got -5", "negative seed"),
    case("envs.RRR3TrackVectorEnv.reset", lambda: _vec().reset(options={"foo": 1}),
         InvalidInputError, r"unknown reset option\(s\) \['foo'\]; accepted: \['reset_learning'\]",
         "unknown option"),
    # ---------------------------------------------------------------- scripted policies
    case("agents.ScriptedPolicy", lambda: ScriptedPolicy("pid", 3),
         InvalidInputError, r"env must be an RRR3Track-v0 environment, got int", "env 3"),
    case("agents.ScriptedPolicy", lambda: _policy("pid", afc_config=AFCConfig()),
         InvalidInputError, r"afc_config is only used by \['afc'\], got controller='pid'",
         "afc_config with pid"),
    case("agents.ScriptedPolicy", lambda: _policy("afc", afcail_config=AFCAILConfig()),
         InvalidInputError, r"afcail_config is only used by \['afcail'\], got controller='afc'",
         "afcail_config with afc"),
    case("agents.ScriptedPolicy", lambda: _policy("pid", pid_gains={"kp": 1.0}),
         TypeError, r"pid_gains must be a PIDGains or None, got dict", "pid_gains dict"),
    case("agents.ScriptedPolicy", lambda: _policy("afc", initial_inertia=NAN3),
         InvalidInputError, r"initial_inertia must be 3 positive finite values \[kg m\^2\], got "
         r"\[0.0, nan, 0.0\]", "nan initial_inertia"),
    case("agents.ScriptedPolicy", lambda: _policy("pid", initial_inertia=[1.0, 1.0, 1.0]),
         InvalidInputError, r"initial_inertia is only used by \['afc', 'afcail'\], got "
         r"controller='pid'", "initial_inertia with pid"),
    case("agents.ScriptedPolicy.predict", lambda: _policy().predict(np.full(23, np.nan)),
         InvalidInputError, r"observation must be finite, got \[\[nan", "nan observation"),
    case("agents.ScriptedPolicy.predict",
         lambda: _policy().predict(np.zeros((2, 23)), episode_start=[True, False, True]),
         InvalidInputError, r"episode_start must be a bool or shape \(2,\) \(one per env\), got "
         r"shape \(3,\)", "episode_start of 3 for 2 envs"),
]
# fmt: on


@pytest.mark.parametrize(("entry", "call", "error", "match"), CASES)
def test_bad_input_raises_a_named_value_or_type_error(entry, call, error, match):
    assert issubclass(error, (ValueError, TypeError))
    with pytest.raises(error, match=match) as info:
        call()
    assert isinstance(info.value, (ValueError, TypeError))


# Public names without a case, and why.
EXEMPT = {
    "closed_loop.wrap_angle": "an elementwise numpy helper: NaN in, NaN out, like np.mod",
    "controllers.Controller": "an abstract base (the contract); its subclasses are audited",
    "controllers.CompiledController": "the base of the compiled laws, audited through them",
    "agents.controllers": "takes no argument (the registered law names)",
}
MODULES = {
    "kinematics": KIN,
    "dynamics": DYN,
    "plant": PL,
    "simulator": SIM,
    "closed_loop": CL,
    "disturbances": D,
    "trajectories": TR,
    "params": rrr3_gym.params,
    "controllers": controllers,
    "agents": agents.scripted,
}


def test_every_public_entry_point_is_audited():
    audited = {".".join(p.values[0].split(".")[:2]) for p in CASES}
    public = {
        f"{prefix}.{name}"
        for prefix, module in MODULES.items()
        for name in module.__all__
        if inspect.isfunction(getattr(module, name)) or inspect.isclass(getattr(module, name))
    }
    public |= {"envs.RRR3TrackEnv", "envs.RRR3TrackVectorEnv"}
    missing = public - audited - set(EXEMPT)
    assert not missing, f"public entry points without a bad-input case: {sorted(missing)}"


def test_reset_needed_error_is_also_gymnasiums():
    # code written against gymnasium's exception still catches it
    assert issubclass(ResetNeededError, ResetNeeded) and issubclass(ResetNeededError, ValueError)
    env = gym.make("RRR3Track-v0")
    with pytest.raises(ResetNeeded, match="before reset"):
        env.step(Z)
    env.reset(seed=0)
    env.step(Z)  # and after a reset it steps


def test_direct_construction_enforces_reset_too():
    with pytest.raises(ResetNeededError, match="before reset"):
        RRR3TrackEnv().step(Z)
    vec = RRR3TrackVectorEnv(3)
    vec.reset(seed=0, options={"reset_mask": np.array([True, False, True])})
    with pytest.raises(ResetNeededError, match=r"before reset\(\) of robots \[1\]"):
        vec.step(np.zeros((3, 3)))


def _driven_to_failure(on_failure):
    """A robot pushed by 200 Nm on joint 3 into a singularity (~0.13 s)."""
    sim = SIM.Simulator(P, num_robots=2 if on_failure == "flag" else None, on_failure=on_failure)
    sim.reset(pose=POSE)
    push = np.array([[0.0, 0.0, 200.0], [0.0, 0.0, 0.0]]) if on_failure == "flag" else [0, 0, 200]
    for _ in range(1000):
        try:
            sim.step(push)
        except rrr3_gym.PhysicsError:
            return sim
        if sim.failed.any():
            return sim
    raise AssertionError("the push did not drive the robot into a failure")


def test_step_after_a_physics_failure_raises_until_reset():
    sim = _driven_to_failure("raise")
    t = sim.t
    with pytest.raises(InvalidInputError, match=r"step after a physics failure \(singular at t="):
        sim.step(Z)
    assert sim.t == t
    sim.reset(pose=POSE)
    sim.step(Z)


def test_flagged_robot_is_frozen_with_zero_acceleration():
    sim = _driven_to_failure("flag")
    assert sim.failed.tolist() == [True, False]
    acc = sim.acceleration(np.zeros((2, 3)))
    np.testing.assert_array_equal(acc[0], 0.0)
    assert np.all(np.isfinite(acc))
    sim.step(np.zeros((2, 3)))  # flag mode keeps stepping the others
