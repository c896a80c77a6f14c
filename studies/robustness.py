"""The robustness study of the reproduction: every
registered law and the shipped residual policy on the paper's scenario (5 s, paper path,
15 sin t Nm on each joint, start at rest) under one realism factor at a time, and under the
``"realistic"`` and ``"harsh"`` presets.

A module of its own rather than a part of :mod:`studies.reproduction`: that module is the
paper's cases and claims on the ideal robot (its ``claims.json`` is hashed by the tests);
this one is an added study with its own optional dependency (the residual policy needs the
``rl`` extra, :mod:`agents`) and its own output (``robustness.json``).

The cells (:data:`FACTORS`; the first level of each factor is the ideal robot):

- ``torque_limit``: ``Actuators.torque_limit`` inf / 100 / 50 / 30 Nm on each motor;
- ``sensing_latency``: ``Sensors.latency`` 0 / 1 / 2 / 5 ms;
- ``actuation_latency``: ``Actuators.latency`` (the command's) 0 / 1 / 2 / 5 ms;
- ``accel_noise``: ``Sensors.accel_noise`` sigma 0 / 1 / 5 / 20 rad/s^2 (white, no filter);
- ``friction``: 0 / nominal / 2x, nominal = the ``"realistic"`` preset's
  :class:`~rrr3_gym.realism.Friction` (motors 0.05 Nm s/rad + 0.5 Nm Coulomb, passive
  joints 0.001 Nm s/rad + 0.01 Nm); 2x doubles its four coefficients (not the smoothing
  ``velocity_scale``);
- ``payload``: 0 / +1 / +3 kg, a point mass at the platform's centre from the start;
- ``preset``: ``"ideal"``, ``"realistic"``, ``"harsh"`` as the presets define them, and
  ``"realistic+rand"``: ``"realistic"`` with its per-episode randomization
  (``randomize=True``: :data:`rrr3_gym.realism.TYPICAL_RANDOMIZATION`, the setting of
  ``RRR3TrackRealistic-v0``: masses, inertias, link lengths against the nominal
  reference, payload 0-1 kg, friction, noise levels, 0-2 ms latencies, 80-120 Nm limit).
  Each runs :data:`N_EPISODES` episodes seeded ``SEED + i`` (the noise differs per seed; with
  ``+rand`` the robot too); a cell gives the mean and the standard deviation (ddof 0) over
  the episodes that completed. (``"ideal"`` draws nothing: one episode.) No ``"harsh"``
  with randomization: ``TYPICAL_RANDOMIZATION``'s ranges are absolute, so its torque limit
  and latencies would replace the harsh ones (50 Nm, 3 / 2 ms) by milder draws.

The laws (:mod:`controllers.registry`, default configurations, zero residual) run through
:func:`rrr3_gym.closed_loop.run_closed_loop` with the cell's ``sensors=`` / ``actuators=`` /
``friction=`` / ``payload=`` (or ``realism=`` / ``randomize=``), episode i with
``seed=SEED + i``; the residual policy (:func:`agents.policy.pretrained`, PPO on AFCAIL)
through the env with the same keywords, via :func:`agents.evaluation.evaluate` (robot i
seeded ``SEED + i``: the same episode as ``run_closed_loop(seed=SEED + i)``; with a zero
residual the numbers are equal, ``tests/test_robustness.py``).

Per episode (:func:`episode_metrics`), over the samples 0 < t <= T (the env's samples: the
state after each physics step; t = 0 is the start on the path): RMS position error [mm],
the same over the last second (4-5 s, the converged error the paper's ordering is about),
peak |applied torque| over time and joints [Nm] (after the actuators: clipped, delayed,
lagged), and the failure (a physics failure ends the run: its reason and time [s], never a
NaN in the table).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers import registry
from rrr3_gym import realism as R
from rrr3_gym.closed_loop import run_closed_loop
from rrr3_gym.errors import InvalidInputError
from studies.reproduction import DT, DURATION, LAST_SECOND, PAPER_LAWS

__all__ = [
    "Factor", "FACTORS", "NOMINAL_FRICTION", "N_EPISODES", "SEED", "POLICY",
    "episode_metrics", "aggregate", "run_law", "run_policy", "load_shipped_policy",
    "run_study", "ordering", "ordering_statement",
]  # fmt: skip

N_EPISODES = 10
"""Seeded episodes of a preset's cell (noise, and with ``+rand`` the robot, differ per
seed)."""
SEED = 0
"""Seed of episode 0; episode i is seeded ``SEED + i``."""
POLICY = "residual"
"""The shipped residual policy's name in the study (a column beside the laws)."""
NOMINAL_FRICTION = R.PRESETS["realistic"].friction
"""The friction factor's "nominal" level: the ``"realistic"`` preset's."""
PAPER_SCENARIO = {"trajectory": "paper", "disturbance": "paper"}


