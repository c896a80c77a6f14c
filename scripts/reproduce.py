"""Reproduce the paper's results (Figs. 10-18) and check each of its claims, in one command.

    python scripts/reproduce.py --out results/

Simulates the paper's cases on the exact closed-chain model (RK4 at 1 ms, Section 4: the
pulsating path of Eqs. 14-15 at phi_d = -pi/2, the disturbance 15 sin t Nm on each joint,
start at rest on the path) with PID, AFC (crude constant IN) and AFCAIL (IN learned by
Eq. 13 with the stopping criterion), and writes into ``--out``:

- ``fig10_*.png`` ... ``fig18_*.png``: the counterparts of the paper's Figs. 10-18, plus
  ``extra_*.png`` (errors of every controller, retriggering, random initial IN, Eq. 13 read
  literally);
- ``claims.md`` / ``claims.json``: every claim of the paper with the measured numbers and
  "holds" / "does not hold", and a table of RMS / peak position, orientation and joint
  errors and peak torques per controller, with and without the disturbance.

The controller choices (how the AFC loop is broken, how Eq. 13 is discretized) are
documented in :mod:`controllers.afc` and :mod:`controllers.afcail`. ``simulate``,
``evaluate_claims`` and ``main`` are imported by ``tests/test_reproduction.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers import AFC, AFCAIL, PID, AFCAILConfig
from rrr3_gym import RRR3Params
from rrr3_gym._cli import parse_args as parse_dataclass_args
from rrr3_gym._cli import write_json
from rrr3_gym.closed_loop import run_closed_loop, summarize
from rrr3_gym.disturbances import RETRIGGER_TIME
from rrr3_gym.trajectories import PAPER, Pulsating, Trajectory


@dataclass
class Args:
    out: Path = Path("results")
    """folder for the PNG figures, claims.md and claims.json (created if missing)"""
    figures: bool = True
    """write the PNG figures too (--no-figures: only claims.md and claims.json)"""


DURATION = 5.0
"""[s] one period of the paper's path (Section 4: 0 <= t <= 5 s)."""
LONG_DURATION = 10.0
"""[s] runs where something changes after one period (retriggering)."""
DT = 1e-3
"""[s] physics and control step (the paper's 1 ms loop)."""
LAST_SECOND = (4.0, 5.0)
"""[s] window of the converged errors ("as time increases", Figs. 15-16)."""
START_UP = 0.5
"""[s] start-up transient (start at rest while the reference moves at 0.63 m/s)."""
INPUT_CHANGE_AMPLITUDE = (0.1, 0.12)
"""[m] path amplitudes after the input change at 5 s: y amplitude 0.1 -> 0.12 m (+20%)."""
PARAMS = RRR3Params()
GOAL = AFCAILConfig().goal


class SwitchedTrajectory(Trajectory):
    """``before`` for ``t < time`` [s], ``after`` from then on: a new *input* during a run
    (paper, Sec. 3.2: "until another different disturbance or input is applied")."""

    def __init__(self, time: float, before: Trajectory, after: Trajectory) -> None:
        self.time, self.before, self.after = time, before, after
        self.period = None

    def _select(self, method: str, t: np.ndarray) -> np.ndarray:
        late = (t >= self.time)[..., None]
        return np.where(late, getattr(self.after, method)(t), getattr(self.before, method)(t))

    def _pose(self, t):
        return self._select("pose", t)

    def _velocity(self, t):
        return self._select("velocity", t)

    def _acceleration(self, t):
        return self._select("acceleration", t)


# The pose is continuous at 5 s (sin(2 pi 5) = 0), the y velocity steps by 20%.
INPUT_CHANGE = SwitchedTrajectory(
    RETRIGGER_TIME, PAPER, Pulsating(amplitude=INPUT_CHANGE_AMPLITUDE)
)


def _run(controller, disturbance, duration=DURATION, trajectory=PAPER, **options) -> dict:
    return run_closed_loop(PARAMS, controller, trajectory, disturbance, duration, DT, **options)


