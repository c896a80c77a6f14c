"""RRR3Track-v0 (rrr3_gym.envs.rrr3_track): registration, the checkers of Gymnasium and SB3
in every mode, zero residual = the reference closed loop, determinism, scenarios, learning
memory, every user error, rendering, and the docstring held to the code."""

from __future__ import annotations

import ast
import inspect
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rrr3_gym  # noqa: F401  (registers RRR3Track-v0)
from controllers import ADRC, AFC, AFCAIL, CTC, PID, AFCAILConfig, AFCConfig, PIDGains
from controllers import registry as law_registry
from rrr3_gym import RRR3Params
from rrr3_gym.closed_loop import run_closed_loop
from rrr3_gym.disturbances import Harmonic, Sum, Zero
from rrr3_gym.envs import _conventions
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs.configs import DEFAULT_ACTION_SCALE, DEFAULT_RESIDUAL_SCALE, flat_defaults
from rrr3_gym.envs.core import TrackingReward
from rrr3_gym.envs.rrr3_track import RRR3TrackEnv
from rrr3_gym.trajectories import PAPER as PAPER_PATH

MODES = [None, "pid", "afc", "afcail"]
REASONS = {"singular", "unreachable", "assembly", "divergence"}


def make(**kw):
    return gym.make("RRR3Track-v0", **kw)