def _scaled_friction(scale: float) -> R.Friction:
    if scale == 0.0:
        return R.Friction()  # none: the ideal robot (its velocity_scale is then irrelevant)
    f = NOMINAL_FRICTION
    return f.replace(
        viscous=tuple(scale * v for v in f.viscous), coulomb=tuple(scale * v for v in f.coulomb),
        passive_viscous=scale * f.passive_viscous, passive_coulomb=scale * f.passive_coulomb,
    )  # fmt: skip


@dataclass(frozen=True)
class Factor:
    """One realism factor swept alone: ``options(level)`` are the keywords of
    :func:`~rrr3_gym.closed_loop.run_closed_loop` and of the env for that level;
    ``labels`` the levels as printed; ``episodes(level)`` how many seeded episodes."""

    name: str
    title: str
    levels: tuple
    labels: tuple
    options: Callable[[object], dict]
    randomized: bool = False

    def episodes(self, level) -> int:
        return N_EPISODES if self.randomized and level != "ideal" else 1


FACTORS: tuple[Factor, ...] = (
    Factor("torque_limit", "torque limit [Nm]", (math.inf, 100.0, 50.0, 30.0),
           ("inf", "100", "50", "30"), lambda v: {"actuators": {"torque_limit": v}}),
    Factor("sensing_latency", "sensing latency [ms]", (0, 1, 2, 5), ("0", "1", "2", "5"),
           lambda v: {"sensors": {"latency": v * DT}}),
    Factor("actuation_latency", "actuation latency [ms]", (0, 1, 2, 5), ("0", "1", "2", "5"),
           lambda v: {"actuators": {"latency": v * DT}}),
    Factor("accel_noise", "accelerometer noise sigma [rad/s^2]", (0.0, 1.0, 5.0, 20.0),
           ("0", "1", "5", "20"), lambda v: {"sensors": {"accel_noise": v}}),
    Factor("friction", "friction (x nominal)", (0.0, 1.0, 2.0), ("0", "nominal", "2x"),
           lambda v: {"friction": _scaled_friction(v)}),
    Factor("payload", "payload at the platform centre [kg]", (0.0, 1.0, 3.0),
           ("0", "+1", "+3"), lambda v: {"payload": {"mass": v}}),
    Factor("preset", f"preset ({N_EPISODES} seeded episodes)",
           ("ideal", "realistic", "harsh", "realistic+rand"),
           ("ideal", "realistic", "harsh", "realistic+rand"),
           lambda v: {"realism": v.split("+")[0], "randomize": v.endswith("+rand")},
           randomized=True),
)  # fmt: skip
"""The study's factors, each level's first one the ideal robot (module docstring)."""


# --- one episode ----------------------------------------------------------------------------


def episode_metrics(t, position_error, applied_torque, failure=None) -> dict:
    """The metrics of one episode from its samples at ``t`` [s] (0 < t <= T, the state
    after each physics step), ``position_error`` [m] at them and ``applied_torque`` (T, 3)
    [Nm] of the steps that led to them; ``failure`` None or ``{"reason", "t"}``.

    Returns ``rms_position_mm``, ``last_second_rms_position_mm`` (``LAST_SECOND``; None if
    the run ended before it), ``peak_torque_nm`` and ``failure``.
    """
    t, pe = np.asarray(t, dtype=float), np.asarray(position_error, dtype=float)
    tau = np.asarray(applied_torque, dtype=float)
    if not (t.ndim == 1 and pe.shape == t.shape and tau.shape == (t.size, 3)):
        raise InvalidInputError(
            f"t (T,), position_error (T,) and applied_torque (T, 3) expected, got "
            f"{t.shape}, {pe.shape}, {tau.shape}"
        )
    late = (t >= LAST_SECOND[0] - 1e-9) & (t <= LAST_SECOND[1] + 1e-9)

    def rms_mm(x):
        return 1e3 * float(np.sqrt(np.mean(np.square(x)))) if x.size else None

    return {
        "rms_position_mm": rms_mm(pe),
        "last_second_rms_position_mm": rms_mm(pe[late]) if failure is None else None,
        "peak_torque_nm": float(np.max(np.abs(tau))) if tau.size else 0.0,
        "failure": None if failure is None else {"reason": failure["reason"],
                                                 "t": float(failure["t"])},
    }  # fmt: skip