# name -> (description, what it needs, how to run it from the results so far)
CASES: dict[str, tuple[str, tuple[str, ...], Callable[[dict], dict]]] = {
    "pid_none": ("PID, no disturbance (Fig. 10)", (), lambda r: _run(PID(), "none")),
    "pid_paper": ("PID, 15 sin t (Fig. 11)", (), lambda r: _run(PID(), "paper")),
    "afc_none": ("AFC, crude IN = 0.16, no disturbance", (), lambda r: _run(AFC(), "none")),
    "afc_paper": ("AFC, crude IN = 0.16, 15 sin t (Fig. 12)", (), lambda r: _run(AFC(), "paper")),
    "afc_initial_paper": (
        "AFC, constant IN = [1, 0.2, 0.3] (AFCAIL's start), 15 sin t",
        (),
        lambda r: _run(AFC(inertia=AFCAILConfig().initial_inertia), "paper"),
    ),
    "afcail_none": ("AFCAIL, no disturbance", (), lambda r: _run(AFCAIL(), "none")),
    "afcail_paper": ("AFCAIL, 15 sin t (Figs. 13-16, 18)", (), lambda r: _run(AFCAIL(), "paper")),
    "afc_learned_paper": (
        "AFC with AFCAIL's learned IN from the start, 15 sin t (Fig. 17)",
        ("afcail_paper",),
        lambda r: _run(AFC(inertia=r["afcail_paper"]["IN"][-1]), "paper"),
    ),
    "afcail_retrigger": (
        "AFCAIL, 15 sin t then 30 sin t + 5 from 5 s ('retrigger'), 10 s",
        (),
        lambda r: _run(AFCAIL(), "retrigger", LONG_DURATION),
    ),
    "afcail_input_change": (
        "AFCAIL, 15 sin t, path y amplitude 0.1 -> 0.12 m at 5 s, 10 s",
        (),
        lambda r: _run(AFCAIL(), "paper", LONG_DURATION, trajectory=INPUT_CHANGE),
    ),
    "afcail_random": (
        "AFCAIL from 4 seeded random initial IN in [0.2, 0.6] (one batch), 15 sin t",
        (),
        lambda r: _run(AFCAIL(num_robots=4, initial_inertia="random", seed=0), "paper"),
    ),
    "afcail_literal": (
        "AFCAIL, Eq. 13 literally at every 1 ms sample, 15 sin t",
        (),
        lambda r: _run(AFCAIL(config=AFCAILConfig.literal()), "paper", on_failure="truncate"),
    ),
    "afcail_continuous": (
        "AFCAIL, Eq. 13 as a continuous-time law (gains x dt), 15 sin t",
        (),
        lambda r: _run(
            AFCAIL(config=AFCAILConfig(mode="continuous", inertia_bounds=None)), "paper"
        ),
    ),
}


def simulate(names=None, verbose: bool = False) -> dict[str, dict]:
    """Run the cases ``names`` (default all of :data:`CASES`) and what they need; returns
    name -> :func:`~rrr3_gym.closed_loop.run_closed_loop` result."""
    names = list(CASES) if names is None else list(names)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise ValueError(f"unknown case(s) {unknown}; expected some of {list(CASES)}")
    results: dict[str, dict] = {}

    def run(name: str) -> None:
        if name in results:
            return
        description, needs, fn = CASES[name]
        for dep in needs:
            run(dep)
        start = time.perf_counter()
        results[name] = fn(results)
        if verbose:
            print(f"  {name:20s} {time.perf_counter() - start:5.2f} s  {description}")

    for name in names:
        run(name)
    return results


# --- measurements -----------------------------------------------------------------------------


def learning_phases(result: dict) -> dict:
    """When AFCAIL's learning stopped and restarted [s] (first robot of a batch)."""
    learning = np.asarray(result["learning"])
    learning = learning if learning.ndim == 1 else learning[:, 0]
    t = result["t"]
    edges = np.flatnonzero(np.diff(learning.astype(int)))
    stops = [round(float(t[k + 1]), 6) for k in edges if learning[k] and not learning[k + 1]]
    starts = [round(float(t[k + 1]), 6) for k in edges if not learning[k] and learning[k + 1]]
    return {
        "stops": stops,
        "restarts": starts,
        "first_stop": stops[0] if stops else None,
        "learning_at_end": bool(learning[-1]),
    }


