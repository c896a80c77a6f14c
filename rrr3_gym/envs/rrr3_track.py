"""``RRR3Track-v0``: the paper's pulsating-trajectory tracking task as a Gymnasium env."""

from __future__ import annotations

import numbers

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs.core import TrackingCore
from rrr3_gym.errors import InvalidInputError, ResetNeededError

__all__ = ["RRR3TrackEnv", "RENDER_SIZE"]

RENDER_SIZE = (480, 480)
"""(width, height) of rendered frames [pixels]."""


class RRR3TrackEnv(gym.Env):
    """
    ## Description

    A 3-RRR planar parallel manipulator (three motors at the corners of a triangle, each
    driving a proximal link; distal links close the chain at a triangular platform) tracks
    the pulsating path of the paper, x = 0.6 - 0.1 cos(0.4 pi t), y = 0.3 - 0.1 sin(2 pi t)
    [m] at the constant orientation phi_d = -pi/2 (Eqs. 14-15, SPEC §1), under the
    disturbance torque 15 sin(t) Nm on each joint (Section 4). The robot is simulated
    exactly (Natural Orthogonal Complement dynamics, Eqs. 5-8; RK4 at `dt` = 1 ms, the
    pose re-solved at every stage, so the closed chain never drifts).

    Two kinds of task, by `controller`:

    - `controller=None`: the action is the joint torque.
    - `controller="pid"`, `"afc"` or `"afcail"`: the base controller of the paper (PID,
      Section 3.1; AFC, Eqs. 9-11; AFCAIL, Eq. 13, see `controllers/`) runs at every
      physics step and the action adds a residual torque. A zero action reproduces the base
      controller exactly (the same loop as `rrr3_gym.closed_loop.run_closed_loop`).

    One agent step is `frame_skip` physics steps (default 10, i.e. 100 Hz). Per physics
    step k (t_k = k dt): the joint acceleration is *measured* under the torque applied in
    the previous step plus the disturbance d(t_k) (the accelerometer reading AFC uses; its
    one-sample delay breaks the algebraic loop), the base controller computes its torque
    from that measurement, and RK4 advances under `torque + d(t_k)` held for dt.

    ## Action Space

    `Box(-1, 1, (3,), float32)`, one entry per motor. Values outside [-1, 1] are clipped;
    NaN or inf raise a `ValueError` and leave the state untouched. The control torque of
    joint i over the frame is

    | mode | control torque [Nm] |
    |------|---------------------|
    | `controller=None` | `action_scale * a_i` |
    | base controller | `tau_base,i(t_k) + residual_scale * a_i` (base recomputed at every physics step) |

    ## Observation Space

    `Box(-inf, inf, (n,), float64)` with n = 23 (`controller=None`), 26 (`"pid"`) or 30
    (`"afc"`, `"afcail"`), at the end of the step. Each entry is the quantity divided by
    the scale shown (so typical values are of order 1). Errors are desired minus actual in
    joint space (the controllers' convention), actual minus desired in task space (SPEC §3).

    | Num | Observation | Scale | Unit |
    |-----|-------------|-------|------|
    | 0-2 | joint error wrap(theta_d - theta) | 0.01 | rad |
    | 3-5 | joint rate error theta_dot_d - theta_dot | 0.1 | rad/s |
    | 6-7 | position error (x - x_d, y - y_d) | 0.01 | m |
    | 8 | orientation error wrap(phi - phi_d) | 0.01 | rad |
    | 9-11 | pose rate error (xdot - xdot_d, ydot - ydot_d, phidot - phidot_d) | 0.1 | m/s, m/s, rad/s |
    | 12-13 | phase (cos, sin)(2 pi t / T), T the trajectory's period (5 s if none) | 1 | - |
    | 14-16 | reference joint rates theta_dot_d | 1 | rad/s |
    | 17-19 | measured joint acceleration (under the last torque and the disturbance) | 10 | rad/s^2 |
    | 20-22 | control torque applied in the last physics step | 50 | Nm |
    | 23-25 | base controller's PID integral (base controllers only) | 0.01 | rad s |
    | 26-28 | AFC's estimated inertia IN (`"afc"`, `"afcail"`) | 1 | kg m^2 |
    | 29 | 1 while AFCAIL learns IN, else 0 (`"afc"`, `"afcail"`) | 1 | - |

    Entries 17-22 are what AFC measures; with them (and its own clock) a scripted controller
    can act from the observation alone (`agents.scripted`). The slices are
    `rrr3_gym.envs._frame_kernel.OBS_FIELDS`.

    ## Rewards

    One function of the pose tracking error and the effort, the same in every mode (so
    scripted controllers and agents are scored in the same units; `TrackingReward`):

    r = w_p exp(-e_p / s_p) + w_o exp(-|e_o| / s_o) - w_e mean_frame mean_i (tau_i / s_tau)^2

    with e_p = ||(x, y) - (x_d, y_d)|| [m] and e_o = phi - phi_d [rad] at the end of the
    step, tau the control torque (base + residual, not the disturbance) of each physics
    step of the frame. The paper's disturbance shows mostly in the orientation, hence its
    own term.

    | Term | info key | Default |
    |------|----------|---------|
    | w_p | `reward_position` | 0.5 |
    | w_o | `reward_orientation` | 0.5 |
    | w_e | `reward_effort` | 0.1 |
    | s_p | | 0.01 m |
    | s_o | | 0.025 rad |
    | s_tau | | 100 Nm |

    The tracking terms are positive, so surviving always pays. A step that ends in a
    physics failure earns 0.

    ## Starting State

    At the trajectory's start pose (0.5, 0.3, -pi/2) on the "+" working mode, at rest
    (`start="rest"`, SPEC §1) or moving at the reference joint rates
    (`start="reference"`). There is no random initial state: randomness (a `"random"`
    disturbance, a random initial IN) is drawn from `self.np_random` at reset, disturbance
    first.

    ## Episode End

    - Truncation: by the time limit of the registration, 500 steps = one 5 s period at the
      default `frame_skip` and `dt`. The trajectory repeats, so a larger
      `max_episode_steps` gives longer episodes; with other `frame_skip`/`dt` pass
      `max_episode_steps = 5 / (frame_skip * dt)` for one period.
    - Termination: only on physics failure: a singular configuration, a leg that cannot
      close, a jump of assembly mode, divergence (joint rate above 1000 rad/s), or a learned
      IN that became non-finite. The robot stays at its last valid state and
      `info["termination_reason"]` says which (`"singular"`, `"unreachable"`, `"assembly"`,
      `"divergence"`); it is None otherwise.

    ## Info

    | key | meaning | unit |
    |-----|---------|------|
    | `tracking_error` | ||(x, y) - (x_d, y_d)|| at the end of the step | m |
    | `orientation_error` | wrap(phi - phi_d) | rad |
    | `joint_error` | (3,) wrap(theta_d - theta) | rad |
    | `torque` | (3,) control torque applied in the last physics step | Nm |
    | `disturbance` | (3,) disturbance torque at `t` (in the measured acceleration) | Nm |
    | `base_torque` | (3,) the base controller's part of `torque` (base controllers only) | Nm |
    | `IN`, `learning` | AFC's estimated inertia (3,) and whether AFCAIL is learning it (`"afc"`, `"afcail"`) | kg m^2, bool |
    | `reward_position`, `reward_orientation`, `reward_effort` | the reward's terms (their sum is the reward) | - |
    | `t` | time since reset | s |
    | `termination_reason` | see Episode End | - |

    ## Arguments

    | argument | default | unit | meaning |
    |----------|---------|------|---------|
    | `controller` | `None` | | `None` (torque action), `"pid"`, `"afc"` or `"afcail"` |
    | `residual_scale` | `None` | Nm | residual torque per action unit (base controllers only); `None`: 10 |
    | `action_scale` | `None` | Nm | torque per action unit (`controller=None` only); `None`: 100 |
    | `frame_skip` | `10` | | physics steps per agent step |
    | `dt` | `0.001` | s | physics step (the paper's 1 ms loop) |
    | `disturbance` | `"paper"` | Nm | a name of `rrr3_gym.disturbances.NAMES`, a `Disturbance` (a random one, e.g. `"random"` or `HarmonicRange(...)`, is sampled at each reset), or a callable `d(t) -> (3,)` (a pure function of t: it is evaluated ahead in chunks) |
    | `trajectory` | `"paper"` | | a name of `rrr3_gym.trajectories.NAMES` or an object with `pose`, `velocity`, `acceleration(t)` |
    | `params` | `None` | | an `RRR3Params` for the simulated robot (`None`: the paper's) |
    | `start` | `"rest"` | | `"rest"` or `"reference"` (Starting State) |
    | `reward` | `None` | | a `TrackingReward` or a dict of its fields (`None`: the defaults above) |
    | `pid_gains` | `None` | | `controllers.PIDGains` of the base controller (`None`: the paper's) |
    | `afc_config` | `None` | | `controllers.AFCConfig` (the constant IN of `"afc"`) |
    | `afcail_config` | `None` | | `controllers.AFCAILConfig` (learning law of `"afcail"`) |
    | `initial_inertia` | `None` | kg m^2 | IN at the start: `None` (from the config), a (3,) array, or `"random"` (`"afcail"`: uniform in `afcail_config.random_range`, drawn from `np_random` at reset) |
    | `keep_learned_inertia` | `None` | | learning memory that survives episodes: `True` keeps AFCAIL's learned IN across resets (`reset(options={"reset_learning": True})` forgets it); `None`: `afcail_config.keep_learned_inertia` (False) |
    | `render_mode` | `None` | | `None`, `"rgb_array"` or `"human"` |

    Unknown arguments raise `TypeError`; bad values raise a `ValueError` that says what is
    accepted, and so do a controller's options in a mode that does not run it (e.g.
    `pid_gains` or `residual_scale` with `controller=None`, `action_scale` with a base
    controller). `reset(options=...)` accepts `{"reset_learning": bool}`; a seed is None or an
    int >= 0. `step()` or `render()` before `reset()`, and `step()` after a termination, raise
    `rrr3_gym.ResetNeededError` (a `ValueError` and a Gymnasium `ResetNeeded`).

    ```python
    >>> import gymnasium as gym, rrr3_gym
    >>> env = gym.make("RRR3Track-v0", controller="afcail")   # residual on AFCAIL
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    ```

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(self, controller=None, *, render_mode=None, **options) -> None:
        """Arguments: see the class docstring; ``options`` are the keyword arguments of
        :class:`~rrr3_gym.envs.core.TrackingCore` (where the defaults live)."""
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InvalidInputError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        if "parallel" in options:
            raise TypeError("RRR3TrackEnv got an unexpected keyword argument 'parallel'")
        self.core = TrackingCore(1, controller=controller, parallel=False, **options)
        core = self.core
        self.controller = core.controller
        self.frame_skip = core.frame_skip
        self.dt = core.dt
        self.params = core.params
        self.metadata = {**self.metadata, "render_fps": 1.0 / (core.frame_skip * core.dt)}
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (core.obs_size,), np.float64)
        self.render_mode = render_mode
        self._action = np.zeros((1, 3))
        self._out = core.out[0]
        self._obs = core.obs[0]
        self._mask = np.ones(1, dtype=bool)
        self._done = True
        self._trace: list = []
        self._renderer = None
        self._window = None
        if render_mode == "human":
            from rrr3_gym.rendering import HumanWindow

            self._window = HumanWindow("RRR3Track-v0", fps=self.metadata["render_fps"])

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=_check_seed("seed", seed))
        reset_learning = _reset_options(options)
        self.core.reset(self._mask, [self.np_random], reset_learning=reset_learning)
        self._done = False
        self._trace = [self._out[FK.O_POSE : FK.O_POSE + 2].copy()]
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), self._info()

    def step(self, action):
        if self._done:
            if not self.core.ever_reset[0]:
                raise ResetNeededError("step() before reset(); call reset() first")
            raise ResetNeededError(
                "step() after the episode terminated "
                f"({self.core.termination_reason(0)}); call reset() first"
            )
        a = _as_action("action", action, "Box(-1, 1, (3,))")
        if a.shape != (3,):
            raise InvalidInputError(
                f"action must have shape (3,) (Box(-1, 1, (3,))), got shape {a.shape}"
            )
        self._action[0] = a
        terminated = self.core.step(self._action) > 0
        self._done = terminated
        out = self._out
        if self.render_mode is not None:
            self._trace.append(out[FK.O_POSE : FK.O_POSE + 2].copy())
            if self.render_mode == "human":
                self.render()
        # truncation is the registration's TimeLimit's job
        return self._obs.copy(), float(out[FK.O_REWARD]), terminated, False, self._info()

    def _info(self) -> dict:
        out = self._out
        core = self.core
        info = {
            k: float(out[o]) if m == 1 else out[o : o + m].copy() for k, o, m in core.info_fields
        }
        info["t"] = float(core.istate[0, FK.I_STEP]) * core.dt
        info["termination_reason"] = core.termination_reason(0)
        if core.has_inertia:
            info["IN"] = core.inertia[0].copy()
            info["learning"] = bool(core.learning[0])
        return info

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; make the env with "
                'render_mode="rgb_array" or "human"'
            )
            return None
        if not self.core.ever_reset[0]:
            raise ResetNeededError("render() before reset(); call reset() first")
        frame = self._frame()
        if self.render_mode == "human":
            self._window.show(frame)
            return None
        return frame

    def _frame(self) -> np.ndarray:
        if self._renderer is None:
            self._renderer, self._path = _renderer_and_path(self.core)
        out = self._out
        text = (
            f"t = {self.core.time[0]:5.2f} s\n"
            f"e_p = {1e3 * out[FK.O_POSITION_ERROR]:6.2f} mm\n"
            f"e_phi = {out[FK.O_ORIENTATION_ERROR]:+.4f} rad"
        )
        return _robot_frame(self.core, self._renderer, self._path, 0, self._trace, text)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            self._window.close()
            self._window = None


def _check_seed(name: str, seed) -> int | None:
    """A seed for ``gymnasium.utils.seeding.np_random``: None or an int >= 0."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InvalidInputError(f"{name} must be None or an int >= 0, got {seed!r}")
    return int(seed)


