"""controllers.ctc_afc: on the exact model its estimate converges to the disturbance the
plant receives, and it tracks the paper's task far better than CTC alone (which has no
integral action)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.evaluation import ZeroResidualPolicy, evaluate
from controllers.ctc_afc import CTCAFC, CTCAFCConfig
from rrr3_gym import RRR3Params
from rrr3_gym.envs.vector import RRR3TrackVectorEnv
from rrr3_gym.errors import InvalidInputError, InvalidParameterError


def test_the_estimate_is_the_disturbance_and_the_error_falls():
    law = CTCAFC(CTCAFCConfig(natural_frequency=40.0, filter_frequency=100.0),
                 nominal=RRR3Params())  # fmt: skip
    env = RRR3TrackVectorEnv(1, controller=law)
    env.reset(seed=0)
    for _ in range(200):  # 2 s
        env.step(np.zeros((1, 3)))
    t = env.core.time[0]
    estimate = law.diagnostics()["estimated_disturbance"]
    # the paper's 15 sin(t) Nm on each joint, one sample and the filter's 10 ms late
    np.testing.assert_allclose(estimate, 15.0 * np.sin(t) * np.ones(3), atol=0.3)
    ours = evaluate(ZeroResidualPolicy(), {"controller": law}, n_episodes=1).summary()
    ctc = evaluate(ZeroResidualPolicy(), {"controller": "ctc"}, n_episodes=1).summary()
    afc = evaluate(ZeroResidualPolicy(), {"controller": "afc"}, n_episodes=1).summary()
    # CTC alone: 1.94 mm, 75 mrad of orientation error; AFC 1.69 mm
    assert ours["rms_position_error_mm_mean"] < 0.5 * afc["rms_position_error_mm_mean"]
    assert ours["rms_orientation_error_rad_mean"] < 0.05 * ctc["rms_orientation_error_rad_mean"]
    assert ours["reward_mean"] > max(ctc["reward_mean"], afc["reward_mean"])


def test_bad_configuration_and_call():
    with pytest.raises(InvalidParameterError, match="filter_frequency must be finite"):
        CTCAFCConfig(filter_frequency=0.0)
    with pytest.raises(InvalidParameterError, match="config must be a CTCAFCConfig"):
        CTCAFC(config="fast")
    with pytest.raises(InvalidInputError, match="pass the measured platform pose"):
        CTCAFC()(0.0, *([np.zeros(3)] * 7))