def metrics_table(results: dict) -> list[dict]:
    """Per controller and disturbance: errors over the whole run and the last second, peak
    torques over the whole run and after the start-up."""
    rows = []
    for name, label in (
        ("pid_none", "PID"),
        ("pid_paper", "PID"),
        ("afc_none", "AFC (IN = 0.16)"),
        ("afc_paper", "AFC (IN = 0.16)"),
        ("afc_initial_paper", "AFC (IN = [1, 0.2, 0.3])"),
        ("afcail_none", "AFCAIL"),
        ("afcail_paper", "AFCAIL"),
        ("afc_learned_paper", "AFC (learned IN)"),
    ):
        if name not in results:
            continue
        r = results[name]
        whole, last = summarize(r), summarize(r, *LAST_SECOND)
        after = summarize(r, START_UP)
        rows.append(
            {
                "case": name,
                "controller": label,
                "disturbance": "none" if name.endswith("_none") else "15 sin t",
                "rms_position_mm": 1e3 * float(whole["rms_position_error"]),
                "peak_position_mm": 1e3 * float(whole["peak_position_error"]),
                "last_second_rms_position_mm": 1e3 * float(last["rms_position_error"]),
                "rms_orientation_mrad": 1e3 * float(whole["rms_orientation_error"]),
                "peak_orientation_mrad": 1e3 * float(whole["peak_orientation_error"]),
                "rms_joint_mrad": 1e3 * float(whole["rms_joint_error"]),
                "rms_joint_mrad_per_joint": (1e3 * whole["rms_joint_error_per_joint"]).tolist(),
                "last_second_rms_joint_mrad": 1e3 * float(last["rms_joint_error"]),
                "peak_torque_nm": whole["peak_torque_per_joint"].tolist(),
                "peak_torque_after_start_up_nm": after["peak_torque_per_joint"].tolist(),
            }
        )
    return rows


def _claim(cid, figure, claim, criterion, measured, holds, numbers) -> dict:
    return {
        "id": cid,
        "figure": figure,
        "claim": claim,
        "criterion": criterion,
        "measured": measured,
        "verdict": "holds" if holds else "does not hold",
        "numbers": numbers,
    }


