"""Property-based checks (hypothesis) over the reachable workspace, bounded for CI speed."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rrr3_gym import RRR3Params
from rrr3_gym.dynamics import joint_space_dynamics
from rrr3_gym.kinematics import (
    forward_kinematics,
    inverse_kinematics,
    leg_points,
    platform_jacobian,
    singularity_measures,
)

P = RRR3Params()
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)

# The workspace around the paper's path where every pose is reachable and both
# singularity measures stay >= 0.3 (see tests/conftest.py).
poses = st.tuples(
    st.floats(0.48, 0.72), st.floats(0.18, 0.42), st.floats(-np.pi / 2 - 0.2, -np.pi / 2 + 0.2)
).map(np.array)
rates = st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array)


@SETTINGS
@given(poses)
def test_ik_closes_every_loop_and_fk_inverts_it(pose):
    theta = inverse_kinematics(P, pose)
    elbow, joint = leg_points(P, theta, pose)
    np.testing.assert_allclose(np.linalg.norm(joint - elbow, axis=-1), P.l2, atol=1e-13)
    np.testing.assert_allclose(forward_kinematics(P, theta, pose + 0.005), pose, atol=1e-12)


@SETTINGS
@given(poses, rates)
def test_jacobian_maps_joint_rates_to_the_pose_rate(pose, theta_dot):
    theta = inverse_kinematics(P, pose)
    J = platform_jacobian(P, theta, pose)
    h = 1e-6
    plus = forward_kinematics(P, theta + h * theta_dot, pose)
    minus = forward_kinematics(P, theta - h * theta_dot, pose)
    np.testing.assert_allclose(J @ theta_dot, (plus - minus) / (2 * h), atol=1e-6)
    # And IK's differential inverts it: the closure rates vanish for J theta_dot.
    twist = J @ theta_dot
    back = (inverse_kinematics(P, pose + h * twist) - inverse_kinematics(P, pose - h * twist)) / (
        2 * h
    )
    np.testing.assert_allclose(back, theta_dot, atol=1e-6)


@SETTINGS
@given(poses, rates)
def test_mass_matrix_is_symmetric_positive_definite(pose, theta_dot):
    theta = inverse_kinematics(P, pose)
    M, C, _ = joint_space_dynamics(P, theta, theta_dot, pose)
    np.testing.assert_allclose(M, M.T, atol=1e-14)
    assert np.linalg.eigvalsh(M).min() > 0.0
    # Kinetic energy is at least that of the three proximal links alone.
    prox = (P.inertias[:3] + P.masses[:3] * (P.l1 / 2) ** 2) @ theta_dot**2 / 2
    assert 0.5 * theta_dot @ M @ theta_dot >= prox - 1e-12
    par, ser = singularity_measures(P, theta, pose)
    assert par >= 0.3 and ser >= 0.3


# --------------------------------------------------------------------------- controllers
CONTROL_SETTINGS = settings(max_examples=25, deadline=None, derandomize=True)
joint_values = st.floats(-2.0, 2.0)


@CONTROL_SETTINGS
@given(
    st.sampled_from(["pid", "afc", "afcail"]),
    st.integers(2, 4),
    st.integers(0, 2**32 - 1),
)
def test_a_batched_controller_is_its_robots_run_one_by_one(kind, n, seed):
    """Row i of a controller over N robots equals an unbatched controller fed row i, call
    after call (15 calls of 10 ms: AFCAIL closes a learning interval and updates IN)."""
    from controllers import AFC, AFCAIL, PID

    make = {"pid": PID, "afc": AFC, "afcail": AFCAIL}[kind]
    rng = np.random.default_rng(seed)
    batch, singles = make(num_robots=n), [make() for _ in range(n)]
    for k in range(15):
        args = rng.uniform(-2.0, 2.0, (7, n, 3))
        pe = rng.uniform(0.0, 0.01, n)
        out = batch(k * 0.01, *args, position_error=pe)
        for i, single in enumerate(singles):
            row = single(k * 0.01, *args[:, i], position_error=pe[i])
            np.testing.assert_array_equal(out[i], row)


# --------------------------------------------------------------------------- environment
ENV_SETTINGS = settings(max_examples=15, deadline=None, derandomize=True)
action_seqs = st.lists(
    st.tuples(*[st.floats(-3.0, 3.0, allow_nan=False)] * 3), min_size=1, max_size=25
).map(np.array)


@ENV_SETTINGS
@given(st.sampled_from([None, "pid", "afcail"]), action_seqs)
def test_any_action_sequence_is_finite_and_equals_its_clipped_self(controller, actions):
    """Whatever the (finite) actions, observations and rewards stay finite, an episode ends
    only with a documented reason, and an action outside [-1, 1] acts as its clipped value."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401

    envs = [gym.make("RRR3Track-v0", controller=controller) for _ in range(2)]
    for env in envs:
        env.reset(seed=3)
    for a in actions:
        raw = envs[0].step(a)
        clipped = envs[1].step(np.clip(a, -1.0, 1.0))
        np.testing.assert_array_equal(raw[0], clipped[0])
        assert raw[1] == clipped[1] and np.isfinite(raw[1]) and np.all(np.isfinite(raw[0]))
        if raw[2]:
            assert raw[4]["termination_reason"] in ("singular", "unreachable", "assembly",
                                                    "divergence")  # fmt: skip
            break


@ENV_SETTINGS
@given(st.integers(0, 2**31 - 1), st.integers(2, 3), st.integers(0, 2**32 - 1))
def test_vector_env_robot_i_is_the_single_env_seeded_seed_plus_i(seed, n, action_seed):
    """Bitwise, for random seeds and full-scale random residuals on AFCAIL with a random
    disturbance and initial IN (the batch's robot i = the single env seeded seed + i)."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401

    kw = dict(controller="afcail", disturbance="random", initial_inertia="random")
    vec = gym.make_vec("RRR3Track-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make("RRR3Track-v0", **kw) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=seed + i)[0])
    actions = np.random.default_rng(action_seed).uniform(-1.0, 1.0, (10, n, 3))
    for a in actions:
        obs, reward, *_ = vec.step(a)
        for i, env in enumerate(singles):
            s_obs, s_reward, *_ = env.step(a[i])
            np.testing.assert_array_equal(obs[i], s_obs)
            assert reward[i] == s_reward
