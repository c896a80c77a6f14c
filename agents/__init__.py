"""Scripted policies and learned (PPO) agents."""

from agents.scripted import ScriptedPolicy

__all__ = ["ScriptedPolicy"]
