"""Plant physics of rrr3_gym.realism: friction and payload in the RK4 kernels, per-robot
parameters in the SIMD lanes.

Independent checks: the work-energy balance with the passive joints' rates from the
maximal-coordinate reference (tests/reference_dynamics.py), the payload against MuJoCo with
the same extra body (rrr3_gym.validation.mujoco_model)."""

from __future__ import annotations

import numpy as np
import pytest
import reference_dynamics as ref

from rrr3_gym import RRR3Params
from rrr3_gym import _kernels as K
from rrr3_gym.dynamics import forward_dynamics, kinetic_energy
from rrr3_gym.errors import InvalidInputError, InvalidParameterError
from rrr3_gym.realism import Friction, Payload, plant_extras
from rrr3_gym.simulator import Simulator

START = np.array([0.5, 0.3, -np.pi / 2])
RATES = np.array([0.6, -0.4, 0.3])  # rad/s: the free run of the MuJoCo comparison


def _probe(t):
    return 2.0 * np.sin(3.0 * t + 2.0 * np.pi * np.arange(3) / 3.0) + np.array([0.3, -0.3, 0.1])


def _run(sim, n, torque=_probe, pose=START, theta_dot=None):
    sim.reset(pose=pose, theta_dot=theta_dot)
    out = [np.concatenate([sim.theta, sim.theta_dot, sim.pose], axis=-1)]
    for k in range(n):
        sim.step(torque(k * sim.dt))
        out.append(np.concatenate([sim.theta, sim.theta_dot, sim.pose], axis=-1))
    return np.array(out)


def test_zero_extras_change_nothing_bitwise():
    """The extras path with zero friction and no payload gives the plain kernels' bits, and
    the default Simulator runs the plain kernels."""
    sim = Simulator(friction=Friction(), payload={"mass": 0.0})
    assert sim.plant.X.shape[0] == 0 and sim.plant.flags == 0
    rng = np.random.default_rng(0)
    n = 11
    poses = START + rng.uniform(-0.02, 0.02, (n, 3))
    th0 = _ik(poses)
    thd0 = rng.normal(0.0, 0.5, (n, 3))
    tau = rng.normal(0.0, 2.0, (n, 3))
    pk = RRR3Params().packed()
    X = np.repeat(plant_extras(Friction(velocity_scale=0.3))[None], n, axis=0)
    results = []
    for extras in (None, X):
        th, thd, pose = th0.copy(), thd0.copy(), poses.copy()
        status, t = np.zeros(n, dtype=np.int64), np.zeros(n)
        if extras is None:
            K.rk4_batch(pk, th, thd, pose, tau, 1e-3, 50, status, t)
        else:
            K.rk4_plant_batch(pk, extras, th, thd, pose, tau, 1e-3, 50, status, t)
        assert not status.any()
        results.append(np.concatenate([th, thd, pose]))
    assert np.array_equal(results[0], results[1])


def _ik(pose, p=None):
    from rrr3_gym.kinematics import inverse_kinematics

    return inverse_kinematics(RRR3Params() if p is None else p, pose)


def _randomized(n, seed=1):
    rng = np.random.default_rng(seed)
    p = RRR3Params()
    return [
        p.replace(
            masses=p.masses * rng.uniform(0.8, 1.2, 7),
            inertias=p.inertias * rng.uniform(0.8, 1.2, 7),
            l1=0.4 * rng.uniform(0.99, 1.01),
            l2=0.6 * rng.uniform(0.99, 1.01),
            l3=0.4 * rng.uniform(0.99, 1.01),
        )  # fmt: skip
        for _ in range(n)
    ]


@pytest.mark.parametrize("extras", [False, True])
def test_per_robot_params_in_lanes_equal_single_robots_bitwise(extras):
    """Robots with different parameters (and friction, payload) share a SIMD block; each
    equals the same robot simulated alone, and identical per-robot params equal shared."""
    n = 11
    plist = _randomized(n)
    kw = {}
    if extras:
        kw = dict(
            friction=[
                Friction(viscous=0.1 * k, coulomb=0.2, velocity_scale=0.1, passive_viscous=0.01)
                for k in range(n)
            ],  # fmt: skip
            payload=[
                Payload(mass=0.5 * k, inertia=0.01, offset=(0.02, -0.01 * k)) for k in range(n)
            ],  # fmt: skip
        )
    batch = _run(Simulator(plist, num_robots=n, **kw), 60)
    for i in (0, 4, 10):
        one = {k: v[i] for k, v in kw.items()}
        alone = _run(Simulator(plist[i], **one), 60)
        assert np.array_equal(batch[:, i], alone)
    # per-lane rows holding the same params as a shared vector: the same bits
    shared = _run(Simulator(RRR3Params(), num_robots=3), 40)
    rows = _run(Simulator([RRR3Params()] * 3, num_robots=3), 40)
    assert np.array_equal(shared, rows)
    assert not np.array_equal(batch[:, 0], batch[:, 1])


