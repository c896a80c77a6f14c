"""The leaderboard's files: leaderboard.md (its tables), leaderboard.json and the figures,
and the scenario suite as a table (:mod:`agents.leaderboard` imports every name from here:
use it from there)."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from agents._leaderboard_scenarios import DEFAULT_SUITE, SCENARIOS
from agents._leaderboard_stats import _quiet
from rrr3_gym.errors import InvalidInputError
from rrr3_gym.realism import TYPICAL_RANDOMIZATION


def _fmt_interval(cell: dict, digits: int) -> str:
    lo, hi = cell["ci"]
    return f"{cell['iqm']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _fmt_time(value: float | None, unit: str) -> str:
    # None: leaderboard.json's form of infinity (JSON has none)
    return "not reached" if value is None or not math.isfinite(value) else f"{value:.0f} {unit}"


NOTHING = " (learned nothing)"
"""The mark of an entry that learned nothing (``learned_nothing``) in the tables."""


def _name(name: str, entry: dict) -> str:
    """The policy's name in a table, marked if it learned nothing."""
    return name + NOTHING if entry.get("learned_nothing") else name


def leaderboard_markdown(board: dict) -> str:
    """leaderboard.md: a table per scenario, the overall normalized score, time to threshold."""
    meta, policies = board["meta"], board["policies"]
    lines = [
        "# Leaderboard",
        "",
        f"IQM over training seeds and its 95 % stratified-bootstrap CI ({meta['bootstrap_reps']} "
        f"resamplings, rliable); each run scored by the mean over {meta['n_episodes']} seeded "
        f"episodes (seeds {meta['seed']}...). Baselines are deterministic: one run each.",
        "",
    ]
    if any(e.get("learned_nothing") for e in policies.values()):
        lines += [f"*{NOTHING.strip()}*: every run kept its initial model, or scores exactly "
                  "as its base controller alone in every scenario (`learned_nothing` in "
                  "leaderboard.json); never counted as the best learned policy.", ""]  # fmt: skip
    for s, kwargs in meta["scenarios"].items():
        lines += _scenario_table(s, kwargs, policies)
    lines += _constrained_table(meta, policies)
    lines += _overall_table(meta, policies)
    lines += _improvement_table(policies)
    lines += _time_table(meta, policies)
    lines += _headroom_table(board.get("headroom", {}))
    lines += ["", "Figures: performance_profile.png, probability_of_improvement.png, "
              "learning_curves.png.", ""]  # fmt: skip
    return "\n".join(lines)