def rollout(env, actions, seed):
    """(obs, rewards, infos) over len(actions) steps from reset(seed)."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


# ------------------------------------------------------------------ registration, checkers
def test_registered_on_import_and_by_module_prefix():
    env = gym.make("rrr3_gym:RRR3Track-v0")
    assert isinstance(env.unwrapped, RRR3TrackEnv)
    assert env.spec.max_episode_steps == 500
    assert env.unwrapped.dt * 500 == pytest.approx(5.0)  # one period (dt: the agent step)


@pytest.mark.parametrize("controller", MODES)
def test_gymnasium_and_sb3_env_checkers(controller):
    env = make(controller=controller).unwrapped
    with warnings.catch_warnings():
        # the observation is unbounded by design (Box(-inf, inf)); both checkers warn on it
        warnings.filterwarnings("ignore", message=".*(infinity|Box observation).*")
        check_env(env, skip_render_check=True)  # "human" needs a display: tested below
        sb3_check_env(env, warn=True)


@pytest.mark.parametrize("controller", MODES)
def test_spaces_and_info_keys(controller):
    env = make(controller=controller)
    obs, info = env.reset(seed=0)
    size = {None: 23, "pid": 26, "afc": 30, "afcail": 30}[controller]
    assert env.observation_space.shape == (size,) and obs.dtype == np.float64
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    obs, reward, term, trunc, info = env.step(np.zeros(3))
    # no termination_reason: it is there only on the step that terminates
    keys = {
        "tracking_error", "orientation_error", "joint_error", "measured_joint_error", "torque",
        "disturbance", "t", "reward_position", "reward_orientation", "reward_effort",
    }  # fmt: skip
    if controller is not None:
        keys.add("base_torque")
    if controller in ("afc", "afcail"):
        keys |= {"IN", "learning"}
    assert set(info) == keys
    assert reward == pytest.approx(
        info["reward_position"] + info["reward_orientation"] + info["reward_effort"], abs=1e-15
    )
    # the observation is the documented quantities over their scales
    np.testing.assert_allclose(obs[0:3] * FK.JOINT_ERROR_SCALE, info["joint_error"], atol=1e-15)
    assert np.hypot(*(obs[6:8] * FK.POSITION_ERROR_SCALE)) == pytest.approx(
        info["tracking_error"], abs=1e-15
    )
    assert obs[8] * FK.ORIENTATION_ERROR_SCALE == pytest.approx(info["orientation_error"])
    np.testing.assert_allclose(obs[20:23] * FK.TORQUE_SCALE, info["torque"], atol=1e-12)
    assert np.hypot(obs[12], obs[13]) == pytest.approx(1.0)
    assert info["t"] == pytest.approx(0.01)
    if controller in ("afc", "afcail"):
        np.testing.assert_array_equal(obs[26:29], info["IN"])
        assert obs[29] == float(info["learning"])


# ------------------------------------------------------------------ physics and control
FILTERED = {"accel_cutoff": 50.0}  # AFC's acceleration low-pass [Hz]


@pytest.mark.parametrize(
    "controller, obj, options",
    [("pid", PID(), {}), ("afc", AFC(), {}), ("afcail", AFCAIL(), {}), ("ctc", CTC(), {}),
     ("adrc", ADRC(), {}),
     ("afc", AFC(config=AFCConfig(**FILTERED)), {"afc_config": FILTERED}),
     ("afcail", AFCAIL(config=AFCAILConfig(**FILTERED)), {"afcail_config": FILTERED})],
    ids=["pid", "afc", "afcail", "ctc", "adrc", "afc_filtered", "afcail_filtered"],
)  # fmt: skip
def test_zero_residual_reproduces_the_reference_closed_loop(controller, obj, options):
    """controller=<base> with a zero action is rrr3_gym.closed_loop with the controller
    objects, and the objects called directly: bitwise the same joint trajectory and torques
    (CTC on the measured pose the env and the runner pass; ADRC's observer as recorded; AFC
    and AFCAIL also with the acceleration low-pass, given to each through its config)."""
    steps = 150  # 1.5 s: 15 AFCAIL learning intervals
    env = make(controller=controller, **options)
    env.reset(seed=0)
    theta, torque, learned = [], [], []
    for _ in range(steps):
        _, _, term, _, info = env.step(np.zeros(3))
        assert not term
        theta.append(env.unwrapped.core.phys[0, 0:3].copy())
        torque.append(info["base_torque"])
        learned.append(info.get("IN", np.zeros(3)))
    ref = run_closed_loop(None, obj, duration=steps * 0.01)
    # env step j ends at physics sample 10 (j + 1); its last torque is sample 10 j + 9's.
    # One code path (the frame kernel calling the law's compiled update): bitwise equal.
    np.testing.assert_array_equal(theta, ref["theta"][10::10])
    np.testing.assert_array_equal(torque, ref["tau"][9::10])
    if controller in ("afc", "afcail"):
        np.testing.assert_array_equal(learned, ref["IN"][9::10])
    # and the object called directly on the recorded measurements gives the same torques
    obj.reset()
    direct = [
        obj(ref["t"][k], ref["theta"][k], ref["theta_dot"][k], ref["theta_ddot"][k],
            ref["tau"][k - 1] + 0.0 if k else np.zeros(3), ref["theta_d"][k],
            ref["theta_dot_d"][k], ref["theta_ddot_d"][k],
            position_error=ref["position_error"][k], pose=ref["pose"][k])
        for k in range(40)
    ]  # fmt: skip
    np.testing.assert_array_equal(direct, ref["tau"][:40])


def test_paper_task_in_numbers():
    """One period under the paper's disturbance: PID tracks to about 15 mm RMS, AFCAIL to a
    few mm; the returns order accordingly (the same reward in every mode)."""
    results = {}
    for controller in ("pid", "afcail"):
        env = make(controller=controller)
        env.reset(seed=0)
        errors, total = [], 0.0
        for _ in range(500):
            _, r, term, trunc, info = env.step(np.zeros(3))
            errors.append(info["tracking_error"])
            total += r
        assert trunc and not term
        results[controller] = (np.sqrt(np.mean(np.square(errors))), total)
    assert 0.010 < results["pid"][0] < 0.020
    assert results["afcail"][0] < 0.004
    assert results["afcail"][1] > results["pid"][1] + 200.0


def test_terminates_only_on_physics_failure_with_reason():
    env = make()  # zero torque: the disturbance drives the robot into a singularity
    env.reset(seed=0)
    steps, term = 0, False
    while not term and steps < 500:
        _, reward, term, trunc, info = env.step(np.zeros(3))
        steps += 1
        assert term or "termination_reason" not in info  # no None: see Episode End
    assert term and not trunc and steps < 500
    assert info["termination_reason"] in REASONS
    assert reward == 0.0
    with pytest.raises(ResetNeeded, match="terminated"):
        env.step(np.zeros(3))
    env.reset()
    _, _, term, _, _ = env.step(np.zeros(3))
    assert not term


def test_same_seed_same_rollout_and_seed_matters():
    kw = dict(controller="afcail", disturbance="random", initial_inertia="random")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (40, 3))
    a, b, c = (rollout(make(**kw), actions, seed) for seed in (7, 7, 8))
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
        np.testing.assert_array_equal(ia["disturbance"], ib["disturbance"])
        np.testing.assert_array_equal(ia["IN"], ib["IN"])
    assert not np.array_equal(a[-1][0], c[-1][0])


def test_out_of_range_actions_are_clipped():
    a = rollout(make(controller="pid"), [np.array([5.0, -7.0, 1.0])] * 5, seed=0)
    b = rollout(make(controller="pid"), [np.array([1.0, -1.0, 1.0])] * 5, seed=0)
    for (oa, ra, _), (ob, rb, _) in zip(a, b):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


def test_action_scales():
    env = make(action_scale=40.0, disturbance="none")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5, -0.25, 1.0], dtype=np.float32))
    np.testing.assert_allclose(info["torque"], [20.0, -10.0, 40.0])
    env = make(controller="pid", residual_scale=3.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 0.0, -1.0]))
    np.testing.assert_allclose(info["torque"] - info["base_torque"], [3.0, 0.0, -3.0], atol=1e-12)


def test_the_scale_of_the_other_mode_is_none():
    """residual_scale is the residual's Nm per unit (None without a base controller: there
    is no residual), action_scale the torque's (None with one); each the kernel's gain."""
    for kwargs, residual, action in (
        ({}, None, DEFAULT_ACTION_SCALE),
        ({"action_scale": 40.0}, None, 40.0),
        ({"controller": "pid"}, DEFAULT_RESIDUAL_SCALE, None),
        ({"controller": "afcail", "residual_scale": 3.0}, 3.0, None),
    ):
        core = make(**kwargs).unwrapped.core
        assert core.residual_scale == residual and core.action_scale == action, kwargs
        assert core.ecfg[FK.E_GAIN] == (action if residual is None else residual)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_and_leaves_state_untouched(bad):
    env = make(controller="afcail")
    env.reset(seed=0)
    env.step(np.zeros(3))
    core = env.unwrapped.core
    before = [x.copy() for x in (core.phys, core.ctrl, core.istate, core.obs, core.out)]
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0.0, bad, 0.0]))
    for x, y in zip(before, (core.phys, core.ctrl, core.istate, core.obs, core.out)):
        np.testing.assert_array_equal(x, y)


def test_wrong_action_shape_raises():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(2))


# ------------------------------------------------------------------ scenarios
def test_disturbance_by_name_object_and_callable():
    infos = {}
    for name, spec in {
        "name": "paper",
        "object": Harmonic(15.0, 1.0),
        "callable": lambda t: np.full(3, 15.0 * np.sin(t)),
    }.items():
        env = make(controller="pid", disturbance=spec)
        env.reset(seed=0)
        for _ in range(60):  # past the first chunk of CHUNK_FRAMES = 50 frames
            _, _, _, _, info = env.step(np.zeros(3))
        infos[name] = info
    for name in ("object", "callable"):
        np.testing.assert_allclose(infos[name]["disturbance"], infos["name"]["disturbance"],
                                   atol=1e-14)  # fmt: skip
        assert infos[name]["tracking_error"] == pytest.approx(infos["name"]["tracking_error"],
                                                              abs=1e-13)  # fmt: skip
    np.testing.assert_allclose(infos["name"]["disturbance"], 15 * np.sin(0.6), atol=1e-12)  # at t


def test_random_disturbance_is_sampled_at_reset_from_np_random():
    env = make(controller="pid", disturbance="random")
    seen = set()
    for seed in range(3):
        env.reset(seed=seed)
        _, _, _, _, info = env.step(np.zeros(3))
        seen.add(round(float(info["disturbance"][0]), 9))
    assert len(seen) == 3
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(3))
    assert round(float(info["disturbance"][0]), 9) in seen


def test_chunked_paths_equal_the_table_paths():
    """A trajectory without a period (evaluated ahead in chunks) and a non-harmonic
    disturbance (evaluated member by member) give the same rollout as the periodic table
    and the vectorized harmonic: over 600 steps, across the 5 s period and many chunks."""

    class NoPeriod:  # the paper's path, hidden behind a plain object (no period)
        def pose(self, t):
            return PAPER_PATH.pose(t)

        def velocity(self, t):
            return PAPER_PATH.velocity(t)

        def acceleration(self, t):
            return PAPER_PATH.acceleration(t)

    fast = make(controller="afcail", max_episode_steps=600)
    slow = make(controller="afcail", max_episode_steps=600, trajectory=NoPeriod(),
                disturbance=Sum(Harmonic(15.0, 1.0), Zero()))  # fmt: skip
    assert fast.unwrapped.core.periodic_table and not slow.unwrapped.core.periodic_table
    fast.reset(seed=0)
    slow.reset(seed=0)
    for _ in range(600):
        of, rf, _, tf, _ = fast.step(np.zeros(3))
        os_, rs, _, ts, _ = slow.step(np.zeros(3))
        np.testing.assert_allclose(os_, of, rtol=0, atol=1e-9)
        assert rs == pytest.approx(rf, abs=1e-12)
    assert tf and ts


@pytest.mark.parametrize("trajectory", ["circle", "figure_eight", "hold"])
def test_other_trajectories_track(trajectory):
    env = make(controller="afc", trajectory=trajectory)
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, _, info = env.step(np.zeros(3))
        assert not term
    assert info["tracking_error"] < 0.01


def test_params_change_the_simulated_robot():
    p = RRR3Params()
    heavy = p.replace(masses=p.masses * np.array([1, 1, 1, 1, 1, 1, 1.5]))
    a = rollout(make(controller="pid"), [np.zeros(3)] * 50, seed=0)
    b = rollout(make(controller="pid", params=heavy), [np.zeros(3)] * 50, seed=0)
    assert np.abs(a[-1][2]["tracking_error"] - b[-1][2]["tracking_error"]) > 1e-4


def test_start_on_the_reference_velocity():
    env = make(controller="pid", start="reference")
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[3:6], 0.0, atol=1e-12)  # no rate error at t = 0
    obs, _ = make(controller="pid").reset(seed=0)
    assert np.abs(obs[3:6]).max() > 1.0


# ------------------------------------------------------------------ AFCAIL learning memory
def _episode_in(env, steps, **reset_kw):
    obs, info = env.reset(**reset_kw)
    start = info["IN"].copy()
    for _ in range(steps):
        _, _, _, _, info = env.step(np.zeros(3))
    return start, info["IN"].copy()


def test_keep_learned_inertia_survives_resets_and_reset_learning_forgets():
    initial = np.array(AFCAILConfig().initial_inertia)
    env = make(controller="afcail", keep_learned_inertia=True)
    start1, end1 = _episode_in(env, 60, seed=0)
    np.testing.assert_array_equal(start1, initial)
    assert not np.allclose(end1, initial)
    start2, _ = _episode_in(env, 10)
    np.testing.assert_array_equal(start2, end1)
    start3, _ = _episode_in(env, 10, options={"reset_learning": True})
    np.testing.assert_array_equal(start3, initial)
    # without it every episode starts from the initial IN
    env = make(controller="afcail")
    _episode_in(env, 60, seed=0)
    start, _ = _episode_in(env, 1)
    np.testing.assert_array_equal(start, initial)


def test_initial_inertia_given_or_random():
    env = make(controller="afcail", initial_inertia=[0.3, 0.25, 0.2])
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["IN"], [0.3, 0.25, 0.2])
    env = make(controller="afcail", initial_inertia="random")
    draws = [env.reset(seed=s)[1]["IN"] for s in (0, 1, 0)]
    lo, hi = AFCAILConfig().random_range
    assert all(np.all((d >= lo) & (d <= hi)) for d in draws)
    np.testing.assert_array_equal(draws[0], draws[2])
    assert not np.array_equal(draws[0], draws[1])
    env = make(controller="afc", initial_inertia=[0.1, 0.1, 0.1])
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["IN"], 0.1)
    assert info["learning"] is False


# ------------------------------------------------------------------ user errors
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"controller": "PD"},
            r"controller must be one of \[None, 'pid', 'afc', 'afcail', 'ctc', 'adrc'\]",
        ),
        ({"disturbance": "storm"}, r"unknown disturbance name 'storm'; expected one of \["),
        ({"trajectory": "spiral"}, r"unknown trajectory name 'spiral'; expected one of \["),
        ({"trajectory": object()}, "lacks callable method"),
        ({"frame_skip": 0}, r"frame_skip must be an int in \[1, 10000\]"),
        ({"frame_skip": 2.5}, "frame_skip must be an int"),
        ({"dt": -1e-3}, r"dt must be a step in seconds in \(0, 0.01\]"),
        ({"residual_scale": 0.0}, "residual_scale must be finite and in > 0"),
        ({"action_scale": np.nan}, "action_scale must be finite"),
        ({"start": "random"}, r"start must be one of \['rest', 'reference'\]"),
        ({"reward": {"position_weight": -1.0}}, "reward.position_weight must be finite and >= 0"),
        ({"reward": {"position_scale": 0.0}}, "reward.position_scale must be finite and > 0"),
        (
            {"controller": "pid", "initial_inertia": [1, 1, 1]},
            r"only used with controller in \['afc', 'afcail'\]",
        ),
        (
            {"controller": "afc", "initial_inertia": "random"},
            r"'random' \(controller in \['afcail'\]\)",
        ),
        ({"controller": "afcail", "initial_inertia": [1, -1, 1]}, "3 positive finite values"),
        ({"controller": "afcail", "keep_learned_inertia": "yes"}, "must be True, False or None"),
        (
            {"controller": "pid", "keep_learned_inertia": True},
            r"only used with controller in \['afcail'\]",
        ),
        ({"controller": "afc", "afcail_config": AFCAILConfig()}, "afcail_config is only used"),
        ({"pid_gains": PIDGains()}, r"pid_gains is only used with controller in \['pid'"),
    ],
)
def test_bad_values_raise_value_errors_naming_what_is_accepted(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_bad_render_mode():
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['human', 'rgb"):
        RRR3TrackEnv(render_mode="video")


def test_wrong_types_and_unknown_kwargs_raise_type_errors():
    with pytest.raises(TypeError, match="frame_skp"):
        make(frame_skp=5)
    with pytest.raises(TypeError, match="disturbance must be None, a name in"):
        make(disturbance=3.0)
    with pytest.raises(TypeError, match="params must be a RRR3Params"):
        make(params="paper")
    with pytest.raises(TypeError, match="pid_gains must be a PIDGains"):
        make(controller="pid", pid_gains=1.0)  # (a dict of its fields is accepted)
    with pytest.raises(TypeError, match="parallel"):
        RRR3TrackEnv(parallel=True)


def test_bad_reset_options():
    env = make(controller="afcail")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['x_init'\]"):
        env.reset(options={"x_init": 1.0})
    with pytest.raises(ValueError, match="reset_learning'\\] must be True or False"):
        env.reset(options={"reset_learning": 1})


# ------------------------------------------------------------------ rendering
def test_rgb_array_frames_show_the_robot_and_the_trace():
    env = make(controller="pid", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(100):
        env.step(np.zeros(3))
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert np.count_nonzero(np.any(frame != first, axis=-1)) > 500  # robot moved, trace grew
    red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)  # the trace
    assert red.sum() > 50
    env.close()
    env.close()  # idempotent


def test_human_mode_without_display_raises_a_clear_error():
    import matplotlib

    from rrr3_gym.rendering import DisplayUnavailableError, _non_interactive_backends

    if matplotlib.get_backend().lower() not in _non_interactive_backends():
        pytest.skip("an interactive matplotlib backend is available")
    with pytest.raises(DisplayUnavailableError, match="rgb_array"):
        make(render_mode="human")


# ------------------------------------------------------------------ docs held to the code
def _table(doc: str, section: str) -> list[list[str]]:
    part = doc.split(f"## {section}")[1].split("\n    ## ")[0]
    rows = [line.strip() for line in part.splitlines() if line.strip().startswith("|")]
    return [[c.strip() for c in row.strip("|").split("|")] for row in rows[2:]]


def test_docstring_argument_defaults_match_the_code():
    doc = RRR3TrackEnv.__doc__
    documented = {}
    for cells in _table(doc, "Arguments"):
        name = cells[0].strip("`")
        documented[name] = ast.literal_eval(cells[1].strip("`"))
    # the flat keywords are EnvConfig.from_kwargs's (the one mapping), the realism's
    # part overrides (None: the preset's part) and the laws' options
    defaults = flat_defaults()
    defaults.update({k: None for k in ("sensors", "actuators", "friction", "payload", "randomize")})
    env_sig = inspect.signature(RRR3TrackEnv.__init__).parameters
    # left out, controller is the id's base (``task``), else None (the torque action)
    assert env_sig["controller"].default is _conventions.NOT_GIVEN
    defaults["controller"] = None
    defaults["task"] = env_sig["task"].default
    defaults["config"] = env_sig["config"].default
    # every registered law's keywords (None: its default), and every law named
    for name in law_registry.names():
        defaults.update({key: None for key in law_registry.get(name).options})
    controller_row = next(c for c in _table(doc, "Arguments") if c[0] == "`controller`")[3]
    assert all(f'`"{name}"`' in controller_row for name in law_registry.names())
    defaults["render_mode"] = env_sig["render_mode"].default
    assert documented == defaults


def test_docstring_reward_and_observation_tables_match_the_code():
    doc = RRR3TrackEnv.__doc__
    rows = {cells[0]: cells[2] for cells in _table(doc, "Rewards")}
    r = TrackingReward()
    want = {
        "w_p": r.position_weight, "w_o": r.orientation_weight, "w_e": r.effort_weight,
        "s_p": r.position_scale, "s_o": r.orientation_scale, "s_tau": r.torque_scale,
    }  # fmt: skip
    assert {k: float(v.split()[0]) for k, v in rows.items()} == want
    obs_rows = _table(doc, "Observation Space")
    documented = []
    for cells in obs_rows:
        lo, _, hi = cells[0].partition("-")
        documented.append((int(lo), int(hi or lo) - int(lo) + 1, float(cells[2])))
    code = [(start, size, scale) for _, start, size, scale, _ in FK.OBS_FIELDS]
    assert documented == code
    assert re.search(r"n = 23 .*26 .*30", doc.replace("\n", " "))