def _passive_rates(p, th, thd, pose):
    """(elbow, platform-joint) relative rates (3,), (3,) [rad/s] from the maximal-coordinate
    reference: absolute angular rates of the distal links and of the platform."""
    _, qdot = ref.maximal_state(p, th, thd, pose)
    distal = qdot[[11, 14, 17]]
    return distal - thd, qdot[20] - distal


def test_friction_work_energy_balance_over_2s():
    """Zero input: the kinetic energy lost equals the work of friction at the motors and
    the passive joints, -int sum tau_f w dt, to 1e-9 relative (Simpson on the 1 ms samples)."""
    p = RRR3Params()
    fr = Friction(viscous=(0.1, 0.15, 0.05), coulomb=(0.3, 0.2, 0.25), velocity_scale=0.5,
                  passive_viscous=0.02, passive_coulomb=0.05)  # fmt: skip
    sim = Simulator(p, friction=fr)
    traj = _run(sim, 2000, torque=lambda t: np.zeros(3), theta_dot=RATES)
    th, thd, pose = traj[:, 0:3], traj[:, 3:6], traj[:, 6:9]

    def law(c, v, w):
        x = w / fr.velocity_scale
        return -c * w - v * x / np.sqrt(1.0 + x * x)

    power = np.empty(len(traj))
    for k in range(len(traj)):
        we, wp = _passive_rates(p, th[k], thd[k], pose[k])
        power[k] = (
            np.sum(law(np.array(fr.viscous), np.array(fr.coulomb), thd[k]) * thd[k])
            + np.sum(law(fr.passive_viscous, fr.passive_coulomb, we) * we)
            + np.sum(law(fr.passive_viscous, fr.passive_coulomb, wp) * wp)
        )
    work = 1e-3 / 3.0 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
    energy = kinetic_energy(p, th, thd, pose)
    delta = energy[-1] - energy[0]
    assert delta < -0.5 * energy[0]  # friction took most of it
    assert abs(delta - work) <= 1e-9 * abs(delta)
    # the passive joints' share is real: without it the balance misses by far
    motor_only = Simulator(p, friction=fr.replace(passive_viscous=0.0, passive_coulomb=0.0))
    other = _run(motor_only, 2000, torque=lambda t: np.zeros(3), theta_dot=RATES)
    assert (
        abs(kinetic_energy(p, other[-1, 0:3], other[-1, 3:6], other[-1, 6:9]) - energy[-1]) > 1e-4
    )


def test_friction_from_rest_stays_at_rest_and_opposes_motion():
    sim = Simulator(friction=Friction(coulomb=1.0, viscous=0.5, passive_coulomb=0.1))
    traj = _run(sim, 50, torque=lambda t: np.zeros(3))
    # zero rates: zero friction, so the same bits as the frictionless robot (no creep)
    assert np.array_equal(traj, _run(Simulator(), 50, torque=lambda t: np.zeros(3)))
    assert np.abs(traj[:, 3:6]).max() < 1e-12
    th, pose = _ik(START), START
    a_free = forward_dynamics(RRR3Params(), th, RATES, np.zeros(3), pose)
    a_fric = forward_dynamics(RRR3Params(), th, RATES, np.zeros(3), pose,
                              friction={"viscous": 0.5})  # fmt: skip
    # viscous only at the motors: exactly the torque -0.5 theta_dot through M^-1
    from rrr3_gym.dynamics import joint_space_dynamics

    M, _, _ = joint_space_dynamics(RRR3Params(), th, RATES, pose)
    np.testing.assert_allclose(a_fric - a_free, np.linalg.solve(M, -0.5 * RATES), atol=1e-12)


mujoco = pytest.importorskip("mujoco")
from rrr3_gym.validation import agreement as ag  # noqa: E402

