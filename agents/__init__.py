"""Scripted policies and learned (PPO, SAC, TD3) agents: the learning stack of rrr3-gym.

Needs the ``rl`` extra (stable-baselines3, torch, tensorboard; the leaderboard's statistics,
rl-zoo3 and videos need the ``tools`` extra); the simulator, the controllers and the env
(``rrr3_gym``, ``controllers``) do not.
"""

try:
    import stable_baselines3  # noqa: F401
    import torch  # noqa: F401
except ImportError as exc:  # ModuleNotFoundError included
    raise ImportError(
        f"agents needs the learning stack, which is not installed ({exc}): install the 'rl' "
        "extra, e.g. pip install -c constraints.txt -e '.[rl]' in a checkout, or "
        "pip install 'rrr3-gym[rl]'"
    ) from exc

from agents.policy import LearnedPolicy, load_policy, pretrained  # noqa: E402
from agents.sb3_vec_env import RRR3SB3VecEnv, make_sb3_vec_env  # noqa: E402
from agents.scripted import ScriptedPolicy  # noqa: E402

__all__ = [
    "ScriptedPolicy",
    "load_policy",
    "pretrained",
    "LearnedPolicy",
    "RRR3SB3VecEnv",
    "make_sb3_vec_env",
]