def _law_factory(name: str) -> Callable[[], object]:
    spec = registry.get(name)
    config = spec.env_config(**{key: cls() for key, cls in spec.options.items()})
    return lambda: spec.make_controller(config)


def run_law(name: str, options: dict, n_episodes: int = 1, duration: float = DURATION) -> list:
    """:func:`episode_metrics` of the registered law ``name`` (default configuration) on
    the paper's scenario with the realism ``options``, episode i ``seed=SEED + i``."""
    make = _law_factory(name)
    out = []
    for i in range(n_episodes):
        r = run_closed_loop(None, make(), duration=duration, dt=DT, on_failure="truncate",
                            seed=SEED + i, **PAPER_SCENARIO, **options)  # fmt: skip
        # samples t_1..t_k and the applied torques of the steps 0..k-1 that led to them
        out.append(episode_metrics(r["t"][1:], r["position_error"][1:],
                                   r["applied_torque"][:-1], r["failure"]))  # fmt: skip
    return out


def load_shipped_policy():
    """(the shipped residual policy, None) or (None, why not): it needs :mod:`agents`
    (the ``rl`` extra: stable-baselines3, torch)."""
    try:
        from agents.policy import load_policy, pretrained
    except ImportError as exc:
        return None, (
            f"the residual policy is not in the study: `agents` cannot be imported ({exc}); "
            "install the learning extra: pip install -e '.[rl]'"
        )
    return load_policy(pretrained()), None


def run_policy(policy, options: dict, n_episodes: int = 1, duration: float = DURATION) -> list:
    """:func:`episode_metrics` of ``policy`` (an :func:`agents.policy.load_policy` result or
    any SB3-style ``predict`` with ``env_kwargs``) acting in the env of its
    ``env_kwargs`` on the paper's scenario with the realism ``options``: episode i is robot
    i of :func:`agents.evaluation.evaluate`, seeded ``SEED + i``."""
    from agents.evaluation import evaluate

    env_kwargs = {**policy.env_kwargs, **PAPER_SCENARIO, **options}
    agent_dt = DT * env_kwargs.get("frame_skip", 10)  # the env's agent step (default 10 ms)
    steps = int(round(duration / agent_dt))
    if steps < 1 or not math.isclose(steps * agent_dt, duration):
        raise InvalidInputError(
            f"duration must be a positive multiple of the agent step {agent_dt} s, got {duration!r}"
        )
    evaluation = evaluate(policy, env_kwargs, n_episodes=n_episodes, seed=SEED,
                          max_episode_steps=steps)  # fmt: skip
    out = []
    for e in evaluation.episodes:
        failure = None
        if e.termination_reason is not None:
            failure = {"reason": e.termination_reason, "t": (e.t.size + 1) * DT}
        out.append(episode_metrics(e.t, e.position_error, e.torque, failure))
    return out


def aggregate(episodes: list[dict]) -> dict:
    """A cell from its episodes: the mean and standard deviation (ddof 0) of each metric
    over the episodes that completed (None if none did), ``n_episodes``, and ``failures``
    (episode index, reason, time [s])."""
    done = [e for e in episodes if e["failure"] is None]
    out: dict = {"n_episodes": len(episodes)}
    for key in ("rms_position_mm", "last_second_rms_position_mm", "peak_torque_nm"):
        values = [e[key] for e in done if e[key] is not None]  # None: ran < 4 s
        out[key] = float(np.mean(values)) if values else None
        out[f"{key}_std"] = float(np.std(values)) if values else None
    out["failures"] = [{"episode": i, **e["failure"]} for i, e in enumerate(episodes)
                       if e["failure"] is not None]  # fmt: skip
    return out