PAYLOADS = [
    Payload(mass=2.0, inertia=0.02),
    Payload(mass=3.0, inertia=0.05, offset=(0.08, -0.05)),
]


@pytest.mark.slow
@pytest.mark.parametrize("payload", PAYLOADS, ids=["centred", "offset"])
def test_payload_accelerations_against_mujoco_rigid_limit(payload):
    p = RRR3Params()
    states = ag.paper_region_states(p, 12, seed=3)
    ours = forward_dynamics(p, states["theta"], states["theta_dot"], states["tau"],
                            states["pose"], payload=payload)  # fmt: skip
    theirs = ag.mujoco_accelerations(p, states, closure="rigid", payload=payload)
    assert ag.relative_errors(ours, theirs).max() < 1e-12
    bare = forward_dynamics(p, states["theta"], states["theta_dot"], states["tau"], states["pose"])
    assert ag.relative_errors(bare, theirs).min() > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("payload", PAYLOADS, ids=["centred", "offset"])
def test_payload_driven_run_against_mujoco(payload):
    """1 s under the probe torque with the extra body: <= 1e-8 m; the offset load is not a
    parallel-axis inertia about P (that model misses by far more)."""
    p = RRR3Params()
    ours = ag.our_trajectory(p, ag.probe_torque, payload=payload)
    run = ag.mujoco_trajectory(p, ag.probe_torque, payload=payload)
    position, orientation = ag.max_pose_difference(run["pose"], ours)
    assert position <= 1e-8 and orientation <= 1e-8
    bare = ag.our_trajectory(p, ag.probe_torque)
    assert ag.max_pose_difference(run["pose"], bare)[0] > 1e-3
    if any(payload.offset):
        # the shortcut: the load's mass at P plus m |offset|^2 about P
        d2 = float(np.sum(np.square(payload.offset)))
        shortcut = Payload(mass=payload.mass, inertia=payload.inertia + payload.mass * d2)
        wrong = ag.our_trajectory(p, ag.probe_torque, payload=shortcut)
        assert ag.max_pose_difference(run["pose"], wrong)[0] > 1e-5


def test_pick_up_changes_nothing_before_it():
    at = 0.3
    load = Payload(mass=3.0, inertia=0.05, offset=(0.05, 0.0), at=at)
    bare = _run(Simulator(), 600)
    picked = _run(Simulator(payload=load), 600)
    k = round(at / 1e-3)
    assert np.array_equal(picked[: k + 1], bare[: k + 1])
    assert np.abs(picked[k + 2] - bare[k + 2]).max() > 0.0
    assert np.abs(picked[-1, 6:8] - bare[-1, 6:8]).max() > 1e-4
    # after the pick-up the plant is the loaded one
    sim = Simulator(payload=load)
    sim.reset(pose=START)
    for j in range(k + 5):
        sim.step(_probe(j * 1e-3))
    tau = np.array([1.0, -2.0, 0.5])
    expect = forward_dynamics(RRR3Params(), sim.theta, sim.theta_dot, tau, sim.pose,
                              payload=load)  # fmt: skip
    assert np.array_equal(sim.acceleration(tau), expect)


def test_simulator_rejects_bad_realism_arguments():
    with pytest.raises(InvalidInputError, match="friction must be None, a Friction"):
        Simulator(friction=0.3)
    with pytest.raises(InvalidInputError, match="payload must be None, a Payload.*num_robots=2"):
        Simulator(num_robots=2, payload=[Payload()] * 3)
    with pytest.raises(InvalidInputError, match="Friction: unknown field"):
        Simulator(friction={"viscosity": 1.0})


def _zero(t):
    return np.zeros(3)


def _mass_matrix(p, th, pose, payload=None):
    """M (3, 3) [kg m^2] from forward dynamics at rest without gravity (h = 0 there):
    column j of M^-1 is the acceleration under a unit torque on joint j."""
    inv = np.stack(
        [forward_dynamics(p, th, np.zeros(3), np.eye(3)[j], pose, payload=payload)
         for j in range(3)], axis=1,
    )  # fmt: skip
    return np.linalg.inv(inv)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.06, -0.04)])
