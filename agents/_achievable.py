"""The achievable reference of :mod:`agents.headroom` (its module docstring defines it):
CTC + AFC on each episode's true model, its gains selected on episodes of their own
(:mod:`agents.headroom` imports every name from here: use it from there)."""

from __future__ import annotations

import numpy as np

from agents._perfect_tracker import _config
from agents.evaluation import ZeroResidualPolicy, evaluate
from rrr3_gym._validate import is_int
from rrr3_gym.envs.configs import ActionConfig, EnvConfig
from rrr3_gym.errors import InvalidInputError

ACHIEVABLE_GAINS = ((20.0, 100.0), (40.0, 100.0), (80.0, 100.0), (120.0, 100.0), (80.0, 30.0),
                    (80.0, 300.0))  # fmt: skip
"""(omega_n, omega_f) [rad/s] of :class:`controllers.ctc_afc.CTCAFCConfig` among which
:func:`select_achievable` picks the achievable reference's gains: CTC's error bandwidth
from its default 20 rad/s up to where the sensor noise in the torque costs more effort than
the tracking gains (on the realistic robot the return peaks at 40-120 rad/s), and the
estimate's filter a decade either side of 100 rad/s."""

SELECTION_SEED, SELECTION_EPISODES = 500, 5
"""Episodes (seeds 500-504) on which :func:`select_achievable` picks the gains."""


def true_model(nominal, plant, episode):
    """The model the achievable reference runs on: ``nominal``'s geometry with the drawn
    ``plant``'s masses and inertias, the payload (an :class:`rrr3_gym.realism.Realism`
    ``episode``'s, carried from t = 0 at the platform centre) added to the platform's."""
    masses, inertias = np.array(plant.masses, dtype=float), np.array(plant.inertias, dtype=float)
    pl = episode.payload
    if pl.at <= 0.0 and not np.any(pl.offset):
        masses[6] += pl.mass
        inertias[6] += pl.inertia
    return nominal.replace(masses=masses, inertias=inertias)


def achievable_run(config: EnvConfig, gains=(40.0, 100.0), *, n_episodes: int = 10,
                   seed: int = 1000) -> dict:  # fmt: skip
    """The achievable reference (:mod:`agents.headroom`) in ``RRR3Track-v0`` configured by
    ``config`` (an :class:`~rrr3_gym.envs.configs.EnvConfig`; its action is replaced by the
    reference's), episode i seeded ``seed + i`` (the robot and
    disturbance :func:`agents.evaluation.evaluate` draws for that episode), with ``gains``
    ``(omega_n, omega_f)`` [rad/s]. Returns ``return`` (mean), ``returns``,
    ``rms_position_error_mm`` (mean) and ``failures``."""
    from controllers.ctc_afc import CTCAFC, CTCAFCConfig
    from rrr3_gym.envs.vector import RRR3TrackVectorEnv

    if not is_int(n_episodes) or n_episodes < 1:
        raise InvalidInputError(f"n_episodes must be a positive int, got {n_episodes!r}")
    config = _config(config)
    # the same draws as the evaluation's robots (no law here draws anything)
    probe = RRR3TrackVectorEnv(n_episodes, config=config.replace(action=ActionConfig()))
    probe.reset(seed=seed)
    core = probe.core
    models = [true_model(core.params, p, ep)
              for p, ep in zip(core.episode_params, core.episode_realism)]  # fmt: skip
    probe.close()
    gains_config = CTCAFCConfig(natural_frequency=gains[0], filter_frequency=gains[1])
    rows = []
    for i, model in enumerate(models):
        law = CTCAFC(gains_config, nominal=model)
        result = evaluate(ZeroResidualPolicy(), config.replace(action=ActionConfig(controller=law)),
                          n_episodes=1, seed=seed + i)  # fmt: skip
        rows.append(_score(result))
    returns = [r["return"] for r in rows]
    return {
        "return": float(np.mean(returns)),
        "returns": returns,
        "rms_position_error_mm": float(np.mean([r["rms_position_error_mm"] for r in rows])),
        "failures": int(sum(r["failures"] for r in rows)),
        "n_episodes": n_episodes,
        "gains": list(gains),
    }


def select_achievable(config: EnvConfig, candidates=ACHIEVABLE_GAINS, *,
                      n_episodes: int = SELECTION_EPISODES, seed: int = SELECTION_SEED) -> dict:  # fmt: skip
    """The gains of ``candidates`` with the highest mean return (no failure) over the
    selection episodes in ``config`` (:func:`achievable_run`): ``{"gains", "table": [{gains,
    return, rms_position_error_mm, failures}]}``."""
    table = [achievable_run(config, g, n_episodes=n_episodes, seed=seed) for g in candidates]
    clean = [r for r in table if r["failures"] == 0] or table
    best = max(clean, key=lambda r: r["return"])
    return {"gains": best["gains"], "seed": seed, "n_episodes": n_episodes,
            "table": [{k: r[k] for k in ("gains", "return", "rms_position_error_mm", "failures")}
                      for r in table]}  # fmt: skip


def _score(result) -> dict:
    """An evaluation (:func:`agents.evaluation.evaluate`) as a row of the headroom's tables:
    the mean and spread of the return, the mean RMS position error [mm], the failures."""
    s = result.summary()
    return {
        "return": s["reward_mean"],
        "return_std": s["reward_std"],
        "rms_position_error_mm": s["rms_position_error_mm_mean"],
        "failures": s["failures"],
        "n_episodes": s["n_episodes"],
    }
