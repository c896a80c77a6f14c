"""rrr3_gym: an exact closed-chain 3-RRR planar parallel manipulator.

Physical parameters, kinematics, Natural Orthogonal Complement dynamics, a fast batched
simulator, and (on import) the ``RRR3Track-v0`` Gymnasium environment.
"""

from rrr3_gym.errors import (
    AssemblyModeError,
    DivergenceError,
    InvalidInputError,
    InvalidParameterError,
    PhysicsError,
    ResetNeededError,
    RRR3Error,
    SingularityError,
    UnreachablePoseError,
)
from rrr3_gym.params import RRR3Params

__all__ = [
    "RRR3Params",
    "RRR3Error",
    "InvalidParameterError",
    "InvalidInputError",
    "ResetNeededError",
    "PhysicsError",
    "UnreachablePoseError",
    "SingularityError",
    "AssemblyModeError",
    "DivergenceError",
]
__version__ = "0.1.0"


TASKS: dict = {}
"""Registered gym id of each task: the torque action (``None``: ``RRR3Track-v0``) and a
residual on each registered base controller (``"afcail"`` -> ``RRR3TrackAFCAIL-v0``),
generated from :mod:`controllers.registry` (a law registered later gets its id then). Each
id has fixed spaces: a per-base id passes ``task=<base>`` to the env, which then runs that
controller (``controller=`` may repeat it; another value is an error). ``RRR3Track-v0``
still takes any ``controller=`` (compatibility; its spaces then follow)."""

REALISTIC_TASKS: dict = {}
"""Registered gym id of each task's realistic form, generated with :data:`TASKS`:
``RRR3TrackRealistic-v0`` (torque action) and ``RRR3Track<NAME>Realistic-v0`` per base, each
the task with ``realism="realistic"`` and ``randomize=True`` (per-episode draws,
:data:`rrr3_gym.realism.TYPICAL_RANDOMIZATION`) plus :data:`REALISTIC_OPTIONS`."""

REALISTIC_OPTIONS: dict = {
    # Empty by decision: the realistic preset's accelerometer already low-passes at 200 Hz
    # (realism.PRESETS), so AFC / AFCAIL run there without their own filter
    # (AFCConfig.accel_cutoff); a user adds it with afc_config={"accel_cutoff": f}.
}
"""Extra ``gym.make`` kwargs of a base's realistic id (base name -> dict of kwargs)."""

REWARD_THRESHOLD = 462.73
"""``spec.reward_threshold`` of every id: the best return of the paper's controllers over
one default episode (500 steps, seed 0, the paper's disturbance), here AFC's 462.7261
(AFCAIL 458.9119, PID 120.2116; zero residual on each base id). The reward is the same in
every mode, so one number serves every id: an agent above it beats every controller of the
paper. Recomputed by ``tests/test_conformance.py``."""


SAFE_BASE = "afcail"
"""The base controller of the safe tasks (the paper's law; the shipped residuals run on it)."""

SAFE_CONSTRAINTS_KWARGS: dict = dict(
    torque_limit=80.0,  # [Nm] the weakest realistic motor's clip (randomized 80-120 Nm)
    # [rad/s] below the path's own need, ~1.65 (AFCAIL's ideal peak): tracking and safety
    # conflict, so the budget binds (the earlier 1.75 never did: reward and cost aligned)
    joint_speed_limit=1.55,
    parallel_margin=0.5,  # [-] sigma_min / sigma_max of the parallel Jacobian (path: >= 0.537)
    serial_margin=0.8,  # [rad] the passive elbows' distance from 0 and pi (path: >= 0.91)
    tracking_tube=6.0,  # [mm]
    cost_limit=25.0,  # [cost per episode] Safety-Gymnasium's common default
)
"""The constraints of :data:`SAFE_TASKS` (``Constraints`` fields; docs/safety.md gives the
measured episode costs of every classical law and shipped residual behind each limit: none
alone keeps the budget; a law behind :class:`rrr3_gym.safety.SafetyFilter` does)."""


