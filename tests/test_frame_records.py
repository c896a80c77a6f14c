"""The frame kernel's records (rrr3_gym.envs._frame_layout): the plain tuples the env passes
are in the order of each named record's fields, and ``ecfg`` is packed by name."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import rrr3_gym  # noqa: F401  (registers the ids)
from rrr3_gym.envs import _frame_kernel as FK
from rrr3_gym.envs import _frame_layout as FL
from rrr3_gym.envs.configs import TrackingReward


def _captured_args(monkeypatch, env_id, **kwargs):
    """The arguments of the env's first frame_batch call (recorded, then run as usual)."""
    calls = []
    real = FK.frame_batch

    def recording(*args):
        calls.append(args)
        return real(*args)

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    monkeypatch.setattr(FK, "frame_batch", recording)
    env.step(np.zeros(3))
    assert calls, "the env did not call frame_batch"
    return env.unwrapped.core, calls[0]


def test_the_env_passes_each_record_in_its_fields_order(monkeypatch):
    core, args = _captured_args(monkeypatch, "RRR3TrackAFCAIL-v0", realism="realistic")
    assert len(args) == len(FL.RECORDS)
    plant, law, task, state, chain, io = (
        cls(*rec) for cls, rec in zip(FL.RECORDS, args, strict=True)
    )
    assert plant.pk is core.plant.pk and plant.pk_all is core.plant.pk_all
    assert plant.X is core.plant.X
    assert law.law is core.law_binding.kernel_law and law.ccfg is core.law_binding.ccfg
    assert law.ctrl is core.ctrl
    assert task.ecfg is core.ecfg and task.ref is core.ref and task.dist is core.dist
    assert state.phys is core.phys and state.istate is core.istate
    assert chain.scfg is core.signal.cfg and chain.sst is core.signal.state
    assert io.obs is core.obs and io.out is core.out and io.flags is core.flags
    assert io.due is core._due and io.active.dtype == np.bool_ and io.action.shape == (1, 3)


def test_ecfg_holds_the_reward_by_its_field_names():
    reward = TrackingReward(
        position_weight=0.3, orientation_weight=0.6, effort_weight=0.05,
        position_scale=0.02, orientation_scale=0.04, torque_scale=80.0,
    )  # fmt: skip
    core = gym.make("RRR3TrackAFCAIL-v0", reward=reward, frame_skip=7).unwrapped.core
    for offset, name in FL.ECFG_REWARD:
        assert core.ecfg[offset] == getattr(reward, name), name
    assert {name for _, name in FL.ECFG_REWARD} == set(reward.__dataclass_fields__)
    assert core.ecfg[FL.E_FS] == 7.0 and core.ecfg[FL.E_DT] == 1e-3
    # AFCAIL's observation entries follow the base ones: E_OBS_MAP + 2 per entry
    count = int(core.ecfg[FL.E_OBS_COUNT])
    assert count == core.obs_size - FL.OBS_BASE_SIZE > 0
    assert core.ecfg.shape == (FL.E_OBS_MAP + 2 * count,)
