"""``RRR3Track-v0``: the paper's pulsating-trajectory tracking task as a Gymnasium env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs._conventions import (
    NOT_GIVEN,
    RENDER_SIZE,
    EnvConventions,
    RRR3EnvSpec,
    as_action,
    check_seed,
    env_options,
    renderer_and_path,
    reset_options,
    robot_frame,
)
from rrr3_gym.envs.core import TrackingCore
from rrr3_gym.errors import InvalidInputError, ResetNeededError

__all__ = ["RRR3TrackEnv", "RRR3EnvSpec", "RENDER_SIZE", "HUMAN_FPS"]

HUMAN_FPS = 20.0
"""[frames/s] target rate of the ``"human"`` window: drawing one 480 x 480 frame takes
~40 ms on an idle core (the window showed 21 frames/s when it drew every step), so the
window shows every k-th agent step, k = round(agent rate / HUMAN_FPS) (k = 5 at 100 Hz),
paced to the wall clock; ``metadata["render_fps"]`` of a human-mode env is the rate it
shows (agent rate / k), kept while a frame draws in under 1 / HUMAN_FPS."""


class RRR3TrackEnv(EnvConventions, gym.Env):
    """
    ## Description

    A 3-RRR planar parallel manipulator (three motors at the corners of a triangle, each
    driving a proximal link; distal links close the chain at a triangular platform) tracks
    the pulsating path of the paper, x = 0.6 - 0.1 cos(0.4 pi t), y = 0.3 - 0.1 sin(2 pi t)
    [m] at the constant orientation phi_d = -pi/2 (Eqs. 14-15; the paper gives no phi_d:
    the one that keeps every leg reachable, see the model docs), under the disturbance
    torque 15 sin(t) Nm on each joint (Section 4). The robot is simulated
    exactly (Natural Orthogonal Complement dynamics, Eqs. 5-8; RK4 at `physics_dt` = 1 ms,
    the pose re-solved at every stage, so the closed chain never drifts).

    One registered id per task (`rrr3_gym.TASKS`), each with fixed spaces:

    - `RRR3Track-v0` (`controller=None`): the action is the joint torque.
    - `RRR3TrackPID-v0`, `RRR3TrackAFC-v0`, `RRR3TrackAFCAIL-v0` (`task="pid"`, ...): the
      base controller of the paper (PID, Section 3.1; AFC, Eqs. 9-11; AFCAIL, Eq. 13, see
      `controllers/`) runs at every physics step and the action adds a residual torque. A
      zero action reproduces the base controller exactly (the same loop as
      `rrr3_gym.closed_loop.run_closed_loop`). `controller=` may repeat the id's base;
      another value raises `InvalidInputError`. `RRR3Track-v0` still takes any
      `controller=` (then its spaces are that task's).

    One agent step is `frame_skip` physics steps (default 10, i.e. 100 Hz): `env.dt` is
    that agent step [s] (Gymnasium's convention, as MuJoCo's `timestep * frame_skip`) and
    `env.physics_dt` the integration step [s] (the `dt=` argument). Per physics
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
    joint space (the controllers' convention), actual minus desired in task space.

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
    can act from the observation alone (`agents.scripted`). `env.unwrapped.observation_names`
    names every entry of this task's observation, in order (`"joint_error[0]"`, ...,
    `"orientation_error"`, ...; `name[i]` for the i-th entry of a field, from 0).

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
    (`start="rest"`, the paper's start) or moving at the reference joint rates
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
    | `measured_joint_error` | (3,) wrap(theta_d - measured theta): the controllers' view (= `joint_error` with ideal sensors; Realism) | rad |
    | `torque` | (3,) control torque applied in the last physics step | Nm |
    | `disturbance` | (3,) disturbance torque at `t` (in the measured acceleration) | Nm |
    | `base_torque` | (3,) the base controller's part of `torque` (base controllers only) | Nm |
    | `IN`, `learning` | AFC's estimated inertia (3,) and whether AFCAIL is learning it (`"afc"`, `"afcail"`) | kg m^2, bool |
    | `reward_position`, `reward_orientation`, `reward_effort` | the reward's terms (their sum is the reward) | - |
    | `t` | time since reset | s |
    | `termination_reason` | see Episode End | - |
    | `cost`, `cost_<term>`, `constraint_values`, `constraint_violation` | with `constraints` (the ids of `rrr3_gym.SAFE_TASKS`): the step's cost (the sum of the per-term costs), each term's cost, the worst g <= 0 of each term over the step's physics steps (`env.constraint_names`' order), 1 if any g > 0; with `done_on_violation` a violating step terminates (`termination_reason` `"constraint"`); docs/safety.md | -, the terms' units, 0/1 |

    ## Arguments

    | argument | default | unit | meaning |
    |----------|---------|------|---------|
    | `controller` | `None` | | `None` (torque action), `"pid"`, `"afc"` or `"afcail"`; left out: the id's `task` |
    | `task` | `None` | | the base a per-base id fixes (its registration passes it); `controller=` must then agree |
    | `config` | `None` | | an `EnvConfig` (task, robot, action objects; `rrr3_gym.envs.configs`) or the dict of its fields, instead of the flat keywords below (not both) |
    | `residual_scale` | `None` | Nm | residual torque per action unit (base controllers only); `None`: 10 |
    | `action_scale` | `None` | Nm | torque per action unit (`controller=None` only); `None`: 100 |
    | `frame_skip` | `10` | | physics steps per agent step |
    | `dt` | `0.001` | s | physics step (the paper's 1 ms loop; `env.physics_dt`; `env.dt` is the agent step) |
    | `disturbance` | `"paper"` | Nm | a name of `rrr3_gym.disturbances.NAMES`, a `Disturbance` (a random one, e.g. `"random"` or `HarmonicRange(...)`, is sampled at each reset), or a callable `d(t) -> (3,)` (a pure function of t: it is evaluated ahead in chunks) |
    | `trajectory` | `"paper"` | | a name of `rrr3_gym.trajectories.NAMES` or an object with `pose`, `velocity`, `acceleration(t)` |
    | `params` | `None` | | an `RRR3Params` for the simulated robot, or a dict of its fields (`None`: the paper's) |
    | `start` | `"rest"` | | `"rest"` or `"reference"` (Starting State) |
    | `reward` | `None` | | a `TrackingReward` or a dict of its fields (`None`: the defaults above) |
    | `constraints` | `None` | | a `Constraints` (`rrr3_gym.envs.configs`) or a dict of its fields: torque, joint-speed, singularity and tube limits, `cost` mode, `done_on_violation`, `cost_limit` (`None`: none, no cost keys) |
    | `pid_gains` | `None` | | `controllers.PIDGains` of the base controller (`None`: the paper's) |
    | `afc_config` | `None` | | `controllers.AFCConfig` (the constant IN of `"afc"`) |
    | `afcail_config` | `None` | | `controllers.AFCAILConfig` (learning law of `"afcail"`) |
    | `initial_inertia` | `None` | kg m^2 | IN at the start: `None` (from the config), a (3,) array, or `"random"` (`"afcail"`: uniform in `afcail_config.random_range`, drawn from `np_random` at reset) |
    | `realism` | `"ideal"` | | a preset of `rrr3_gym.realism.PRESETS` (`"ideal"`, `"realistic"`, `"harsh"`) or a `Realism`: sensors, actuators, friction, payload, randomization (Realism) |
    | `sensors` | `None` | SI | a `rrr3_gym.realism.Sensors` (replaces the preset's sensors) or a dict of some of its fields (overrides them): encoder, rate and accelerometer noise, bias, bandwidth, latency |
    | `actuators` | `None` | SI | a `realism.Actuators` or a dict of its fields: torque limit, motor lag, command latency |
    | `friction` | `None` | SI | a `realism.Friction` or a dict of its fields: viscous and smooth Coulomb friction at the motors and passive joints |
    | `payload` | `None` | SI | a `realism.Payload` or a dict of its fields: mass, inertia, offset on the platform, pick-up time |
    | `randomize` | `None` | | per-episode draws at reset: `None` (the preset's), `False` (off), `True` (`realism.TYPICAL_RANDOMIZATION`), a `Randomization` or a dict of its fields |
    | `keep_learned_inertia` | `None` | | learning memory that survives episodes: `True` keeps AFCAIL's learned IN across resets (`reset(options={"reset_learning": True})` forgets it); `None`: `afcail_config.keep_learned_inertia` (False) |
    | `render_mode` | `None` | | `None`, `"rgb_array"` (a frame per agent step, `render_fps` = 1 / dt) or `"human"` (a window showing every k-th step, `render_fps` = 1 / (k dt) ~ `HUMAN_FPS`; `metadata["render_modes"]` lists it only where a display is available) |

    `pid_gains`, `afc_config`, `afcail_config` and `reward` also accept a dict of their
    fields (what `spec.to_json()` stores). Copies (`copy`, `deepcopy`, `pickle`,
    `cloudpickle`) are independent envs that continue bitwise as the original would; a
    copy opens its own figure or window at its first frame.

    Unknown arguments raise `TypeError` (naming this class); bad values raise a `ValueError` that says what is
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

    ## Realism

    With `realism` (or any of its parts) not ideal, every physics step runs the signal
    chain of `rrr3_gym.realism` inside the compiled loop: the joints are *measured*
    (encoder quantization and noise, rate noise, accelerometer noise, bias and low-pass,
    sensing latency; the record of the applied torque AFC feeds back is as old), the
    controller computes from those measurements only (its pose and position error from the
    forward kinematics of the measured angles on the nominal robot), the command (base +
    residual) passes the actuators (command latency, torque limit, motor lag) and the plant
    integrates the applied torque with its friction and payload. The observation is built
    from the measured signals (entries 0-11 and 17-22); the reward, `info`'s errors and the
    termination from the true state; `info["measured_joint_error"]` is
    wrap(theta_d - measured theta) (equal to `joint_error` when ideal) and `info["torque"]`
    the applied torque. With `randomize`, each reset draws the robot (masses, inertias, link
    lengths: the controllers keep the nominal geometry, a calibration error), payload,
    friction, noise levels, latencies and torque limit from `np_random` after the
    scenario's draws (`Randomization.draw` documents the order), then the episode's noise
    key. The noise of a robot is a function of that key and its step only: a vector env's
    robot i equals a single env seeded `seed + i`, bitwise.

    ## Version History

    * v0: initial version; one id per task, `dt` the agent step (`physics_dt` the
      integration step).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(self, controller=NOT_GIVEN, *, task=None, config=None, render_mode=None,
                 **options) -> None:  # fmt: skip
        """Arguments: see the class docstring; ``config`` an
        :class:`~rrr3_gym.envs.configs.EnvConfig` (or the dict of its fields), or ``options``
        the flat keyword arguments that :meth:`EnvConfig.from_kwargs` maps to one."""
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InvalidInputError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        config = env_options("RRR3TrackEnv", ("render_mode",), controller, task, options, config)
        self.core = TrackingCore(1, config, parallel=False)
        core = self.core
        self.controller = core.controller
        self.task = task
        self.frame_skip = core.frame_skip
        self.physics_dt = core.dt
        self.dt = core.frame_skip * core.dt  # Gymnasium's convention: the agent's step
        self.params = core.params
        self.render_mode = render_mode
        # every k-th agent step in a window; k = 1 (every step) for rgb_array frames
        self._human_stride = max(1, round(1.0 / (self.dt * HUMAN_FPS)))
        stride = self._human_stride if render_mode == "human" else 1
        self.metadata = {
            **self.metadata,
            "render_modes": _render_modes(self.metadata["render_modes"]),
            "render_fps": 1.0 / (stride * self.dt),
        }
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (core.obs_size,), np.float64)
        self.observation_names: tuple[str, ...] = FK.observation_names(core.obs_fields)
        """One name per observation entry (``name`` or ``name[i]``; the class docstring's table)."""
        self.constraints = core.constraints
        self.constraint_names: tuple[str, ...] = core.constraint_names
        """The constraint terms that are on, in the order of ``info["constraint_values"]``."""
        self._action = np.zeros((1, 3))
        self._mask = np.ones(1, dtype=bool)
        self._done = True
        self._trace: list = []
        self._renderer = None
        self._window = None
        if render_mode == "human":
            self._open_window()  # now, so that a missing display fails at construction

    @property
    def _obs(self) -> np.ndarray:
        # read through the core at every use: a view bound once would be detached from the
        # core by a copy or a pickle (the copy would return stale values)
        return self.core.obs[0]

    @property
    def _out(self) -> np.ndarray:
        return self.core.out[0]

    def _open_window(self) -> None:
        from rrr3_gym.rendering import HumanWindow

        self._window = HumanWindow(
            self.spec.id if self.spec is not None else "RRR3TrackEnv",
            fps=self.metadata["render_fps"],
        )

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=check_seed("seed", seed))
        reset_learning = reset_options(options)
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
        a = as_action("action", action, "Box(-1, 1, (3,))")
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
            steps = self.core.istate[0, FK.I_STEP] // self.frame_skip
            if self.render_mode == "human" and (terminated or steps % self._human_stride == 0):
                self.render()
        # truncation is the registration's TimeLimit's job
        return self._obs.copy(), float(out[FK.O_REWARD]), terminated, False, self._info()

    def _info(self) -> dict:
        out = self._out
        core = self.core
        info = {
            k: float(out[o]) if m == 1 else out[o : o + m].copy() for k, o, m in core.info_fields
        }
        info["t"] = float(core.istate[0, FK.I_STEP]) * self.physics_dt
        info["termination_reason"] = core.termination_reason(0)
        if core.has_inertia:
            info["IN"] = core.inertia[0].copy()
            info["learning"] = bool(core.learning[0])
        if core.constraints.active:
            info.update(core.cost_info(0))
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
            if self._window is None:  # a copy, or after close(): a window of its own
                self._open_window()
            self._window.show(frame)
            return None
        return frame

    def _frame(self) -> np.ndarray:
        if self._renderer is None:
            self._renderer, self._path = renderer_and_path(self.core)
        out = self._out
        text = (
            f"t = {self.core.time[0]:5.2f} s\n"
            f"e_p = {1e3 * out[FK.O_POSITION_ERROR]:6.2f} mm\n"
            f"e_phi = {out[FK.O_ORIENTATION_ERROR]:+.4f} rad"
        )
        return robot_frame(self.core, self._renderer, self._path, 0, self._trace, text)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            self._window.close()
            self._window = None


def _render_modes(declared) -> list:
    """The declared render modes this machine can show: ``"human"`` only with a display
    (so that checkers, e.g. Gymnasium's ``check_env``, skip it on a headless machine)."""
    from rrr3_gym.rendering import display_available

    return [m for m in declared if m != "human" or display_available()]