SAFE_TASKS: tuple = ("RRR3TrackAFCAILSafe-v0", "RRR3TrackAFCAILSafeRealistic-v0")
"""The registered safe ids: the AFCAIL residual task, ideal and realistic (the realistic
id's kwargs plus the constraints), with :data:`SAFE_CONSTRAINTS_KWARGS`; their ``info`` has
``cost``, ``cost_<term>``, ``constraint_values`` and ``constraint_violation`` at every step
(reset included)."""


def task_id(controller: str | None, realistic: bool = False) -> str:
    """The gym id of ``controller``'s task: ``RRR3Track<NAME>-v0`` (``RRR3Track-v0`` for
    None); ``realistic``: ``RRR3Track<NAME>Realistic-v0`` (``RRR3TrackRealistic-v0``)."""
    name = "" if controller is None else controller.upper()
    return f"RRR3Track{name}{'Realistic' if realistic else ''}-v0"


def task_of(env_id, name: str = "env_id") -> tuple[str | None, dict]:
    """``(base, options)`` of a registered rrr3_gym task id: its base controller (``None``:
    the torque action) and its other ``gym.make`` options, so that
    ``gym.make("RRR3Track-v0", controller=base, **options)`` makes that task (a per-base
    id names its controller as ``task``). InvalidInputError naming ``name`` otherwise."""
    import gymnasium as gym

    try:
        if not isinstance(env_id, str):
            raise gym.error.Error(env_id)
        spec = gym.spec(env_id)  # also "module:id"
    except gym.error.Error as exc:
        raise InvalidInputError(
            f"{name} must be a registered task id (e.g. {list(TASKS.values())}), got {env_id!r}"
        ) from exc
    if not str(spec.entry_point).startswith("rrr3_gym."):
        raise InvalidInputError(f"{name} must be an rrr3_gym task, got {env_id!r}")
    options = dict(spec.kwargs)
    base = options.pop("task", None)
    return options.pop("controller", base), options


def _register_task(controller: str | None) -> None:
    """Register ``controller``'s ids (:data:`TASKS`, :data:`REALISTIC_TASKS`), each with its
    native batched form for ``gym.make_vec``."""
    from gymnasium.envs.registration import registry

    base = {} if controller is None else {"task": controller}
    realistic = {**base, "realism": "realistic", "randomize": True,
                 **REALISTIC_OPTIONS.get(controller, {})}  # fmt: skip
    for table, env_id, kwargs in (
        (TASKS, task_id(controller), base),
        (REALISTIC_TASKS, task_id(controller, realistic=True), realistic),
    ):
        table[controller] = env_id
        if env_id not in registry:  # importlib.reload must not warn about re-registration
            _register_id(env_id, kwargs)
    if controller == SAFE_BASE:
        for env_id, kwargs in zip(SAFE_TASKS, (base, realistic), strict=True):
            if env_id not in registry:
                _register_id(env_id, {**kwargs, "constraints": dict(SAFE_CONSTRAINTS_KWARGS)})


def _register_id(env_id: str, kwargs: dict) -> None:
    from gymnasium.envs.registration import register

    register(
        id=env_id,
        entry_point="rrr3_gym.envs.rrr3_track:RRR3TrackEnv",
        vector_entry_point="rrr3_gym.envs.vector:RRR3TrackVectorEnv",
        # one 5 s period of the paper's path at frame_skip = 10, dt = 1 ms
        max_episode_steps=500,
        # the env enforces reset-before-step itself, raising ResetNeededError (a
        # ValueError and a gymnasium ResetNeeded) instead of the wrapper's plain ResetNeeded
        order_enforce=False,
        reward_threshold=REWARD_THRESHOLD,
        kwargs=kwargs,
    )


def _register_envs() -> None:
    """One id per task: the torque action, then every registered law (now and later)."""
    from controllers import registry

    _register_task(None)
    registry.on_register(_register_task)


# Last, so that every name _register_task uses exists. controllers (imported here) imports
# rrr3_gym's submodules (_kernels, ...) while this module is half loaded; that holds because
# no module of controllers or rrr3_gym takes a name of this __init__ at import, only
# submodules (tests/test_import_order.py checks both, and each import order). Registering
# lazily instead would leave gym.make("RRR3Track-v0") without its id after import rrr3_gym.
_register_envs()