# --- the study ------------------------------------------------------------------------------


def run_study(laws=None, factors=FACTORS, *, policy="shipped", duration: float = DURATION,
              verbose: bool = False) -> dict:  # fmt: skip
    """Every law of ``laws`` (default all of :func:`controllers.registry.names`) and the
    residual policy (``"shipped"``: :func:`load_shipped_policy`; None: without it; or a
    loaded policy) in every cell of ``factors``.

    Returns a JSON-able dict: ``controllers`` (the columns, :data:`POLICY` last),
    ``policy_note`` (None, or why the policy is missing), ``duration`` [s], ``seed``,
    ``factors``: a list of ``{"name", "title", "labels", "cells": [{"level", "label",
    "options", "results": {controller: aggregate}}]}``, and ``seconds`` (its run time).
    Cells with the same realism (every factor's ideal level) are simulated once.
    """
    start = time.perf_counter()
    laws = list(registry.names()) if laws is None else list(laws)
    unknown = [n for n in laws if n not in registry.names()]
    if unknown:
        raise InvalidInputError(f"unknown law(s) {unknown}; registered: {registry.names()}")
    note = None
    if isinstance(policy, str) and policy == "shipped":
        policy, note = load_shipped_policy()
    runners = {name: (lambda o, n, name=name: run_law(name, o, n, duration)) for name in laws}
    if policy is not None:
        runners[POLICY] = lambda o, n: run_policy(policy, o, n, duration)
    memo: dict = {}
    ideal = (R.resolve(), 1)
    out_factors = []
    for factor in factors:
        cells = []
        for level, label in zip(factor.levels, factor.labels):
            options = factor.options(level)
            n = factor.episodes(level)
            key = (R.resolve(**options), n)  # frozen, hashable: equal realism, one run
            results = {}
            for name, runner in runners.items():
                if (name, key) not in memo:
                    memo[name, key] = aggregate(runner(options, n))
                results[name] = memo[name, key]
            cells.append({"level": level if isinstance(level, str) or math.isfinite(level)
                          else "inf", "label": label, "options": _jsonable(options),
                          "ideal": key == ideal, "results": results})  # fmt: skip
            if verbose:
                print(f"  {factor.name:18s} {label:9s} " + "  ".join(
                    f"{c}: {_short(r)}" for c, r in results.items()))  # fmt: skip
        out_factors.append({"name": factor.name, "title": factor.title,
                            "labels": list(factor.labels), "cells": cells})  # fmt: skip
    return {
        "controllers": list(runners), "policy_note": note, "duration": duration, "seed": SEED,
        "n_episodes_randomized": N_EPISODES, "factors": out_factors,
        "seconds": time.perf_counter() - start,
    }  # fmt: skip