def test_pick_up_conserves_generalized_momentum(offset):
    """The default pick-up: M+ theta_dot+ = M- theta_dot- at the pick-up step (to 1e-12),
    checked by stepping the loaded robot from the state the momentum balance predicts."""
    p, at = RRR3Params(), 0.2
    load = Payload(mass=3.0, inertia=0.05, offset=offset, at=at)
    assert load.pickup == "momentum"
    k = round(at / 1e-3)
    before = _run(Simulator(), k, torque=_zero, theta_dot=RATES)[-1]  # the state at t = at
    th, thd, pose = before[0:3], before[3:6], before[6:9]
    m_minus = _mass_matrix(p, th, pose)
    m_plus = _mass_matrix(p, th, pose, payload=load.replace(at=0.0))
    thd_plus = np.linalg.solve(m_plus, m_minus @ thd)
    picked = _run(Simulator(payload=load), k + 1, torque=_zero, theta_dot=RATES)
    assert np.array_equal(picked[k], before)  # nothing changes before the step of the pick-up
    expect = _run(
        Simulator(payload=load.replace(at=0.0)), 1, torque=_zero, pose=pose, theta_dot=thd_plus
    )[-1]
    np.testing.assert_allclose(picked[k + 1], expect, rtol=0.0, atol=1e-12)
    # an inelastic catch: the kinetic energy drops; keeping the rates raises it instead
    e_minus = 0.5 * thd @ m_minus @ thd
    assert 0.5 * thd_plus @ m_plus @ thd_plus < e_minus
    assert 0.5 * thd @ m_plus @ thd > e_minus
    kept = _run(Simulator(payload=load.replace(pickup="velocity")), k + 1, _zero, theta_dot=RATES)
    same = _run(Simulator(payload=load.replace(at=0.0)), 1, _zero, pose=pose, theta_dot=thd)[-1]
    np.testing.assert_allclose(kept[k + 1], same, rtol=0.0, atol=1e-12)
    assert np.abs(kept[k + 1] - picked[k + 1]).max() > 1e-3


def test_pick_up_mode_is_validated():
    with pytest.raises(InvalidParameterError, match=r"Payload.pickup must be one of"):
        Payload(mass=1.0, pickup="keep")


def test_friction_stiffness_is_bounded_at_the_rk4_limit():
    """At the bound (motor k dt = 0.25 kg m^2, passive 0.125) the friction is accepted and
    the free run loses energy at every step; a hair beyond it is a named error."""
    from rrr3_gym.errors import StiffFrictionError
    from rrr3_gym.realism import MAX_FRICTION_STIFFNESS_DT, Randomization, Realism

    vs, dt = 0.02, 1e-3
    motor = MAX_FRICTION_STIFFNESS_DT["motor"] / dt
    passive = MAX_FRICTION_STIFFNESS_DT["passive"] / dt
    at_bound = Friction(viscous=0.5 * motor, coulomb=0.5 * motor * vs, velocity_scale=vs,
                        passive_coulomb=passive * vs)  # fmt: skip
    sim = Simulator(friction=at_bound)
    sim.reset(pose=START, theta_dot=RATES)
    p, energy = RRR3Params(), []
    for _ in range(300):
        sim.step(np.zeros(3))
        energy.append(kinetic_energy(p, sim.theta, sim.theta_dot, sim.pose))
    assert np.all(np.diff(energy) <= 0.0)
    for beyond, where in (
        (at_bound.replace(coulomb=0.5 * motor * vs * 1.001), "motor"),
        (at_bound.replace(passive_coulomb=passive * vs * 1.001), "passive"),
    ):
        with pytest.raises(StiffFrictionError, match=f"the {where} friction's stiffness"):
            Simulator(friction=beyond)
    # a smaller step allows more; randomization's largest factor counts
    Simulator(friction=at_bound.replace(coulomb=2 * motor * vs), dt=dt / 4)
    with pytest.raises(StiffFrictionError, match=r"x 1.5 \(randomization\)"):
        Realism(friction=at_bound, randomize=Randomization(friction_scale=(0.5, 1.5))).check_dt(dt)
    with pytest.raises(StiffFrictionError, match="motor"):
        import gymnasium as gym

        gym.make("RRR3Track-v0", friction={"coulomb": 10.0, "velocity_scale": 0.01})
    # the advice names the stiff term: viscous friction alone is not Coulomb's fault
    with pytest.raises(StiffFrictionError, match=r"dt\): lower viscous$"):
        Simulator(friction=Friction(viscous=1.01 * motor))
    with pytest.raises(StiffFrictionError, match=r"dt\): raise velocity_scale or lower coulomb$"):
        Simulator(friction=Friction(passive_coulomb=1.01 * passive * vs, velocity_scale=vs))