def _scenario_table(s: str, kwargs: dict, policies: dict) -> list[str]:
    """The lines of scenario ``s``'s section: a row per policy, then a blank line."""
    lines = [
        f"## Scenario {s!r} ({kwargs})",
        "",
        "| policy | runs | RMS position error [mm] | return | failures | budget [steps] | train [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, e in policies.items():
        c = e["scenarios"][s]
        fails = f"{c['failures']}/{c['episodes']}"
        if c["failure_reasons"]:
            fails += " (" + ", ".join(f"{k}: {v}" for k, v in c["failure_reasons"].items()) + ")"
        budget = e.get("budget", {})
        steps = "/".join(str(x) for x in budget.get("total_timesteps", [])) or "-"
        secs = "/".join("-" if x is None else f"{x:.0f}" for x in budget.get("train_seconds", []))
        cost = (f" | {_fmt_interval(c['episode_cost'], 1)} | {c['fraction_over_limit']:.2f}"
                if "episode_cost" in c else "")  # fmt: skip
        lines.append(
            f"| {_name(name, e)} | {len(e['runs']) or 1} | {_fmt_interval(c['rms_position_error_mm'], 3)} "
            f"| {_fmt_interval(c['reward'], 1)} | {fails} | {steps} | {secs or '-'}{cost} |"
        )
    if any("episode_cost" in e["scenarios"][s] for e in policies.values()):
        lines[2] += " episode cost | over limit |"
        lines[3] += "---|---|"
    return [*lines, ""]


def _constrained_table(meta: dict, policies: dict) -> list[str]:
    """A safe board's constrained comparison (none on a board without constraints): the
    feasible policies (episode cost's upper CI <= ``cost_limit`` in every scenario) ranked
    by their return IQM in the first scenario, then the infeasible ones."""
    if "cost_limit" not in meta:
        return []
    first = next(iter(meta["scenarios"]))
    lines = [
        f"## Constrained comparison (cost_limit {meta['cost_limit']:g} per episode; "
        f"return and cost in scenario {first!r})",
        "",
        "| rank | policy | feasible | episode cost | over limit | return |",
        "|---|---|---|---|---|---|",
    ]
    order = sorted(policies, key=lambda n: (not policies[n]["feasible"],
                                            -policies[n]["scenarios"][first]["reward"]["iqm"]))  # fmt: skip
    for rank, name in enumerate(order, 1):
        e, c = policies[name], policies[name]["scenarios"][first]
        lines.append(
            f"| {rank if e['feasible'] else '-'} | {_name(name, e)} | {'yes' if e['feasible'] else 'no'} "
            f"| {_fmt_interval(c['episode_cost'], 1)} | {c['fraction_over_limit']:.2f} "
            f"| {_fmt_interval(c['reward'], 1)} |"
        )
    return [*lines, ""]


def _overall_table(meta: dict, policies: dict) -> list[str]:
    """The lines of the normalized score over every scenario, a row per policy."""
    lines = [
        f"## Overall: normalized score ({meta['normalized_score']}), IQM over runs x scenarios",
        "",
        "| policy | normalized score |",
        "|---|---|",
    ]
    return lines + [
        f"| {_name(n, e)} | {_fmt_interval(e['normalized_score'], 3)} |"
        for n, e in policies.items()
    ]


def _improvement_table(policies: dict) -> list[str]:
    """The lines of the probability of improvement of each learned policy over each
    baseline (none without a learned policy)."""
    learned = {n: e for n, e in policies.items() if e.get("probability_of_improvement")}
    if not learned:
        return []
    others = list(next(iter(learned.values()))["probability_of_improvement"])
    lines = [
        "",
        "## Probability of improvement (rliable) of each learned policy over each baseline, "
        "on the normalized scores of every scenario, and its 95 % CI",
        "",
        "| policy | " + " | ".join(others) + " |",
        "|---|" + "---|" * len(others),
    ]
    for n, e in learned.items():
        p = e["probability_of_improvement"]
        lines.append(f"| {_name(n, e)} | " + " | ".join(
            f"{p[o]['point']:.2f} [{p[o]['ci'][0]:.2f}, {p[o]['ci'][1]:.2f}]" for o in others
        ) + " |")  # fmt: skip
    return lines


def _time_table(meta: dict, policies: dict) -> list[str]:
    """The lines of the time to threshold, a row per learned policy."""
    lines = [
        "",
        f"## Time to threshold: evaluation RMS error <= {meta['threshold']} x {meta['reference']}'s "
        "(100 Hz samples), IQM over seeds",
        "",
        "| policy | reached | env steps | wall-clock |",
        "|---|---|---|---|",
    ]
    for name, e in policies.items():
        t = e.get("time_to_threshold")
        if t is None:
            continue
        if t["runs"] == 0:
            lines.append(
                f"| {_name(name, e)} | - | no RMS log (a brax run, or eval/evaluations.npz older than it) | - |"
            )
            continue
        lines.append(f"| {_name(name, e)} | {t['reached']}/{t['runs']} | {_fmt_time(t['iqm_steps'], 'steps')} "
                     f"| {_fmt_time(t['iqm_wall_seconds'], 's')} |")  # fmt: skip
    return lines


def _headroom_table(headroom: dict) -> list[str]:
    """The lines of the headroom per scenario: the ceilings, the best of each kind and the
    gap closed."""
    lines = [
        "",
        "## Headroom: return of a perfect tracker (zero error from t = 0, the effort of the "
        "inverse-dynamics torque of each episode's robot; agents.headroom), of the achievable "
        "reference (CTC + AFC on each episode's true model, seeing the measured signals a "
        "policy sees; controllers/ctc_afc.py), of the best baseline and of the best learned "
        "policy; the gap closed: (best learned - best baseline) / (ceiling - best baseline)",
        "",
        "| scenario | perfect tracker | achievable | best baseline | best learned "
        "| gap closed (perfect) | gap closed (achievable) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s, h in headroom.items():
        cells = [f"{h['perfect_tracker_return']:.1f}"]
        if "achievable_return" in h:
            cells.append(
                f"{h['achievable_return']:.1f} ({h['achievable_rms_position_error_mm']:.3f} mm)"
            )
        else:
            cells.append("-")
        for kind in ("baseline", "learned"):
            b = h.get(kind)
            cells.append(f"{b['policy']}: {b['reward_iqm']:.1f} ({b['rms_position_error_mm_iqm']:.3f} mm)"
                         if b else "-")  # fmt: skip
        for name in ("perfect", "achievable"):
            g = h.get(f"gap_closed_{name}")
            cells.append("-" if g is None or not math.isfinite(g) else f"{g:.1%}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return lines


def _short(value) -> str:
    """A scenario value for the table: a randomization dict as its changes to the typical."""
    if isinstance(value, dict) and set(value) == {f.name for f in fields(TYPICAL_RANDOMIZATION)}:
        changed = {k: v for k, v in value.items() if v != getattr(TYPICAL_RANDOMIZATION, k)}
        return "typical with " + ", ".join(f"{k}={v!r}" for k, v in changed.items())
    return repr(value)


def scenarios_markdown(names=None) -> str:
    """The scenario suite as a Markdown table: name, ``gym.make`` kwargs laid over each
    policy's task (:func:`scenario_config`), in the default suite or not."""
    names = list(SCENARIOS) if names is None else list(names)
    lines = ["| scenario | kwargs over each policy's task | default |", "|---|---|---|"]
    for name in names:
        if name not in SCENARIOS:
            raise InvalidInputError(f"scenario must be one of {list(SCENARIOS)}, got {name!r}")
        kwargs = ", ".join(f"{k}={_short(v)}" for k, v in SCENARIOS[name].items())
        lines.append(f"| `{name}` | `{kwargs}` | {'yes' if name in DEFAULT_SUITE else 'no'} |")
    return "\n".join(lines) + "\n"


def _json_safe(o):
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None  # JSON has no inf/nan: "not reached" / no value
    if isinstance(o, np.generic):
        return _json_safe(o.item())
    return o


def write_leaderboard(board: dict, out, *, reps: int | None = None) -> list[Path]:
    """leaderboard.json, leaderboard.md and the figures into folder ``out``; returns the paths."""
    from rrr3_gym._cli import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "leaderboard.json", out / "leaderboard.md"]
    write_json(written[0], _json_safe({k: v for k, v in board.items() if not k.startswith("_")}))
    written[1].write_text(leaderboard_markdown(board))
    written += _figures(board, out, reps or board["meta"]["bootstrap_reps"])
    return written


def _figures(board: dict, out: Path, reps: int) -> list[Path]:
    """performance_profile.png, probability_of_improvement.png and learning_curves.png into
    folder ``out``; returns their paths. Their intervals take ``reps // 25`` bootstrap
    resamplings (at least 200)."""
    import matplotlib

    matplotlib.use("Agg")
    scores = board["_normalized"]
    learned = [n for n, e in board["policies"].items() if e["kind"] == "learned"]
    reps = max(reps // 25, 200)
    return [
        _profile_figure(scores, out / "performance_profile.png", reps),
        _improvement_figure(scores, learned, out / "probability_of_improvement.png", reps),
        _curves_figure(board["policies"], learned, out / "learning_curves.png"),
    ]


def _save(fig, path: Path) -> Path:
    """``fig`` laid out, written to ``path`` (110 dpi) and closed; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _profile_figure(scores: dict, path: Path, reps: int) -> Path:
    """The performance profile of the normalized ``scores`` ``{policy: (runs, scenarios)}``
    with its bootstrap bands (``reps`` resamplings)."""
    import matplotlib
    import matplotlib.pyplot as plt
    from rliable import library as rly
    from rliable import plot_utils

    top = max(float(np.max(v)) for v in scores.values())
    taus = np.linspace(0.0, max(top * 1.05, 1.5), 101)
    profiles, cis = _quiet(rly.create_performance_profile, scores, taus, reps=reps)
    palette = plt.get_cmap("tab10")
    colors = {name: palette(i % 10) for i, name in enumerate(profiles)}
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis, ax=ax,
                                         colors=colors,
                                         xlabel=r"normalized score $\tau$ (AFCAIL's RMS error / policy's)",
                                         ylabel=r"fraction with score $> \tau$")  # fmt: skip
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    handles = [matplotlib.lines.Line2D([0], [0], color=c, lw=2) for c in colors.values()]
    ax.legend(handles, list(colors), fontsize=8)
    return _save(fig, path)


def _improvement_figure(scores: dict, learned: list[str], path: Path, reps: int) -> Path:
    """The probability of improvement of each ``learned`` policy over every other policy of
    ``scores`` with its bootstrap interval (``reps`` resamplings, seed 0)."""
    import matplotlib.pyplot as plt
    from rliable import library as rly
    from rliable import metrics, plot_utils

    pairs = {f"{x},{y}": [scores[x], scores[y]] for x in learned for y in scores if y != x}
    fig, ax = plt.subplots(figsize=(6, 0.5 + 0.45 * max(len(pairs), 1)))
    if pairs:
        probs, prob_cis = _quiet(rly.get_interval_estimates, pairs, metrics.probability_of_improvement,
                                 reps=reps, random_state=np.random.RandomState(0))  # fmt: skip
        plot_utils.plot_probability_of_improvement(probs, prob_cis, ax=ax)
    else:
        ax.text(0.5, 0.5, "no learned policy", ha="center", va="center")
        ax.set_axis_off()
    return _save(fig, path)


def curve_policies(policies: dict, learned: list[str]) -> list[str]:
    """The ``learned`` policies with a learning curve: evaluations at two or more steps
    common to all their runs (a run trained with ``--eval-freq`` past its budget has only
    step 0's, a point, not a curve)."""
    return [n for n in learned
            if len((policies[n].get("learning_curve") or {}).get("timesteps", ())) >= 2]  # fmt: skip


def _curves_figure(policies: dict, learned: list[str], path: Path) -> Path:
    """The learning curves (evaluation RMS error and return, IQM over seeds and its band) of
    the ``learned`` policies that have one (:func:`curve_policies`)."""
    import matplotlib.pyplot as plt

    fig, (ax_rms, ax_ret) = plt.subplots(1, 2, figsize=(11, 4))
    for name in curve_policies(policies, learned):
        curve = policies[name]["learning_curve"]
        steps = curve["timesteps"]
        for ax, key in ((ax_rms, "rms_position_error_mm"), (ax_ret, "reward")):
            (line,) = ax.plot(steps, curve[key]["iqm"], "o-", ms=3, label=name)
            ax.fill_between(steps, curve[key]["ci_low"], curve[key]["ci_high"],
                            color=line.get_color(), alpha=0.2)  # fmt: skip
    ax_rms.set_ylabel("evaluation RMS position error [mm] (100 Hz)")
    if ax_rms.lines:
        ax_rms.set_yscale("log")  # residuals (~1 mm) and from-scratch runs (~100 mm) on one axis
    ax_ret.set_ylabel("evaluation return")
    for ax in (ax_rms, ax_ret):
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no learned policy was evaluated during training\n"
                    "(train.py --eval-freq)", ha="center", va="center", transform=ax.transAxes)  # fmt: skip
    fig.suptitle("learning curves: IQM over seeds, 95 % bootstrap CI")
    return _save(fig, path)
