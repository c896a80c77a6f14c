"""Scripted policies and learned (PPO) agents."""

from agents.policy import LearnedPolicy, load_policy
from agents.sb3_vec_env import RRR3SB3VecEnv, make_sb3_vec_env
from agents.scripted import ScriptedPolicy

__all__ = ["ScriptedPolicy", "load_policy", "LearnedPolicy", "RRR3SB3VecEnv", "make_sb3_vec_env"]