def evaluate_claims(results: dict) -> list[dict]:
    """The paper's claims (Section 4, Figs. 10-18, Conclusion), each with the measured
    numbers and a verdict. Needs every case of :data:`CASES`."""
    s = {name: summarize(r) for name, r in results.items() if r["failure"] is None}
    last = {name: summarize(r, *LAST_SECOND) for name, r in results.items() if r["failure"] is None}
    after = {name: summarize(r, START_UP) for name, r in results.items() if r["failure"] is None}

    def mm(x):
        return 1e3 * float(np.max(x))

    out = []
    pid0, pid = s["pid_none"], s["pid_paper"]
    out.append(
        _claim(
            "C1",
            "Fig. 10",
            "PID alone gives a basic, stable tracking response without disturbance.",
            "the run completes and the peak position error stays below 50 mm",
            f"stable; position error RMS {mm(pid0['rms_position_error']):.1f} mm, "
            f"peak {mm(pid0['peak_position_error']):.1f} mm",
            results["pid_none"]["failure"] is None and pid0["peak_position_error"] < 0.05,
            {
                "rms_position_mm": mm(pid0["rms_position_error"]),
                "peak_position_mm": mm(pid0["peak_position_error"]),
            },
        )
    )
    ratio_pos = float(pid["rms_position_error"] / pid0["rms_position_error"])
    out.append(
        _claim(
            "C2a",
            "Figs. 10-11",
            "Under the harmonic disturbance the PID's Cartesian trajectory is much distorted "
            "(wavy profile, large fluctuating error).",
            "RMS position error with the disturbance >= 1.5x without",
            f"RMS position error {mm(pid0['rms_position_error']):.1f} -> "
            f"{mm(pid['rms_position_error']):.1f} mm (x{ratio_pos:.2f}); peak "
            f"{mm(pid0['peak_position_error']):.1f} -> {mm(pid['peak_position_error']):.1f} mm. "
            "The equal torque on the three joints mostly rotates the platform (C2b).",
            ratio_pos >= 1.5,
            {"ratio_rms_position": ratio_pos},
        )
    )
    ratio_joint = float(pid["rms_joint_error"] / pid0["rms_joint_error"])
    out.append(
        _claim(
            "C2b",
            "Figs. 10-11",
            "The disturbance degrades PID tracking (seen in the joint and orientation errors).",
            "RMS joint error with the disturbance >= 2x without",
            f"RMS joint error {mm(pid0['rms_joint_error']):.1f} -> {mm(pid['rms_joint_error']):.1f}"
            f" mrad (x{ratio_joint:.1f}); orientation error RMS "
            f"{mm(pid0['rms_orientation_error']):.1f} -> {mm(pid['rms_orientation_error']):.1f} "
            f"mrad, peak {mm(pid['peak_orientation_error']):.0f} mrad",
            ratio_joint >= 2.0,
            {"ratio_rms_joint": ratio_joint},
        )
    )
    afc = s["afc_paper"]
    ratio_afc = float(afc["rms_joint_error"] / pid["rms_joint_error"])
    out.append(
        _claim(
            "C3",
            "Fig. 12",
            "AFC in series with the PID rejects the disturbance, compared with PID alone.",
            "AFC's RMS joint error < 0.5x PID's under the disturbance",
            f"RMS joint error {mm(afc['rms_joint_error']):.2f} vs PID "
            f"{mm(pid['rms_joint_error']):.1f} mrad (x{ratio_afc:.3f}); position RMS "
            f"{mm(afc['rms_position_error']):.2f} vs {mm(pid['rms_position_error']):.1f} mm",
            ratio_afc < 0.5,
            {"ratio_rms_joint": ratio_afc},
        )
    )
    out.append(
        _claim(
            "C4",
            "Fig. 12",
            "With a constant (crude) IN the AFC's tracking error remains relatively large.",
            "AFC's RMS position error (crude IN = 0.16) above the 1 mm goal",
            f"RMS position error {mm(afc['rms_position_error']):.2f} mm (IN = 0.16); "
            f"{mm(s['afc_initial_paper']['rms_position_error']):.2f} mm with IN = [1, 0.2, 0.3]",
            afc["rms_position_error"] > GOAL,
            {"rms_position_mm": mm(afc["rms_position_error"])},
        )
    )
    il = results["afcail_paper"]
    phases = learning_phases(il)
    in0, in_end = il["IN"][0], il["IN"][-1]
    out.append(
        _claim(
            "C5",
            "Fig. 13",
            "The IL algorithm changes IN over time and stops once the error goal is met.",
            "IN moves by > 0.1 kg m^2 on some joint and learning stops before 5 s",
            f"IN {np.round(in0, 3).tolist()} -> {np.round(in_end, 3).tolist()} kg m^2; learning "
            f"stops at t = {phases['first_stop']} s"
            + (
                f" (IN on joint(s) {np.flatnonzero(in_end <= 0.05 + 1e-12) + 1} ends at the "
                "0.05 kg m^2 projection bound)"
                if np.any(in_end <= 0.05 + 1e-12)
                else ""
            ),
            float(np.max(np.abs(in_end - in0))) > 0.1 and phases["first_stop"] is not None,
            {"IN_initial": in0.tolist(), "IN_final": in_end.tolist(), **phases},
        )
    )
    il_last = last["afcail_paper"]
    out.append(
        _claim(
            "C6",
            "Figs. 14-16",
            "Under AFCAIL the tracking error converges to the goal as time increases.",
            "last-second (4-5 s) RMS position error <= 1 mm",
            f"last second: RMS position {mm(il_last['rms_position_error']):.2f} mm, peak "
            f"{mm(il_last['peak_position_error']):.2f} mm, RMS joint "
            f"{mm(il_last['rms_joint_error']):.2f} mrad (first second: RMS position "
            f"{mm(summarize(il, 0.0, 1.0)['rms_position_error']):.2f} mm)",
            il_last["rms_position_error"] <= GOAL,
            {
                "last_second_rms_position_mm": mm(il_last["rms_position_error"]),
                "last_second_peak_position_mm": mm(il_last["peak_position_error"]),
            },
        )
    )
    lp, la, li = (
        mm(last["pid_paper"]["rms_position_error"]),
        mm(last["afc_paper"]["rms_position_error"]),
        mm(il_last["rms_position_error"]),
    )
    lj = [mm(last[n]["rms_joint_error"]) for n in ("pid_paper", "afc_paper", "afcail_paper")]
    out.append(
        _claim(
            "C7a",
            "Figs. 11, 12, 16",
            "AFCAIL < AFC < PID in tracking error under the disturbance (converged).",
            "last-second RMS position and joint errors ordered AFCAIL < AFC < PID",
            f"last second RMS position: AFCAIL {li:.2f} < AFC {la:.2f} < PID {lp:.1f} mm; "
            f"joint: {lj[2]:.2f} < {lj[1]:.2f} < {lj[0]:.1f} mrad",
            li < la < lp and lj[2] < lj[1] < lj[0],
            {"last_second_rms_position_mm": [li, la, lp], "last_second_rms_joint_mrad": lj},
        )
    )
    wp, wa, wi = (
        mm(s[n]["rms_position_error"]) for n in ("pid_paper", "afc_paper", "afcail_paper")
    )
    wa0 = mm(s["afc_initial_paper"]["rms_position_error"])
    out.append(
        _claim(
            "C7b",
            "Figs. 11, 12, 16",
            "AFCAIL < AFC < PID in tracking error under the disturbance (whole 5 s run).",
            "whole-run RMS position error ordered AFCAIL < AFC (crude IN) < PID",
            f"whole run RMS position: AFCAIL {wi:.2f}, AFC {wa:.2f} (IN = 0.16), PID {wp:.1f} mm;"
            f" AFCAIL pays for learning from IN = [1, 0.2, 0.3] in the first ~2 s (AFC with that"
            f" constant IN: {wa0:.2f} mm)",
            wi < wa < wp,
            {"rms_position_mm": [wi, wa, wp], "afc_initial_in_rms_position_mm": wa0},
        )
    )
    fl = s["afc_learned_paper"]
    out.append(
        _claim(
            "C8",
            "Fig. 17",
            "AFC with the learned ('optimised') IN from the start tracks better than AFCAIL, "
            "whose start is distorted by the initial IN.",
            "whole-run RMS position error of AFC(learned IN) < AFCAIL's",
            f"whole run RMS position {mm(fl['rms_position_error']):.2f} vs AFCAIL {wi:.2f} mm; "
            f"peak torque {np.max(fl['peak_torque_per_joint']):.0f} Nm (start-up)",
            fl["rms_position_error"] < s["afcail_paper"]["rms_position_error"],
            {
                "rms_position_mm": mm(fl["rms_position_error"]),
                "peak_torque_nm": fl["peak_torque_per_joint"].tolist(),
            },
        )
    )
    tp, ti = pid["peak_torque_per_joint"], s["afcail_paper"]["peak_torque_per_joint"]
    out.append(
        _claim(
            "C9a",
            "Fig. 18",
            "AFCAIL needs lower peak joint torques than PID (whole run).",
            "AFCAIL's peak |torque| below PID's on every joint, 0-5 s",
            f"peak |torque| PID {np.round(tp, 1).tolist()} Nm, AFCAIL {np.round(ti, 1).tolist()} "
            "Nm: AFCAIL's peaks come from the AFC start-up transient (start at rest)",
            bool(np.all(ti < tp)),
            {"pid_peak_nm": tp.tolist(), "afcail_peak_nm": ti.tolist()},
        )
    )
    tp2 = after["pid_paper"]["peak_torque_per_joint"]
    ti2 = after["afcail_paper"]["peak_torque_per_joint"]
    out.append(
        _claim(
            "C9b",
            "Fig. 18",
            "PID's torques are much higher than AFCAIL's (after the start-up).",
            f"AFCAIL's peak |torque| <= 0.8x PID's on every joint, {START_UP}-5 s",
            f"peak |torque| PID {np.round(tp2, 1).tolist()} Nm, AFCAIL "
            f"{np.round(ti2, 1).tolist()} Nm (ratio {np.round(ti2 / tp2, 2).tolist()}): both "
            "mostly carry the same 15 Nm disturbance plus the inertial torques",
            bool(np.all(ti2 <= 0.8 * tp2)),
            {"pid_peak_nm": tp2.tolist(), "afcail_peak_nm": ti2.tolist()},
        )
    )
    rt = results["afcail_retrigger"]
    rp = learning_phases(rt)
    after_change = summarize(rt, RETRIGGER_TIME)
    restarted = [t for t in rp["restarts"] if t >= RETRIGGER_TIME]
    stopped_again = [t for t in rp["stops"] if restarted and t > restarted[0]]
    out.append(
        _claim(
            "C10a",
            "Sec. 3.2, 4, Conclusion",
            "A new disturbance retriggers the learning, which then stops again.",
            "with 15 sin t -> 30 sin t + 5 Nm at 5 s: learning restarts after 5 s and stops again",
            f"learning stopped at {rp['first_stop']} s and never restarted: after the change the "
            f"peak position error is {mm(after_change['peak_position_error']):.2f} mm (< 1 mm "
            "goal). AFC cancels any joint torque disturbance at its fixed point (the PID then "
            "sees a plant of inertia IN), so the error does not depend on the disturbance.",
            bool(restarted and stopped_again),
            {"restarts_after_change": restarted, "stops": rp["stops"],
             "peak_position_after_change_mm": mm(after_change["peak_position_error"])},
        )
    )  # fmt: skip
    ic = results["afcail_input_change"]
    ip = learning_phases(ic)
    i_restart = [t for t in ip["restarts"] if t >= RETRIGGER_TIME]
    i_stop = [t for t in ip["stops"] if i_restart and t > i_restart[0]]
    ic_last = summarize(ic, LONG_DURATION - 1.0)
    out.append(
        _claim(
            "C10b",
            "Sec. 3.2 (supplementary)",
            "A new input retriggers the learning, which then stops again.",
            "path y amplitude 0.1 -> 0.12 m at 5 s: learning restarts after 5 s, stops again, "
            "and the last-second RMS error is <= 1 mm",
            f"restarts at {i_restart[:3]} s ..., last stop at "
            f"{i_stop[-1] if i_stop else None} s, learning at the end: {ip['learning_at_end']}; "
            f"IN {np.round(ic['IN'][-1], 3).tolist()}; last-second RMS position "
            f"{mm(ic_last['rms_position_error']):.2f} mm",
            bool(i_restart and i_stop and not ip["learning_at_end"])
            and ic_last["rms_position_error"] <= GOAL,
            {"restarts": ip["restarts"], "stops": ip["stops"],
             "last_second_rms_position_mm": mm(ic_last["rms_position_error"])},
        )
    )  # fmt: skip
    rnd = results["afcail_random"]
    rnd_last = summarize(rnd, *LAST_SECOND)
    out.append(
        _claim(
            "C11",
            "Sec. 4 (Fig. 13 text)",
            "IL converges from randomly selected initial IN values.",
            "4 seeded random initial IN in [0.2, 0.6]: each last-second RMS position error <= 1 mm",
            f"initial IN {np.round(rnd['IN'][0], 2).tolist()}; last-second RMS position "
            f"{np.round(1e3 * rnd_last['rms_position_error'], 2).tolist()} mm, peak "
            f"{np.round(1e3 * rnd_last['peak_position_error'], 2).tolist()} mm",
            bool(np.all(rnd_last["rms_position_error"] <= GOAL)),
            {"last_second_rms_position_mm": (1e3 * rnd_last["rms_position_error"]).tolist()},
        )
    )
    lit, cont = results["afcail_literal"], results["afcail_continuous"]
    fail = lit["failure"]
    out.append(
        _claim(
            "C12",
            "Eq. 13 (reading)",
            "Eq. 13 read literally (k = every 1 ms sample, signed joint error, printed gains) "
            "learns IN in a stable loop.",
            "the 5 s run completes",
            (
                f"fails at t = {fail['t']:.3f} s ({fail['reason']}); IN reached "
                f"{np.round(lit['IN'][-1], 1).tolist()} kg m^2"
                if fail
                else "completes"
            )
            + f". As a continuous-time law (gains x dt) IN moves by at most "
            f"{float(np.max(np.abs(cont['IN'] - cont['IN'][0]))):.4f} kg m^2 in 5 s.",
            fail is None,
            {
                "failure": fail,
                "continuous_max_IN_change": float(np.max(np.abs(cont["IN"] - cont["IN"][0]))),
            },
        )
    )
    return out