def _as_action(name: str, value, space: str) -> np.ndarray:
    """``value`` as a float64 array (its shape and finiteness are checked by the caller)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a float array ({space}), got {value!r}") from exc


def _reset_options(options) -> bool:
    """``reset(options=...)``: ``{"reset_learning": bool}``; anything else is an error."""
    if options is None:
        return False
    if not isinstance(options, dict):
        raise InvalidInputError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = set(options) - {"reset_learning"}
    if unknown:
        raise InvalidInputError(
            f"unknown reset option(s) {sorted(unknown)}; accepted: ['reset_learning']"
        )
    value = options.get("reset_learning", False)
    if not isinstance(value, bool):
        raise InvalidInputError(f"options['reset_learning'] must be True or False, got {value!r}")
    return value


def _renderer_and_path(core: TrackingCore):
    """A Renderer for the core's robot and the desired path to draw (built on first use)."""
    from rrr3_gym.rendering import Renderer

    return Renderer(core.params, RENDER_SIZE), _desired_path(core)


def _robot_frame(core: TrackingCore, renderer, path, i: int, trace: list, text: str):
    """The frame of robot i of the core: its legs and platform, the desired path, its
    trace (list of (x, y), may be empty) and the desired position."""
    from rrr3_gym.kinematics import leg_points

    phys = core.phys[i]
    theta, pose = phys[FK.P_TH : FK.P_TH + 3], phys[FK.P_POSE : FK.P_POSE + 3]
    B, C = leg_points(core.params, theta, pose)
    return renderer.frame(
        B, C, pose, path, np.array(trace) if trace else None,
        core.out[i, FK.O_POSE_D : FK.O_POSE_D + 2], text,
    )  # fmt: skip


def _desired_path(core: TrackingCore) -> np.ndarray:
    """(n, 2) desired path over one period (5 s if the trajectory has none) [m]."""
    t = np.linspace(0.0, core.phase_period, 501)
    return core.trajectory.pose(t)[:, :2]
