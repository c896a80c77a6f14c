"""The leaderboard's statistics (Agarwal et al. 2021, the ``rliable`` library): the IQM, its
stratified-bootstrap intervals, the probability of improvement and the time to threshold
(:mod:`agents.leaderboard` imports every name from here: use it from there)."""

from __future__ import annotations

import math

import numpy as np
import scipy.stats

from rrr3_gym.errors import InvalidInputError


def iqm(values) -> float:
    """Interquartile mean: ``scipy.stats.trim_mean(values, 0.25)`` over all entries (rliable's
    ``aggregate_iqm``); infinite entries are allowed (they sort last)."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0:
        return math.nan
    with np.errstate(invalid="ignore"):
        return float(scipy.stats.trim_mean(values, 0.25))


def _quiet(func, *args, **kwargs):
    """rliable through arch's bootstrap, without arch's FutureWarning on ``random_state``
    (rliable passes a RandomState, which is what makes the intervals reproducible)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return func(*args, **kwargs)


def interval_estimates(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0,
                       ) -> dict[str, dict]:  # fmt: skip
    """``{name: {"iqm", "ci": [low, high]}}`` of ``{name: (runs, scenarios) scores}``: the IQM
    over runs and scenarios, and its 95 % stratified-bootstrap percentile interval (rliable:
    ``reps`` resamplings of the runs within each scenario)."""
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError as exc:
        raise ImportError(f"the leaderboard's intervals need rliable ({exc}): install the "
                          "'tools' extra, pip install -c constraints.txt -e '.[tools]'") from exc  # fmt: skip

    scores = {k: np.atleast_2d(np.asarray(v, dtype=float)) for k, v in scores.items()}
    for name, s in scores.items():
        if s.ndim != 2 or s.shape[0] < 1 or not np.all(np.isfinite(s)):
            raise InvalidInputError(f"scores[{name!r}] must be a finite (runs, scenarios) "
                                    f"array, got {s!r}")  # fmt: skip
    if all(s.shape[0] == 1 for s in scores.values()):
        # one run (a deterministic baseline): every resampling is that run, so the interval
        # is the point; rliable would spend ~1 s per 2000 resamplings to say so
        point = {k: float(metrics.aggregate_iqm(s)) for k, s in scores.items()}
        return {k: {"iqm": v, "ci": [v, v]} for k, v in point.items()}
    point, ci = _quiet(
        rly.get_interval_estimates,
        scores,
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        reps=reps,
        random_state=np.random.RandomState(seed),
    )
    return {k: {"iqm": float(point[k][0]), "ci": [float(ci[k][0, 0]), float(ci[k][1, 0])]}
            for k in scores}  # fmt: skip


def curve_estimates(scores: np.ndarray, reps: int) -> dict:
    """The IQM over runs at each evaluation of ``scores`` (runs, evaluations) and its 95 %
    bootstrap interval (rliable, ``reps`` resamplings, seed 0): ``{"iqm", "ci_low",
    "ci_high"}``, each a list over the evaluations."""
    from rliable import library as rly
    from rliable import metrics

    point, ci = _quiet(
        rly.get_interval_estimates,
        {"c": scores},
        lambda s: np.array([metrics.aggregate_iqm(s[:, t]) for t in range(s.shape[1])]),
        reps=reps,
        random_state=np.random.RandomState(0),
    )
    return {"iqm": point["c"].tolist(), "ci_low": ci["c"][0].tolist(),
            "ci_high": ci["c"][1].tolist()}  # fmt: skip


def time_to_threshold(curve: dict, threshold_mm: float) -> dict:
    """The first evaluation of a run's log ``curve`` (``timesteps``, ``rms_position_error_mm``
    (evals, episodes), ``wall_seconds``) whose mean RMS error is <= ``threshold_mm``:
    ``{"steps", "wall_seconds"}`` (``inf`` both if never)."""
    rms = np.mean(np.asarray(curve["rms_position_error_mm"], dtype=float), axis=1)
    hit = np.flatnonzero(rms <= threshold_mm)
    if hit.size == 0:
        return {"steps": math.inf, "wall_seconds": math.inf}
    i = int(hit[0])
    return {"steps": float(curve["timesteps"][i]), "wall_seconds": float(curve["wall_seconds"][i])}


def probability_of_improvement(scores: dict[str, np.ndarray], name: str, others, *,
                               reps: int = 2000, seed: int = 0) -> dict:  # fmt: skip
    """rliable's probability of improvement P(X > Y) of policy ``name`` over each of
    ``others`` on the normalized scores ``{policy: (runs, scenarios)}`` (per scenario the
    Mann-Whitney probability that a run of X scores above a run of Y, ties counting half,
    averaged over the scenarios), with its 95 % stratified-bootstrap interval:
    ``{other: {"point", "ci": [low, high]}}``."""
    from rliable import library as rly
    from rliable import metrics

    pairs = {other: [scores[name], scores[other]] for other in others if other != name}
    if not pairs:
        return {}
    point, ci = _quiet(rly.get_interval_estimates, pairs, metrics.probability_of_improvement,
                       reps=reps, random_state=np.random.RandomState(seed))  # fmt: skip
    return {k: {"point": float(np.ravel(point[k])[0]),
                "ci": [float(np.ravel(ci[k])[0]), float(np.ravel(ci[k])[1])]} for k in pairs}  # fmt: skip