# --- figures ----------------------------------------------------------------------------------

JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def write_figures(results: dict, out: Path) -> list[Path]:
    """The counterparts of Figs. 10-18 and the extra figures as PNG files in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["figure.constrained_layout.use"] = True  # no label overlaps between panels

    written: list[Path] = []

    def save(fig, name: str) -> None:
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    def path_figure(name, case, title):
        r = results[case]
        fig, axes = plt.subplots(1, 3, figsize=(14, 4), gridspec_kw={"width_ratios": [1.1, 1, 1]})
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
        save(fig, name)

    path_figure("fig10_pid_no_disturbance.png", "pid_none", "Fig. 10: PID, no disturbance")
    path_figure("fig11_pid_disturbance.png", "pid_paper", "Fig. 11: PID, 15 sin t Nm")
    path_figure("fig12_afc_disturbance.png", "afc_paper", "Fig. 12: AFC (IN = 0.16), 15 sin t")
    path_figure("fig16_afcail_disturbance.png", "afcail_paper", "Fig. 16: AFCAIL, 15 sin t")
    path_figure(
        "fig17_afc_learned_inertia.png", "afc_learned_paper", "Fig. 17: AFC, learned IN, 15 sin t"
    )

    def shade_learning(ax, r):
        learning = np.asarray(r["learning"])
        learning = learning if learning.ndim == 1 else learning[:, 0]
        ax.fill_between(
            r["t"], 0, 1, where=learning, color="gold", alpha=0.25, lw=0,
            transform=ax.get_xaxis_transform(), label="learning",
        )  # fmt: skip

    def inertia_panels(axes, r, title):
        shade_learning(axes[0], r)
        for j in range(3):
            axes[0].plot(r["t"], r["IN"][:, j], color=JOINT_COLOURS[j], label=f"IN{j + 1}")
        axes[0].set(ylabel="IN [kg m^2]", title=title)
        axes[0].legend(fontsize=8, loc="upper right")
        shade_learning(axes[1], r)
        axes[1].semilogy(r["t"], 1e3 * np.maximum(r["position_error"], 1e-6), "r-", lw=0.8)
        axes[1].axhline(1e3 * GOAL, color="k", ls=":", lw=1, label="1 mm goal")
        axes[1].set(xlabel="t [s]", ylabel="position error [mm]")
        axes[1].legend(fontsize=8, loc="upper right")
        for a in axes:
            a.grid(alpha=0.3)

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    il = results["afcail_paper"]
    stop = learning_phases(il)["first_stop"]
    inertia_panels(axes, il, f"Fig. 13: IN learned by Eq. 13 (learning stops at {stop} s)")
    save(fig, "fig13_inertia_learning.png")

    def per_joint_figure(name, title, ylabel, curves):
        """One panel per joint; ``curves``: (t, values (T, 3), label, style), style
        ``None`` meaning the joint's colour."""
        fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for j, ax in enumerate(axes):
            for t, values, label, style in curves:
                kw = {"color": JOINT_COLOURS[j], "lw": 1} if style is None else style
                ax.plot(t, values[:, j], label=label, **kw)
            ax.set(ylabel=ylabel.format(j=j + 1))
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[0].set_title(title)
        axes[-1].set_xlabel("t [s]")
        save(fig, name)

    afc = results["afc_paper"]
    per_joint_figure(
        "fig14_afcail_joint_motion.png",
        "Fig. 14: joint motion under AFCAIL, 15 sin t",
        "theta{j} [rad]",
        [
            (il["t"], il["theta_d"], "desired", {"color": "k", "ls": "--", "lw": 1}),
            (il["t"], il["theta"], "actual", None),
        ],
    )
    per_joint_figure(
        "fig15_afcail_joint_errors.png",
        "Fig. 15: joint tracking errors, AFCAIL vs AFC, 15 sin t",
        "e{j} [mrad]",
        [
            (afc["t"], 1e3 * afc["joint_error"], "AFC (IN = 0.16)", {"color": "grey", "lw": 0.8}),
            (il["t"], 1e3 * il["joint_error"], "AFCAIL", None),
        ],
    )

    fig, axes = plt.subplots(
        3, 2, figsize=(13, 7), sharex="col", gridspec_kw={"width_ratios": [3, 1]}
    )
    pid = results["pid_paper"]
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
    save(fig, "fig18_torques.png")

    fig, axes = plt.subplots(2, 2, figsize=(13, 7), sharex=True)
    for col, dist in enumerate(("none", "paper")):
        for name, label, colour in (
            ("pid", "PID", "tab:red"),
            ("afc", "AFC (IN = 0.16)", "tab:green"),
            ("afcail", "AFCAIL", "tab:blue"),
        ):
            r = results[f"{name}_{dist}"]
            axes[0, col].semilogy(r["t"], 1e3 * np.maximum(r["position_error"], 1e-6),
                                  color=colour, lw=0.8, label=label)  # fmt: skip
            axes[1, col].semilogy(r["t"], 1e3 * np.maximum(np.abs(r["orientation_error"]), 1e-6),
                                  color=colour, lw=0.8, label=label)  # fmt: skip
        title = "no disturbance" if dist == "none" else "15 sin t Nm on each joint"
        axes[0, col].set(ylabel="position error [mm]", title=title)
        axes[1, col].set(ylabel="|orientation error| [mrad]", xlabel="t [s]")
        axes[0, col].axhline(1e3 * GOAL, color="k", ls=":", lw=1)
        for a in axes[:, col]:
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=8, loc="lower right")
    save(fig, "extra_error_comparison.png")

    fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex=True)
    for col, (case, title) in enumerate(
        (
            ("afcail_retrigger", "disturbance 15 sin t -> 30 sin t + 5 Nm at 5 s"),
            ("afcail_input_change", "path y amplitude 0.1 -> 0.12 m at 5 s"),
        )
    ):
        r = results[case]
        inertia_panels(axes[:2, col], r, f"AFCAIL, {title}")
        axes[2, col].plot(r["t"], r["disturbance"][:, 0], "k-", lw=1, label="disturbance [Nm]")
        axes[2, col].plot(r["t"], r["pose_d"][:, 1] * 100, "g-", lw=0.6, label="y_d [cm]")
        axes[2, col].set(xlabel="t [s]")
        axes[2, col].legend(fontsize=8, loc="lower left")
        for a in axes[:, col]:
            a.axvline(RETRIGGER_TIME, color="m", ls="--", lw=1)
    save(fig, "extra_retrigger.png")

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    rnd = results["afcail_random"]
    for i in range(rnd["IN"].shape[1]):
        for j in range(3):
            axes[0].plot(rnd["t"], rnd["IN"][:, i, j], color=JOINT_COLOURS[j], lw=0.9,
                         label=f"IN{j + 1}" if i == 0 else None)  # fmt: skip
        axes[1].semilogy(rnd["t"], 1e3 * np.maximum(rnd["position_error"][:, i], 1e-6), lw=0.7,
                         label=f"robot {i}")  # fmt: skip
    axes[0].set(ylabel="IN [kg m^2]", title="AFCAIL from 4 seeded random initial IN (one batch)")
    axes[0].legend(fontsize=8)
    axes[1].axhline(1e3 * GOAL, color="k", ls=":", lw=1)
    axes[1].set(xlabel="t [s]", ylabel="position error [mm]")
    axes[1].legend(fontsize=8, ncol=4)
    for a in axes:
        a.grid(alpha=0.3)
    save(fig, "extra_random_initial.png")

    fig, axes = plt.subplots(1, 2, figsize=(13, 4))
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
    save(fig, "extra_literal_eq13.png")
    return written


