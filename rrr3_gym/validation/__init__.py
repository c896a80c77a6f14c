"""Outside checks of the physics: the same robot in an independent engine.

:mod:`rrr3_gym.validation.mujoco_model` builds the 3-RRR as a MuJoCo model and
:mod:`rrr3_gym.validation.agreement` runs and compares it (MuJoCo is a test/benchmark
extra, imported only by those two modules, so ``import rrr3_gym.validation`` works
without it).
"""

__all__: list[str] = []