def _jsonable(options: dict) -> dict:
    import dataclasses

    def conv(v):
        if dataclasses.is_dataclass(v):
            return conv(dataclasses.asdict(v))
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, (tuple, list)):
            return [conv(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return "inf"
        return v

    return conv(options)


def _short(cell: dict) -> str:
    if cell["rms_position_mm"] is None:
        f = cell["failures"][0]
        return f"FAIL {f['reason']} @ {f['t']:.3f} s"
    text = f"{cell['rms_position_mm']:.2f} mm"
    return text + (f" ({len(cell['failures'])} failed)" if cell["failures"] else "")


# --- the paper's ordering ---------------------------------------------------------------------


def _score(cell: dict, metric: str) -> float:
    """The ranking value: a failure (any episode) ranks after every completed run."""
    value = cell[metric]
    return math.inf if cell["failures"] or value is None else value


def ordering(study: dict, metric: str = "rms_position_mm") -> list[dict]:
    """Per cell, whether the paper's ordering of the errors holds: among its controllers
    (:data:`~studies.reproduction.PAPER_LAWS`), PID worst and AFCAIL best, i.e.
    ``metric``(PID) > ``metric``(AFC) > ``metric``(AFCAIL), a failure counting as the
    largest error. The ideal robot (every factor's first level) is one entry, ``factor``
    ``"ideal"``. Each entry: ``factor``, ``label``, ``holds``, ``order`` (the paper's
    laws from best to worst), ``best`` (best of every column of the study, the policy
    included) and ``values`` (``metric`` per controller, inf for a failure)."""
    missing = [n for n in PAPER_LAWS if n not in study["controllers"]]
    if missing:
        raise InvalidInputError(f"the ordering needs the paper's laws; the study lacks {missing}")
    out = []
    seen_ideal = False
    for factor in study["factors"]:
        for cell in factor["cells"]:
            if cell["ideal"] and seen_ideal:
                continue
            seen_ideal |= cell["ideal"]
            values = {c: _score(r, metric) for c, r in cell["results"].items()}
            order = sorted(PAPER_LAWS, key=lambda c: values[c])
            holds = values["pid"] > values["afc"] > values["afcail"]
            out.append({"factor": "ideal" if cell["ideal"] else factor["name"],
                        "title": factor["title"], "label": "robot" if cell["ideal"] else cell["label"], "holds": bool(holds), "order": order,
                        "best": min(values, key=values.get), "values": values})  # fmt: skip
    return out


def _where(row: dict) -> str:
    return f"{row['factor']} {row['label']}"


def _why_broken(v: dict) -> str:
    """Why PID > AFC > AFCAIL fails for the values ``v`` (inf: a failure)."""
    failed = [c.upper() for c in PAPER_LAWS if math.isinf(v[c])]
    if failed:
        return " and ".join(failed) + " fail" + ("s" if len(failed) == 1 else "")
    if v["pid"] <= min(v["afc"], v["afcail"]):
        return "PID is best"
    if v["pid"] <= max(v["afc"], v["afcail"]):
        return "PID is not worst"
    return "AFC beats AFCAIL"


def _fmt(value: float) -> str:
    return "fails" if math.isinf(value) else f"{value:.2f} mm"


def ordering_statement(study: dict) -> list[str]:
    """Plain sentences, computed from the numbers, of where the paper's ordering (PID
    worst, AFCAIL best) holds and where it breaks, over the whole run and over the last
    second (the converged error), which law is best of all per factor, and how the residual
    policy does against its base AFCAIL."""
    lines = []
    for metric, what in (
        ("rms_position_mm", "whole-run RMS position error"),
        ("last_second_rms_position_mm", "last-second (4-5 s) RMS position error"),
    ):
        rows = ordering(study, metric)
        held = [_where(r) for r in rows if r["holds"]]
        text = (
            f"By the {what}, the paper's ordering (PID > AFC > AFCAIL) holds in "
            f"{len(held)} of {len(rows)} cells" + (f" ({', '.join(held)})" if held else "")
        )
        why: dict[str, list[str]] = {}
        for r in rows:
            if not r["holds"]:
                why.setdefault(_why_broken(r["values"]), []).append(_where(r))
        if why:
            text += "; it breaks where " + "; where ".join(
                f"{reason} ({', '.join(cells)})" for reason, cells in why.items()
            )
        lines.append(text + ".")  # fmt: skip
    rows = ordering(study)
    parts = []
    for factor in ("ideal", *(f["name"] for f in study["factors"])):
        mine = [r for r in rows if r["factor"] == factor]
        if mine:
            parts.append(("" if factor == "ideal" else f"{factor}: ") + ", ".join(
                f"{_where(r) if factor == 'ideal' else r['label']} {r['best'].upper()} "
                f"{_fmt(r['values'][r['best']])}"
                for r in mine))  # fmt: skip
    lines.append("Best of all by the whole-run RMS: " + "; ".join(parts) + ".")
    if POLICY in study["controllers"]:
        better = [r for r in rows if r["values"][POLICY] < r["values"]["afcail"]]
        worse = [r for r in rows if r not in better]
        text = (f"The residual policy (trained on the ideal robot) beats its base AFCAIL in "
                f"{len(better)} of {len(rows)} cells")  # fmt: skip
        if worse:
            text += "; not at " + ", ".join(
                f"{r['factor']} {r['label']} ({_fmt(r['values'][POLICY])} vs "
                f"{_fmt(r['values']['afcail'])})" for r in worse)  # fmt: skip
        lines.append(text + ".")
    elif study.get("policy_note"):
        lines.append(study["policy_note"] + ".")
    return lines