# --- report -----------------------------------------------------------------------------------


def _fmt_list(values, digits=1) -> str:
    return "[" + ", ".join(f"{v:.{digits}f}" for v in values) + "]"


def write_report(claims: list[dict], table: list[dict], figures: list[Path], out: Path) -> None:
    """claims.md (tables + figures) and claims.json."""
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


def main(args: Args, results: dict | None = None) -> dict:
    """Simulate every case (unless ``results`` of :func:`simulate` are given), write the
    figures and the claims; returns the claims, the metrics and the figure paths."""
    start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    if results is None:
        print(f"simulating {len(CASES)} cases ...")
        results = simulate(verbose=True)
    claims = evaluate_claims(results)
    table = metrics_table(results)
    figures = write_figures(results, args.out) if args.figures else []
    write_report(claims, table, figures, args.out)
    for c in claims:
        print(f"  {c['id']:5s} {c['verdict']:14s} {c['measured']}")
    print(f"wrote {len(figures)} figures, claims.md, claims.json to {args.out} "
          f"in {time.perf_counter() - start:.1f} s")  # fmt: skip
    return {"claims": claims, "metrics": table, "figures": figures}


def parse_args(argv=None) -> Args:
    """Args from the command line; the field docstrings above are the --help text."""
    return parse_dataclass_args(Args, argv, __doc__.split("\n\n")[0])


if __name__ == "__main__":
    main(parse_args())
