"""Reproduce the paper's results (Figs. 10-18) and check each of its claims, in one command.

    python scripts/reproduce.py --out results/

Simulates the paper's cases on the exact closed-chain model (RK4 at 1 ms, Section 4: the
pulsating path of Eqs. 14-15 at phi_d = -pi/2, the disturbance 15 sin t Nm on each joint,
start at rest on the path) with PID, AFC (crude constant IN) and AFCAIL (IN learned by
Eq. 13 with the stopping criterion), and beside them every other registered law with its
default configuration (computed torque, ADRC: :func:`studies.reproduction.law_cases`;
additions to the table and to ``extra_error_comparison.png``, the paper's claims are
computed from the paper's cases alone), and writes into ``--out``:

- ``fig10_*.png`` ... ``fig18_*.png``: the counterparts of the paper's Figs. 10-18, plus
  ``extra_*.png`` (errors of every controller, retriggering, random initial IN, Eq. 13 read
  literally);
- ``claims.md`` / ``claims.json``: every claim of the paper with the measured numbers and
  "holds" / "does not hold", and a table of RMS / peak position, orientation and joint
  errors and peak torques per controller, with and without the disturbance;
- the robustness study (:mod:`studies.robustness`; ``--no-robustness`` skips it, ~1 min):
  every registered law and the shipped residual policy under each realism factor alone
  (torque limit, sensing and actuation latency, accelerometer noise, friction, payload) and
  the ``"realistic"`` / ``"harsh"`` presets: a section of ``claims.md`` (the table and where
  the paper's ordering of the errors holds), ``robustness.json`` (the numbers; claims.json
  is unchanged) and ``robustness.png``.

The cases, the measurements and the claims are the library's
(:mod:`studies.reproduction`); this script parses its arguments, calls it and writes the
files. The controller choices (how the AFC loop is broken, how Eq. 13 is discretized) are
documented in :mod:`controllers.afc` and :mod:`controllers.afcail`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from rrr3_gym._cli import parse_args as parse_dataclass_args
from rrr3_gym._cli import write_json
from rrr3_gym.closed_loop import summarize
from rrr3_gym.disturbances import RETRIGGER_TIME
from studies.reproduction import (  # noqa: F401  (the library's names, used by the tests)
    CASES,
    GOAL,
    LAST_SECOND,
    START_UP,
    all_cases,
    evaluate_claims,
    law_cases,
    learning_phases,
    metrics_table,
    simulate,
)
from studies.robustness import POLICY, ordering, ordering_statement, run_study


@dataclass
class Args:
    out: Path = Path("results")
    """folder for the PNG figures, claims.md and claims.json (created if missing)"""
    figures: bool = True
    """write the PNG figures too (--no-figures: only claims.md and claims.json)"""
    robustness: bool = True
    """run the robustness study (~1 min; --no-robustness: only the paper's cases)"""


# --- figures ----------------------------------------------------------------------------------

EXTRA_COLOURS = ("tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
"""Colours of the registered laws beyond the paper's (PID red, AFC green, AFCAIL blue)."""

JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def _pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _log_scale(x):
    """[m] or [rad] -> [mm] or [mrad], floored at 1e-3 for a log axis."""
    return 1e3 * np.maximum(x, 1e-6)


def _path_figure(results: dict, case: str, title: str):
    """The path (desired and actual), the position error and the orientation error of
    ``case`` (Figs. 10-12, 16, 17)."""
    r = results[case]
    fig, axes = _pyplot().subplots(1, 3, figsize=(14, 4), gridspec_kw={"width_ratios": [1.1, 1, 1]})
    ax = axes[0]
    ax.plot(r["pose_d"][:, 0], r["pose_d"][:, 1], "k--", lw=1, label="desired")
    ax.plot(r["pose"][:, 0], r["pose"][:, 1], "r-", lw=1, label="actual")
    ax.plot(*r["pose_d"][0, :2], "ko", ms=4)
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")
    ax.legend(loc="upper right", fontsize=8)
    s = summarize(r)
    axes[1].plot(r["t"], 1e3 * r["position_error"], "r-", lw=1)
    axes[1].axhline(1e3 * GOAL, color="grey", ls=":", lw=1, label="1 mm goal")
    axes[1].set(
        xlabel="t [s]",
        ylabel="position error [mm]",
        title=f"RMS {1e3 * s['rms_position_error']:.2f} mm, peak "
        f"{1e3 * s['peak_position_error']:.2f} mm",
    )
    axes[1].legend(fontsize=8)
    axes[2].plot(r["t"], 1e3 * r["orientation_error"], "b-", lw=1)
    axes[2].set(
        xlabel="t [s]",
        ylabel="orientation error phi - phi_d [mrad]",
        title=f"RMS {1e3 * s['rms_orientation_error']:.2f} mrad, peak "
        f"{1e3 * s['peak_orientation_error']:.1f} mrad",
    )
    for a in axes[1:]:
        a.grid(alpha=0.3)
    return fig


def _shade_learning(ax, r: dict) -> None:
    """Shade the spans where AFCAIL learns (first robot of a batch)."""
    learning = np.asarray(r["learning"])
    learning = learning if learning.ndim == 1 else learning[:, 0]
    ax.fill_between(
        r["t"], 0, 1, where=learning, color="gold", alpha=0.25, lw=0,
        transform=ax.get_xaxis_transform(), label="learning",
    )  # fmt: skip


def _inertia_panels(axes, r: dict, title: str) -> None:
    """IN per joint [kg m^2] over the position error [mm] (log), learning shaded."""
    _shade_learning(axes[0], r)
    for j in range(3):
        axes[0].plot(r["t"], r["IN"][:, j], color=JOINT_COLOURS[j], label=f"IN{j + 1}")
    axes[0].set(ylabel="IN [kg m^2]", title=title)
    axes[0].legend(fontsize=8, loc="upper right")
    _shade_learning(axes[1], r)
    axes[1].semilogy(r["t"], _log_scale(r["position_error"]), "r-", lw=0.8)
    axes[1].axhline(1e3 * GOAL, color="k", ls=":", lw=1, label="1 mm goal")
    axes[1].set(xlabel="t [s]", ylabel="position error [mm]")
    axes[1].legend(fontsize=8, loc="upper right")
    for a in axes:
        a.grid(alpha=0.3)


def _inertia_learning_figure(results: dict):
    """Fig. 13: AFCAIL's IN and position error under the disturbance."""
    fig, axes = _pyplot().subplots(2, 1, figsize=(8, 6), sharex=True)
    il = results["afcail_paper"]
    stop = learning_phases(il)["first_stop"]
    _inertia_panels(axes, il, f"Fig. 13: IN learned by Eq. 13 (learning stops at {stop} s)")
    return fig


def _per_joint_figure(title: str, ylabel: str, curves):
    """One panel per joint; ``curves``: (t, values (T, 3), label, style), style ``None``
    meaning the joint's colour; ``ylabel`` formatted with the joint's number ``j``."""
    fig, axes = _pyplot().subplots(3, 1, figsize=(8, 7), sharex=True)
    for j, ax in enumerate(axes):
        for t, values, label, style in curves:
            kw = {"color": JOINT_COLOURS[j], "lw": 1} if style is None else style
            ax.plot(t, values[:, j], label=label, **kw)
        ax.set(ylabel=ylabel.format(j=j + 1))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return fig


def _joint_motion_figure(results: dict):
    """Fig. 14: desired and actual joint angles under AFCAIL."""
    il = results["afcail_paper"]
    return _per_joint_figure(
        "Fig. 14: joint motion under AFCAIL, 15 sin t",
        "theta{j} [rad]",
        [
            (il["t"], il["theta_d"], "desired", {"color": "k", "ls": "--", "lw": 1}),
            (il["t"], il["theta"], "actual", None),
        ],
    )


def _joint_errors_figure(results: dict):
    """Fig. 15: joint errors [mrad] of AFCAIL beside AFC's."""
    il, afc = results["afcail_paper"], results["afc_paper"]
    return _per_joint_figure(
        "Fig. 15: joint tracking errors, AFCAIL vs AFC, 15 sin t",
        "e{j} [mrad]",
        [
            (afc["t"], 1e3 * afc["joint_error"], "AFC (IN = 0.16)", {"color": "grey", "lw": 0.8}),
            (il["t"], 1e3 * il["joint_error"], "AFCAIL", None),
        ],
    )


def _torques_figure(results: dict):
    """Fig. 18: joint torques [Nm] of PID and AFCAIL, the whole run and the start-up."""
    fig, axes = _pyplot().subplots(
        3, 2, figsize=(13, 7), sharex="col", gridspec_kw={"width_ratios": [3, 1]}
    )
    pid, il = results["pid_paper"], results["afcail_paper"]
    for j in range(3):
        for col, window in enumerate((None, 0.2)):
            ax = axes[j, col]
            ax.plot(pid["t"], pid["tau"][:, j], color="tab:red", lw=1, label="PID")
            ax.plot(il["t"], il["tau"][:, j], color="tab:blue", lw=1, label="AFCAIL")
            if window:
                ax.set_xlim(0.0, window)
            ax.set(ylabel=f"tau{j + 1} [Nm]")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Fig. 18: joint torques, PID vs AFCAIL, 15 sin t (start at rest)")
    axes[0, 1].set_title("start-up, 0-0.2 s")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    return fig


def _error_comparison_figure(results: dict):
    """Position and orientation errors (log) of every simulated controller, without and
    with the disturbance."""
    fig, axes = _pyplot().subplots(2, 2, figsize=(13, 7), sharex=True)
    # the paper's controllers, then every other registered law that was simulated
    # (studies.reproduction.law_cases: CTC, ADRC, ...)
    others = [c.removesuffix("_none") for c in law_cases() if c.endswith("_none")]
    curves = [
        ("pid", "PID", "tab:red"),
        ("afc", "AFC (IN = 0.16)", "tab:green"),
        ("afcail", "AFCAIL", "tab:blue"),
        *((n, n.upper(), EXTRA_COLOURS[k % len(EXTRA_COLOURS)]) for k, n in enumerate(others)),
    ]
    for col, dist in enumerate(("none", "paper")):
        for name, label, colour in curves:
            if f"{name}_{dist}" not in results:
                continue
            r = results[f"{name}_{dist}"]
            axes[0, col].semilogy(r["t"], _log_scale(r["position_error"]),
                                  color=colour, lw=0.8, label=label)  # fmt: skip
            axes[1, col].semilogy(r["t"], _log_scale(np.abs(r["orientation_error"])),
                                  color=colour, lw=0.8, label=label)  # fmt: skip
        title = "no disturbance" if dist == "none" else "15 sin t Nm on each joint"
        axes[0, col].set(ylabel="position error [mm]", title=title)
        axes[1, col].set(ylabel="|orientation error| [mrad]", xlabel="t [s]")
        axes[0, col].axhline(1e3 * GOAL, color="k", ls=":", lw=1)
        for a in axes[:, col]:
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=8, loc="lower right")
    return fig


def _retrigger_figure(results: dict):
    """AFCAIL's IN and error when the disturbance, and when the path, changes at 5 s, over
    the disturbance [Nm] and y_d [cm]."""
    fig, axes = _pyplot().subplots(3, 2, figsize=(13, 8), sharex=True)
    for col, (case, title) in enumerate(
        (
            ("afcail_retrigger", "disturbance 15 sin t -> 30 sin t + 5 Nm at 5 s"),
            ("afcail_input_change", "path y amplitude 0.1 -> 0.12 m at 5 s"),
        )
    ):
        r = results[case]
        _inertia_panels(axes[:2, col], r, f"AFCAIL, {title}")
        axes[2, col].plot(r["t"], r["disturbance"][:, 0], "k-", lw=1, label="disturbance [Nm]")
        axes[2, col].plot(r["t"], r["pose_d"][:, 1] * 100, "g-", lw=0.6, label="y_d [cm]")
        axes[2, col].set(xlabel="t [s]")
        axes[2, col].legend(fontsize=8, loc="lower left")
        for a in axes[:, col]:
            a.axvline(RETRIGGER_TIME, color="m", ls="--", lw=1)
    return fig


def _random_initial_figure(results: dict):
    """IN and position error of the batch of AFCAIL robots from random initial IN."""
    fig, axes = _pyplot().subplots(2, 1, figsize=(8, 6), sharex=True)
    rnd = results["afcail_random"]
    for i in range(rnd["IN"].shape[1]):
        for j in range(3):
            axes[0].plot(rnd["t"], rnd["IN"][:, i, j], color=JOINT_COLOURS[j], lw=0.9,
                         label=f"IN{j + 1}" if i == 0 else None)  # fmt: skip
        axes[1].semilogy(rnd["t"], _log_scale(rnd["position_error"][:, i]), lw=0.7,
                         label=f"robot {i}")  # fmt: skip
    axes[0].set(ylabel="IN [kg m^2]", title="AFCAIL from 4 seeded random initial IN (one batch)")
    axes[0].legend(fontsize=8)
    axes[1].axhline(1e3 * GOAL, color="k", ls=":", lw=1)
    axes[1].set(xlabel="t [s]", ylabel="position error [mm]")
    axes[1].legend(fontsize=8, ncol=4)
    for a in axes:
        a.grid(alpha=0.3)
    return fig


def _literal_eq13_figure(results: dict):
    """IN under Eq. 13 read literally (up to its failure) and as a continuous-time law."""
    fig, axes = _pyplot().subplots(1, 2, figsize=(13, 4))
    lit, cont = results["afcail_literal"], results["afcail_continuous"]
    for j in range(3):
        axes[0].plot(lit["t"], lit["IN"][:, j], color=JOINT_COLOURS[j], label=f"IN{j + 1}")
        axes[1].plot(cont["t"], cont["IN"][:, j], color=JOINT_COLOURS[j], label=f"IN{j + 1}")
    fail = lit["failure"]
    axes[0].set(
        xlabel="t [s]",
        ylabel="IN [kg m^2]",
        title="Eq. 13 literally, every 1 ms sample"
        + (f": fails at {fail['t']:.3f} s ({fail['reason']})" if fail else ""),
    )
    axes[1].set(
        xlabel="t [s]", ylabel="IN [kg m^2]", title="Eq. 13 as a continuous law (gains x dt)"
    )
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return fig


FIGURES = (
    ("fig10_pid_no_disturbance.png",
     partial(_path_figure, case="pid_none", title="Fig. 10: PID, no disturbance")),
    ("fig11_pid_disturbance.png",
     partial(_path_figure, case="pid_paper", title="Fig. 11: PID, 15 sin t Nm")),
    ("fig12_afc_disturbance.png",
     partial(_path_figure, case="afc_paper", title="Fig. 12: AFC (IN = 0.16), 15 sin t")),
    ("fig16_afcail_disturbance.png",
     partial(_path_figure, case="afcail_paper", title="Fig. 16: AFCAIL, 15 sin t")),
    ("fig17_afc_learned_inertia.png",
     partial(_path_figure, case="afc_learned_paper", title="Fig. 17: AFC, learned IN, 15 sin t")),
    ("fig13_inertia_learning.png", _inertia_learning_figure),
    ("fig14_afcail_joint_motion.png", _joint_motion_figure),
    ("fig15_afcail_joint_errors.png", _joint_errors_figure),
    ("fig18_torques.png", _torques_figure),
    ("extra_error_comparison.png", _error_comparison_figure),
    ("extra_retrigger.png", _retrigger_figure),
    ("extra_random_initial.png", _random_initial_figure),
    ("extra_literal_eq13.png", _literal_eq13_figure),
)  # fmt: skip
"""(file name, function drawing it from the results) of :func:`write_figures`, in the
order claims.md shows them."""


def write_figures(results: dict, out: Path) -> list[Path]:
    """The counterparts of Figs. 10-18 and the extra figures (:data:`FIGURES`) as PNG
    files in ``out``; returns their paths."""
    plt = _pyplot()
    plt.rcParams["figure.constrained_layout.use"] = True  # no label overlaps between panels
    written: list[Path] = []
    for name, draw in FIGURES:
        fig = draw(results)
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


# --- robustness -------------------------------------------------------------------------------

PAPER_COLOURS = {"pid": "tab:red", "afc": "tab:green", "afcail": "tab:blue", POLICY: "black"}


def controller_style(names) -> dict:
    """name -> (label, colour) of the robustness study's columns."""
    labels = {"afc": "AFC (IN = 0.16)", POLICY: "PPO residual on AFCAIL"}
    extras = iter(EXTRA_COLOURS)
    return {n: (labels.get(n, n.upper()), PAPER_COLOURS.get(n) or next(extras)) for n in names}


def write_robustness_figure(study: dict, out: Path) -> Path:
    """robustness.png: one panel per factor, RMS position error vs level (log y), a line
    per controller; a failure is a cross on the panel's top edge; the randomized presets
    show the mean and the standard deviation over the episodes."""
    plt = _pyplot()
    style = controller_style(study["controllers"])
    factors = study["factors"]
    fig, axes = plt.subplots(2, 4, figsize=(16, 8.5), sharey=True, layout="constrained")
    flat = axes.ravel()
    offsets = np.linspace(-0.12, 0.12, len(style))  # keep coinciding points apart
    for ax, factor in zip(flat, factors):
        x = np.arange(len(factor["cells"]))
        for k, (name, (label, colour)) in enumerate(style.items()):
            cells = [c["results"][name] for c in factor["cells"]]
            y = np.array([np.nan if c["rms_position_mm"] is None else c["rms_position_mm"]
                          for c in cells])  # fmt: skip
            err = np.array([c["rms_position_mm_std"] or 0.0 for c in cells])
            ax.errorbar(x + offsets[k], y, yerr=np.where(err > 0, err, np.nan), color=colour,
                        marker="o", ms=4, lw=1.3, capsize=3, label=label)  # fmt: skip
            failed = [i for i, c in enumerate(cells) if c["failures"]]
            ax.plot(x[failed] + offsets[k], np.full(len(failed), 0.97), "x", color=colour,
                    ms=9, mew=2, transform=ax.get_xaxis_transform())  # fmt: skip
        ax.set_yscale("log")
        ax.set_xticks(x, factor["labels"])
        ax.set(xlabel=factor["title"])
        ax.set_title(factor["name"].replace("_", " "), fontsize=11)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel("RMS position error [mm]")
    legend_ax = flat[len(factors)]
    legend_ax.axis("off")
    handles, labels = flat[0].get_legend_handles_labels()
    handles.append(plt.Line2D([], [], color="grey", marker="x", ls="", ms=9, mew=2))
    labels.append("x at the top: the run fails (any episode)")
    legend_ax.legend(handles, labels, loc="center", fontsize=10, frameon=False)
    for ax in flat[len(factors) + 1 :]:
        ax.axis("off")
    fig.suptitle(
        f"Robustness on the paper's scenario ({study['duration']:g} s, 15 sin t Nm): one factor "
        f"at a time, and the presets ({study['n_episodes_randomized']} seeded episodes, "
        "mean +- std)"
    )
    path = out / "robustness.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _robustness_entry(cell: dict) -> str:
    """A table cell: RMS [mm] (peak applied torque [Nm]), mean +- std when randomized, and
    the failures (reason, time)."""
    n, fails = cell["n_episodes"], cell["failures"]
    text = ""
    if cell["rms_position_mm"] is not None:
        text = f"{cell['rms_position_mm']:.2f}"
        if n > 1:
            text += f" ± {cell['rms_position_mm_std']:.2f}"
        text += f" ({cell['peak_torque_nm']:.0f} Nm)"
    if fails:
        times = [f["t"] for f in fails]
        when = f"{min(times):.2f}" + (f"-{max(times):.2f}" if len(fails) > 1 else "")
        reasons = "/".join(sorted({f["reason"] for f in fails}))
        count = f"{len(fails)}/{n} " if n > 1 else ""
        text += ("; " if text else "") + f"**{count}fails**: {reasons} at {when} s"
    return text


def robustness_markdown(study: dict) -> list[str]:
    """The robustness section of claims.md: how it was run, the table, the ordering."""
    style = controller_style(study["controllers"])
    lines = [
        "## Robustness",
        "",
        f"Paper scenario ({study['duration']:g} s, 15 sin t Nm on each joint, start at rest), "
        "one realism factor at a time, then the presets (`studies.robustness`; numbers in "
        "`robustness.json`). Every registered law with its default configuration and a zero "
        "residual (`run_closed_loop`), and the shipped PPO residual on AFCAIL (trained on the "
        "ideal robot; run in the env with the same options). Each entry: RMS position error "
        "[mm] over 0 < t <= 5 s (peak applied torque [Nm]); a run that ends in a physics "
        "failure is reported as such, with its reason and time. Friction *nominal* = the "
        "`realistic` preset's (motors 0.05 Nm s/rad + 0.5 Nm Coulomb, passive joints 0.001 "
        "Nm s/rad + 0.01 Nm), 2x doubles it; payload: a point mass at the platform centre "
        "from the start; accelerometer noise: white, no low-pass. Presets as defined, and "
        "*realistic+rand* with its per-episode randomization (`randomize=True`, as "
        "`RRR3TrackRealistic-v0`), each over "
        f"{study['n_episodes_randomized']} episodes seeded "
        f"{study['seed']}..{study['seed'] + study['n_episodes_randomized'] - 1} (the noise "
        "differs per seed; with +rand the robot too): mean ± std (ddof 0) over the episodes "
        "that completed. No randomized *harsh*: the randomization's ranges are absolute (its "
        "80-120 Nm limit and 0-2 ms latencies would replace harsh's 50 Nm and 3 / 2 ms). "
        f"Ran in {study['seconds']:.0f} s.",
        "",
    ]
    if study.get("policy_note"):
        lines += [f"**{study['policy_note']}**", ""]
    by_cell = {(r["factor"], r["label"]): r for r in ordering(study)}
    last = {(r["factor"], r["label"]): r for r in ordering(study, "last_second_rms_position_mm")}
    head = [style[c][0] for c in study["controllers"]]
    lines += [
        "| factor | level | " + " | ".join(head) + " | PID > AFC > AFCAIL (whole run / last s) |",
        "|---|---|" + "---|" * len(head) + "---|",
    ]
    for factor in study["factors"]:
        for cell in factor["cells"]:
            key = ("ideal", "robot") if cell["ideal"] else (factor["name"], cell["label"])
            verdict = " / ".join("holds" if d[key]["holds"] else "breaks" for d in (by_cell, last))
            entries = [_robustness_entry(cell["results"][c]) for c in study["controllers"]]
            lines.append(f"| {factor['title']} | {cell['label']} | " + " | ".join(entries)
                         + f" | {verdict} |")  # fmt: skip
    lines += ["", "Where the paper's ordering of the errors (PID worst, AFCAIL best) holds:", ""]
    lines += [f"- {sentence}" for sentence in ordering_statement(study)]
    lines += ["", "![robustness](robustness.png)", ""]
    return lines


# --- report -----------------------------------------------------------------------------------


def _fmt_list(values, digits=1) -> str:
    return "[" + ", ".join(f"{v:.{digits}f}" for v in values) + "]"


def write_report(claims: list[dict], table: list[dict], figures: list[Path], out: Path,
                 robustness: dict | None = None) -> None:  # fmt: skip
    """claims.md (tables + figures) and claims.json; with ``robustness`` (a
    :func:`studies.robustness.run_study` result) its section after the claims and
    robustness.json."""
    lines = [
        "# Reproduction of the paper's claims",
        "",
        "Generated by `python scripts/reproduce.py --out " + str(out) + "`: exact closed-chain "
        "model, RK4 at 1 ms, paper path (Eqs. 14-15, phi_d = -pi/2), 15 sin t Nm on each joint, "
        "start at rest. Controllers: `controllers/` (AFC: one-sample delay, crude IN = 0.16 kg "
        "m^2; AFCAIL: Eq. 13 over 0.1 s learning intervals, see controllers/afcail.py).",
        "",
        "## Claims",
        "",
        "| id | figure | claim | criterion | measured | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims:
        cells = [c["id"], c["figure"], c["claim"], c["criterion"], c["measured"]]
        cells = [cell.replace("|", "\\|") for cell in cells]  # |torque| inside a table cell
        lines.append("| " + " | ".join(cells) + f" | **{c['verdict']}** |")
    if robustness is not None:
        lines += ["", *robustness_markdown(robustness)]
    lines += [
        "",
        "## Errors and torques per controller",
        "",
        "Whole 0-5 s run unless marked; joint errors RMS over time and joints; peak torques "
        f"per joint over the whole run and after the {START_UP} s start-up.",
        "",
        "| controller | disturbance | RMS pos [mm] | peak pos [mm] | last-s RMS pos [mm] | "
        "RMS orient [mrad] | peak orient [mrad] | RMS joint [mrad] | RMS joint per joint "
        "[mrad] | last-s RMS joint [mrad] | peak torque [Nm] | peak torque after start-up [Nm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        lines.append(
            f"| {r['controller']} | {r['disturbance']} | {r['rms_position_mm']:.2f} | "
            f"{r['peak_position_mm']:.2f} | {r['last_second_rms_position_mm']:.2f} | "
            f"{r['rms_orientation_mrad']:.2f} | {r['peak_orientation_mrad']:.1f} | "
            f"{r['rms_joint_mrad']:.2f} | {_fmt_list(r['rms_joint_mrad_per_joint'], 2)} | "
            f"{r['last_second_rms_joint_mrad']:.2f} | {_fmt_list(r['peak_torque_nm'])} | "
            f"{_fmt_list(r['peak_torque_after_start_up_nm'])} |"
        )
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{p.stem}]({p.name})" for p in figures]
    (out / "claims.md").write_text("\n".join(lines) + "\n")
    payload = {"claims": claims, "metrics": table}
    write_json(out / "claims.json", payload)
    if robustness is not None:
        write_json(out / "robustness.json", robustness)


def main(args: Args, results: dict | None = None, robustness: dict | None = None) -> dict:
    """Simulate every case (unless ``results`` of :func:`simulate` are given) and, with
    ``args.robustness``, the robustness study (unless ``robustness``, a
    :func:`~studies.robustness.run_study` result, is given); write the figures and the
    claims; returns the claims, the metrics, the figure paths and the study (or None)."""
    start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    if results is None:
        print(f"simulating {len(all_cases())} cases ...")
        results = simulate(verbose=True)
    claims = evaluate_claims(results)
    table = metrics_table(results)
    if args.robustness and robustness is None:
        print("robustness study ...")
        robustness = run_study(verbose=True)
        print(f"  robustness study: {robustness['seconds']:.1f} s")
    if not args.robustness:
        robustness = None
    figures = write_figures(results, args.out) if args.figures else []
    if robustness is not None and args.figures:
        write_robustness_figure(robustness, args.out)  # shown in its own section
    write_report(claims, table, figures, args.out, robustness)
    for c in claims:
        print(f"  {c['id']:5s} {c['verdict']:14s} {c['measured']}")
    print(f"wrote {len(figures)} figures, claims.md, claims.json to {args.out} "
          f"in {time.perf_counter() - start:.1f} s")  # fmt: skip
    if robustness is not None:
        for sentence in ordering_statement(robustness):
            print(f"  {sentence}")
    return {"claims": claims, "metrics": table, "figures": figures, "robustness": robustness}


def parse_args(argv=None) -> Args:
    """Args from the command line; the field docstrings above are the --help text."""
    return parse_dataclass_args(Args, argv, __doc__.split("\n\n")[0])


if __name__ == "__main__":
    main(parse_args())
