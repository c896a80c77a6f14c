"""The leaderboard's scenario suite and its reference baseline (:mod:`agents.leaderboard`
imports every name from here: use it from there)."""

from __future__ import annotations

from dataclasses import fields

from rrr3_gym.disturbances import HELD_OUT
from rrr3_gym.envs.configs import ActionConfig, EnvConfig, RobotConfig
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.realism import HARSH_RANDOMIZATION

# as a dict of its fields (the scenario's kwargs go into leaderboard.json's meta as they are)
_HARSH_RANDOMIZATION = {
    f.name: getattr(HARSH_RANDOMIZATION, f.name) for f in fields(HARSH_RANDOMIZATION)
}

SCENARIOS: dict[str, dict] = {
    "paper": {"disturbance": "paper"},
    **{name: {"disturbance": name} for name in HELD_OUT},
    "random": {"disturbance": "random"},
    # the paper's disturbance on a realistic robot drawn per episode: exactly the options of
    # the realistic ids (rrr3_gym.REALISTIC_TASKS), so a policy trained there is scored in
    # its own task, and one trained on the ideal task is scored on the robot it would meet
    "realistic": {"disturbance": "paper", "realism": "realistic", "randomize": True},
    "harsh": {"disturbance": "paper", "realism": "harsh", "randomize": _HARSH_RANDOMIZATION},
}
"""Scenario name -> its ``gym.make`` keyword arguments: the disturbance, and the realism of
a robot scenario (:func:`scenario_config` lays them over each policy's task)."""

DEFAULT_SUITE = ("paper", *HELD_OUT, "random", "realistic", "harsh")
"""The scenarios of ``scripts/leaderboard.py`` by default."""


def scenario_config(config: EnvConfig, scenario: str) -> EnvConfig:
    """The configuration of a policy whose task is ``config`` in ``scenario``: its task with
    the scenario's disturbance; a scenario that sets a ``realism`` puts the policy's nominal
    robot (``params``) under that realism alone, so a realistic task in ``"realistic"`` is
    exactly itself and one in ``"harsh"`` is on the harsh robot only (no part of its own
    realism carried over); the disturbance scenarios keep the task's robot (a realistic
    policy is scored on its realistic robot under each disturbance). The action is the
    policy's."""
    if scenario not in SCENARIOS:
        raise InvalidInputError(f"scenario must be one of {list(SCENARIOS)}, got {scenario!r}")
    if not isinstance(config, EnvConfig):
        raise InvalidInputError(f"config must be an EnvConfig, got {type(config).__name__}")
    kwargs = SCENARIOS[scenario]
    own = EnvConfig.from_kwargs(**kwargs)  # the scenario's parts as objects
    robot = config.robot
    if "realism" in kwargs:
        robot = RobotConfig(params=config.robot.params, realism=own.robot.realism)
    return config.replace(task=config.task.replace(disturbance=own.task.disturbance), robot=robot)


REFERENCE = "afcail"
"""The baseline of the normalized scores and of the time-to-threshold."""


def _reference_task(config: EnvConfig) -> EnvConfig:
    """``config``'s task acted in by :data:`REFERENCE` alone (a zero residual: the policy's
    action replaced whole)."""
    return config.replace(action=ActionConfig(controller=REFERENCE))
