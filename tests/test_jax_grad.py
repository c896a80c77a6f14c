"""Gradients of JAX env episodes (rrr3_gym.jax.grad) against central finite differences.

The return of a short episode of the ideal AFCAIL residual task (:data:`STEPS` agent steps
= 10 x that many 1 ms physics steps, AFCAIL learning all along) is differentiated by
``jax.grad`` with respect to a linear residual policy's parameters and to the robot's
masses and inertias; each gradient is checked against central differences of the same
jitted return, to :data:`RTOL` relative. The FD step is small against the distance to the
next discrete event (no AFCAIL stop, no failure in the episode: asserted).
"""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import functools  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax = pytest.importorskip("jax")
pytest.importorskip("brax")
import jax.numpy as jnp  # noqa: E402

import rrr3_gym.jax as rj  # noqa: E402
from controllers import afcail  # noqa: E402
from rrr3_gym import RRR3Params  # noqa: E402
from rrr3_gym.errors import InvalidInputError  # noqa: E402
from rrr3_gym.jax import grad as G  # noqa: E402

pytestmark = pytest.mark.jax

STEPS = 50
"""Agent steps of the differentiated episode (0.5 s, 500 physics steps)."""
RTOL = 1e-5
FD_ROBOT = 1e-3
"""Central-difference step of a mass or inertia, relative to its value. Smaller steps meet
the return's numerical noise (FK's Newton stops at a tolerance; about 1e-13 of the
return): at 1e-5 the differences scatter by ~1e-5 relative, at 1e-3 they agree with the
gradient to ~1e-7 (truncation ~h^2)."""
FD_POLICY = 1e-5
"""Central-difference step of a policy parameter (absolute; the parameters are ~0.05)."""
ENV_ID = "RRR3TrackAFCAIL-v0"


@functools.cache
def make_env():
    return rj.make(ENV_ID)


@functools.cache
def setup(kind: str = "linear"):
    """(env, policy, its parameters, the env's robot, jitted return, jitted gradient) with a
    ``kind`` ("linear" or "mlp") residual policy."""
    env = make_env()
    if kind == "linear":
        policy = G.linear_policy(env.observation_size, scale=0.05)
    else:
        policy = G.mlp_policy(env.observation_size, hidden=8, scale=0.3)
    theta = policy.init(jax.random.PRNGKey(1))
    robot = G.robot_params(env)

    def ret(theta, robot):
        return G.episode_return(env, policy.apply, theta, robot, steps=STEPS)

    value = jax.jit(ret)
    gradient = jax.jit(jax.grad(ret, argnums=(0, 1), has_aux=True))
    return env, policy, theta, robot, value, gradient


def test_packed_slices_are_the_params_layout():
    p = RRR3Params().replace(masses=np.arange(1.0, 8.0), inertias=np.arange(0.1, 0.8, 0.1))
    np.testing.assert_array_equal(p.packed()[G.MASSES], p.masses)
    np.testing.assert_array_equal(p.packed()[G.INERTIAS], p.inertias)


@pytest.mark.slow
def test_robot_params_are_the_env_params_and_enter_traced():
    """The env's robot is its ``params=``; a heavier platform passed as a traced
    RobotParams changes the episode exactly as ``params=`` at make does."""
    heavy = RRR3Params().replace(masses=RRR3Params().masses * np.r_[1, 1, 1, 1, 1, 1, 1.5])
    env, _, _, robot, value, _ = setup()
    np.testing.assert_array_equal(np.asarray(robot.masses), RRR3Params().masses)
    np.testing.assert_array_equal(np.asarray(robot.inertias), RRR3Params().inertias)
    env_heavy = rj.make(ENV_ID, params=heavy)
    want = G.episode_return(env_heavy, None, None, steps=5)[0]
    got = jax.jit(
        lambda m: G.episode_return(env, None, None, robot._replace(masses=m), steps=5)[0]
    )(jnp.asarray(heavy.masses))
    np.testing.assert_allclose(float(got), float(want), rtol=1e-12)
    assert abs(float(got) - float(G.episode_return(env, None, None, steps=5)[0])) > 1e-6


