"""Scripted policies and learned (PPO) agents."""
