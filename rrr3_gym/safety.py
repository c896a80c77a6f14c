"""Safe-RL conventions: the two wrappers between Gymnasium's 5-tuple step with the cost in
``info["cost"]`` (what every rrr3_gym env with constraints returns) and Safety-Gymnasium's
6-tuple ``(obs, reward, cost, terminated, truncated, info)``, behaving as Safety-Gymnasium's
pair (``safety_gymnasium.wrappers.Gymnasium2SafetyGymnasium`` /
``SafetyGymnasium2Gymnasium``), errors included, without depending on it.

```python
env = Gymnasium2SafetyGymnasium(gym.make("RRR3TrackAFCAILSafe-v0"))
obs, reward, cost, terminated, truncated, info = env.step(action)
```

The constraints themselves: :class:`rrr3_gym.envs.configs.Constraints`; the terms:
:mod:`rrr3_gym.envs.terms`; the registered safe ids: :data:`rrr3_gym.SAFE_TASKS`.
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium import logger

__all__ = ["Gymnasium2SafetyGymnasium", "SafetyGymnasium2Gymnasium"]


class Gymnasium2SafetyGymnasium(gym.Wrapper):
    """A Gymnasium env whose ``info`` carries ``"cost"`` as a Safety-Gymnasium env: ``step``
    returns ``(obs, reward, cost, terminated, truncated, info)`` with ``cost =
    info["cost"]``. An env without ``info["cost"]`` (e.g. an id without constraints)
    raises ValueError at its first step."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        try:
            cost = info["cost"]
        except KeyError as ex:
            raise ValueError(
                "The info dict does not contain a cost which is required by Safety-Gymnasium "
                "(make the env with constraints, e.g. an id of rrr3_gym.SAFE_TASKS)."
            ) from ex
        return obs, reward, cost, terminated, truncated, info


class SafetyGymnasium2Gymnasium(gym.Wrapper):
    """A Safety-Gymnasium env (6-tuple step) as a Gymnasium env: ``step`` returns
    ``(obs, reward, terminated, truncated, info)`` with the cost put into ``info["cost"]``
    (a warning if ``info`` already has one: it is overwritten)."""

    def step(self, action):
        obs, reward, cost, terminated, truncated, info = super().step(action)
        if "cost" in info:
            logger.warn(
                "The info dict already contains a cost. Overwriting it may cause unexpected "
                "behavior."
            )
        info["cost"] = cost
        return obs, reward, terminated, truncated, info