@pytest.mark.slow
def test_gradient_wrt_robot_masses_and_inertias_matches_central_differences():
    env, _, theta, robot, value, gradient = setup()
    (_, g_robot), failed = gradient(theta, robot)
    assert float(failed) == 0.0
    ret, _ = value(theta, robot)
    # the episode learns all along: no stop/restart decision within it
    _, states = G.rollout(env, None, None, steps=STEPS)
    assert np.all(np.asarray(states.pipeline_state.law[:, afcail.S_LEARNING]) == 1.0)
    for name in ("masses", "inertias"):
        base = np.asarray(getattr(robot, name))
        g = np.asarray(getattr(g_robot, name))
        fd = np.empty(7)
        for i in range(7):
            h = FD_ROBOT * base[i]
            up = robot._replace(**{name: jnp.asarray(base).at[i].add(h)})
            down = robot._replace(**{name: jnp.asarray(base).at[i].add(-h)})
            fd[i] = (float(value(theta, up)[0]) - float(value(theta, down)[0])) / (2 * h)
        err = np.max(np.abs(g - fd)) / np.max(np.abs(fd))
        print(f"d return / d {name}: grad {g}, fd {fd}, max rel err {err:.2e} (return {ret})")
        assert np.all(np.isfinite(g)) and np.max(np.abs(fd)) > 1e-3
        assert err <= RTOL


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["linear", "mlp"])
def test_gradient_wrt_policy_parameters_matches_central_differences(kind):
    """Directional derivatives along three random directions of all the policy's
    parameters, and the output biases one by one."""
    _, _, theta, robot, value, gradient = setup(kind)
    (g_theta, _), failed = gradient(theta, robot)
    assert float(failed) == 0.0
    leaves, tree = jax.tree.flatten(theta)
    g_leaves = jax.tree.leaves(g_theta)
    h = FD_POLICY
    for seed in range(3):
        keys = jax.random.split(jax.random.PRNGKey(10 + seed), len(leaves))
        v = [jax.random.normal(k, a.shape) for k, a in zip(keys, leaves)]
        up = jax.tree.unflatten(tree, [a + h * b for a, b in zip(leaves, v)])
        down = jax.tree.unflatten(tree, [a - h * b for a, b in zip(leaves, v)])
        fd = (float(value(up, robot)[0]) - float(value(down, robot)[0])) / (2 * h)
        directional = sum(float(jnp.sum(g * b)) for g, b in zip(g_leaves, v))
        err = abs(directional - fd) / abs(fd)
        print(f"direction {seed}: grad {directional:.10g}, fd {fd:.10g}, rel err {err:.2e}")
        assert abs(fd) > 1e-3 and err <= RTOL
    bias = "b" if kind == "linear" else "b2"
    gb = np.asarray(g_theta[bias])
    fd = np.empty(3)
    for i in range(3):
        up = dict(theta, **{bias: theta[bias].at[i].add(h)})
        down = dict(theta, **{bias: theta[bias].at[i].add(-h)})
        fd[i] = (float(value(up, robot)[0]) - float(value(down, robot)[0])) / (2 * h)
    err = np.max(np.abs(gb - fd)) / np.max(np.abs(fd))
    print(f"d return / d {bias}: grad {gb}, fd {fd}, max rel err {err:.2e}")
    assert err <= RTOL


@pytest.mark.slow
def test_sysid_recovers_the_platform_mass_and_inertia():
    """A recording of the paper's robot (platform 8 kg, 0.0817 kg m^2) under a fixed action
    sequence; fitted from (10 kg, 0.1 kg m^2) by Gauss-Newton on :func:`simulate`'s
    residual (its Jacobian by forward mode), the fit returns to the truth and the loss
    :func:`sysid_loss` to 0. (The proximal links' m_i and I_i enter M only as
    I_i + m_i l1^2 / 4: not separately identifiable, so not fitted.)"""
    env = make_env()
    truth = G.robot_params(env)
    actions = 0.3 * jnp.sin(jnp.arange(20)[:, None] * 0.3 + jnp.arange(3))
    target = jax.jit(lambda a: G.simulate(env, None, a))(actions)

    def robot_of(x):
        return truth._replace(masses=truth.masses.at[6].set(x[0]),
                              inertias=truth.inertias.at[6].set(x[1]))  # fmt: skip

    def residual(x):
        return (G.simulate(env, robot_of(x), actions) - target).ravel()

    step = jax.jit(lambda x: (residual(x), jax.jacfwd(residual)(x)))
    loss = jax.jit(lambda x: G.sysid_loss(env, robot_of(x), actions, target))
    x = jnp.array([10.0, 0.1])
    start_loss = float(loss(x))
    for _ in range(5):
        r, jac = step(x)
        x = x - jnp.linalg.lstsq(jac, r)[0]
    print(f"fitted platform mass {x[0]:.9f} kg, inertia {x[1]:.9f} kg m^2; loss "
          f"{start_loss:.3g} -> {float(loss(x)):.3g} rad^2")  # fmt: skip
    assert start_loss > 1e-9  # 1.1e-8 rad^2: the 2 kg off shows in the joint angles
    np.testing.assert_allclose(np.asarray(x), [8.0, 0.0817], rtol=1e-6)
    assert float(loss(x)) < 1e-6 * start_loss


def test_bad_inputs_are_named_errors():
    env = make_env()
    robot = G.robot_params(env)
    with pytest.raises(InvalidInputError, match="env must be a JAX env"):
        G.robot_params(object())
    with pytest.raises(InvalidInputError, match="steps must be a positive int"):
        G.episode_return(env, None, None, steps=0)
    with pytest.raises(InvalidInputError, match=r"robot.masses must have shape \(7,\)"):
        G.with_robot(env, robot._replace(masses=jnp.ones(6)))
    with pytest.raises(InvalidInputError, match="robot must be a RobotParams"):
        G.with_robot(env, (robot.masses, robot.inertias))
    with pytest.raises(InvalidInputError, match=r"actions must have shape \(steps, 3\)"):
        G.sysid_loss(env, robot, jnp.ones((4, 2)), jnp.ones((4, 2)))
    with pytest.raises(InvalidInputError, match="target_theta must have the shape"):
        G.sysid_loss(env, robot, jnp.ones((4, 3)), jnp.ones((5, 3)))
    with pytest.raises(InvalidInputError, match="obs_size must be a positive int"):
        G.linear_policy(0)


def test_a_realistic_env_is_refused():
    try:
        env = rj.make("RRR3TrackAFCAILRealistic-v0")
    except rj.NotSupportedError:
        pytest.skip("this build of rrr3_gym.jax has no realistic env")
    with pytest.raises(rj.NotSupportedError, match="ideal robot only"):
        G.robot_params(env)
