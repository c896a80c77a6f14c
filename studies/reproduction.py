"""The reproduction of the paper's results as a library: the simulated cases (Figs. 10-18),
the measurements on them (learning phases, error and torque tables) and the evaluation of
each of the paper's claims. ``scripts/reproduce.py`` parses its arguments, calls these and
writes the figures and ``claims.md`` / ``claims.json``.

The cases run on the exact closed-chain model (RK4 at 1 ms, Section 4: the pulsating path of
Eqs. 14-15 at phi_d = -pi/2, the disturbance 15 sin t Nm on each joint, start at rest on the
path) with PID, AFC (crude constant IN) and AFCAIL (IN learned by Eq. 13 with the stopping
criterion), through :func:`rrr3_gym.closed_loop.run_closed_loop`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from controllers import AFC, AFCAIL, PID, AFCAILConfig, registry
from rrr3_gym.closed_loop import run_closed_loop, summarize
from rrr3_gym.disturbances import RETRIGGER_TIME
from rrr3_gym.params import RRR3Params
from rrr3_gym.trajectories import PAPER, Pulsating, Trajectory

__all__ = [
    "CASES", "all_cases", "law_cases", "simulate", "learning_phases", "metrics_table", "evaluate_claims",
    "SwitchedTrajectory", "INPUT_CHANGE",
]  # fmt: skip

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


PAPER_LAWS = ("pid", "afc", "afcail")
"""The paper's controllers (their cases are :data:`CASES`)."""


def law_cases() -> dict[str, tuple[str, tuple[str, ...], Callable[[dict], dict]]]:
    """A case per registered law beyond the paper's (:mod:`controllers.registry`, e.g. a
    model-based baseline), with its default configuration, without and with the paper's
    disturbance: ``<name>_none``, ``<name>_paper``."""
    out = {}
    for name in registry.names():
        if name in PAPER_LAWS:
            continue
        spec = registry.get(name)
        config = spec.env_config(**{key: cls() for key, cls in spec.options.items()})
        for dist, label in (("none", "no disturbance"), ("paper", "15 sin t")):
            out[f"{name}_{dist}"] = (
                f"{name.upper()} (default configuration), {label}",
                (),
                lambda r, s=spec, c=config, d=dist: _run(s.make_controller(c), d),
            )
    return out


def all_cases() -> dict:
    """:data:`CASES` and :func:`law_cases`."""
    return {**CASES, **law_cases()}


def simulate(names=None, verbose: bool = False) -> dict[str, dict]:
    """Run the cases ``names`` (default all of :data:`CASES`) and what they need; returns
    name -> :func:`~rrr3_gym.closed_loop.run_closed_loop` result."""
    cases = all_cases()
    names = list(cases) if names is None else list(names)
    unknown = [n for n in names if n not in cases]
    if unknown:
        raise ValueError(f"unknown case(s) {unknown}; expected some of {list(cases)}")
    results: dict[str, dict] = {}

    def run(name: str) -> None:
        if name in results:
            return
        description, needs, fn = cases[name]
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
        *((case, case.rsplit("_", 1)[0].upper()) for case in law_cases()),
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


def _mm(x) -> float:
    """[m] or [rad] -> [mm] or [mrad], the largest over the robots of a batch."""
    return 1e3 * float(np.max(x))


def _pid_claims(results: dict, s: dict) -> list[dict]:
    """C1, C2a, C2b: PID alone without and with the disturbance (Figs. 10-11); ``s``: the
    whole-run summaries per case."""
    pid0, pid = s["pid_none"], s["pid_paper"]
    ratio_pos = float(pid["rms_position_error"] / pid0["rms_position_error"])
    ratio_joint = float(pid["rms_joint_error"] / pid0["rms_joint_error"])
    return [
        _claim(
            "C1",
            "Fig. 10",
            "PID alone gives a basic, stable tracking response without disturbance.",
            "the run completes and the peak position error stays below 50 mm",
            f"stable; position error RMS {_mm(pid0['rms_position_error']):.1f} mm, "
            f"peak {_mm(pid0['peak_position_error']):.1f} mm",
            results["pid_none"]["failure"] is None and pid0["peak_position_error"] < 0.05,
            {
                "rms_position_mm": _mm(pid0["rms_position_error"]),
                "peak_position_mm": _mm(pid0["peak_position_error"]),
            },
        ),
        _claim(
            "C2a",
            "Figs. 10-11",
            "Under the harmonic disturbance the PID's Cartesian trajectory is much distorted "
            "(wavy profile, large fluctuating error).",
            "RMS position error with the disturbance >= 1.5x without",
            f"RMS position error {_mm(pid0['rms_position_error']):.1f} -> "
            f"{_mm(pid['rms_position_error']):.1f} mm (x{ratio_pos:.2f}); peak "
            f"{_mm(pid0['peak_position_error']):.1f} -> {_mm(pid['peak_position_error']):.1f} mm. "
            "The equal torque on the three joints mostly rotates the platform (C2b).",
            ratio_pos >= 1.5,
            {"ratio_rms_position": ratio_pos},
        ),
        _claim(
            "C2b",
            "Figs. 10-11",
            "The disturbance degrades PID tracking (seen in the joint and orientation errors).",
            "RMS joint error with the disturbance >= 2x without",
            f"RMS joint error {_mm(pid0['rms_joint_error']):.1f} -> "
            f"{_mm(pid['rms_joint_error']):.1f} mrad (x{ratio_joint:.1f}); orientation error RMS "
            f"{_mm(pid0['rms_orientation_error']):.1f} -> {_mm(pid['rms_orientation_error']):.1f} "
            f"mrad, peak {_mm(pid['peak_orientation_error']):.0f} mrad",
            ratio_joint >= 2.0,
            {"ratio_rms_joint": ratio_joint},
        ),
    ]


def _afc_claims(s: dict) -> list[dict]:
    """C3, C4: AFC with the crude constant IN under the disturbance (Fig. 12)."""
    pid, afc = s["pid_paper"], s["afc_paper"]
    ratio_afc = float(afc["rms_joint_error"] / pid["rms_joint_error"])
    return [
        _claim(
            "C3",
            "Fig. 12",
            "AFC in series with the PID rejects the disturbance, compared with PID alone.",
            "AFC's RMS joint error < 0.5x PID's under the disturbance",
            f"RMS joint error {_mm(afc['rms_joint_error']):.2f} vs PID "
            f"{_mm(pid['rms_joint_error']):.1f} mrad (x{ratio_afc:.3f}); position RMS "
            f"{_mm(afc['rms_position_error']):.2f} vs {_mm(pid['rms_position_error']):.1f} mm",
            ratio_afc < 0.5,
            {"ratio_rms_joint": ratio_afc},
        ),
        _claim(
            "C4",
            "Fig. 12",
            "With a constant (crude) IN the AFC's tracking error remains relatively large.",
            "AFC's RMS position error (crude IN = 0.16) above the 1 mm goal",
            f"RMS position error {_mm(afc['rms_position_error']):.2f} mm (IN = 0.16); "
            f"{_mm(s['afc_initial_paper']['rms_position_error']):.2f} mm with IN = [1, 0.2, 0.3]",
            afc["rms_position_error"] > GOAL,
            {"rms_position_mm": _mm(afc["rms_position_error"])},
        ),
    ]


def _learning_claims(results: dict, last: dict) -> list[dict]:
    """C5, C6: AFCAIL learns IN, stops, and its error converges (Figs. 13-16); ``last``: the
    last-second summaries per case."""
    il = results["afcail_paper"]
    phases = learning_phases(il)
    in0, in_end = il["IN"][0], il["IN"][-1]
    at_bound = in_end <= 0.05 + 1e-12
    il_last = last["afcail_paper"]
    return [
        _claim(
            "C5",
            "Fig. 13",
            "The IL algorithm changes IN over time and stops once the error goal is met.",
            "IN moves by > 0.1 kg m^2 on some joint and learning stops before 5 s",
            f"IN {np.round(in0, 3).tolist()} -> {np.round(in_end, 3).tolist()} kg m^2; learning "
            f"stops at t = {phases['first_stop']} s"
            + (
                f" (IN on joint(s) {np.flatnonzero(at_bound) + 1} ends at the "
                "0.05 kg m^2 projection bound)"
                if np.any(at_bound)
                else ""
            ),
            float(np.max(np.abs(in_end - in0))) > 0.1 and phases["first_stop"] is not None,
            {"IN_initial": in0.tolist(), "IN_final": in_end.tolist(), **phases},
        ),
        _claim(
            "C6",
            "Figs. 14-16",
            "Under AFCAIL the tracking error converges to the goal as time increases.",
            "last-second (4-5 s) RMS position error <= 1 mm",
            f"last second: RMS position {_mm(il_last['rms_position_error']):.2f} mm, peak "
            f"{_mm(il_last['peak_position_error']):.2f} mm, RMS joint "
            f"{_mm(il_last['rms_joint_error']):.2f} mrad (first second: RMS position "
            f"{_mm(summarize(il, 0.0, 1.0)['rms_position_error']):.2f} mm)",
            il_last["rms_position_error"] <= GOAL,
            {
                "last_second_rms_position_mm": _mm(il_last["rms_position_error"]),
                "last_second_peak_position_mm": _mm(il_last["peak_position_error"]),
            },
        ),
    ]


def _ordering_claims(s: dict, last: dict) -> list[dict]:
    """C7a, C7b, C8: the ordering of the errors under the disturbance, converged and over
    the whole run, and AFC with the learned IN (Figs. 11, 12, 16, 17)."""
    paper = ("pid_paper", "afc_paper", "afcail_paper")
    lp, la, li = (_mm(last[n]["rms_position_error"]) for n in paper)
    lj = [_mm(last[n]["rms_joint_error"]) for n in paper]
    wp, wa, wi = (_mm(s[n]["rms_position_error"]) for n in paper)
    wa0 = _mm(s["afc_initial_paper"]["rms_position_error"])
    fl = s["afc_learned_paper"]
    return [
        _claim(
            "C7a",
            "Figs. 11, 12, 16",
            "AFCAIL < AFC < PID in tracking error under the disturbance (converged).",
            "last-second RMS position and joint errors ordered AFCAIL < AFC < PID",
            f"last second RMS position: AFCAIL {li:.2f} < AFC {la:.2f} < PID {lp:.1f} mm; "
            f"joint: {lj[2]:.2f} < {lj[1]:.2f} < {lj[0]:.1f} mrad",
            li < la < lp and lj[2] < lj[1] < lj[0],
            {"last_second_rms_position_mm": [li, la, lp], "last_second_rms_joint_mrad": lj},
        ),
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
        ),
        _claim(
            "C8",
            "Fig. 17",
            "AFC with the learned ('optimised') IN from the start tracks better than AFCAIL, "
            "whose start is distorted by the initial IN.",
            "whole-run RMS position error of AFC(learned IN) < AFCAIL's",
            f"whole run RMS position {_mm(fl['rms_position_error']):.2f} vs AFCAIL {wi:.2f} mm; "
            f"peak torque {np.max(fl['peak_torque_per_joint']):.0f} Nm (start-up)",
            fl["rms_position_error"] < s["afcail_paper"]["rms_position_error"],
            {
                "rms_position_mm": _mm(fl["rms_position_error"]),
                "peak_torque_nm": fl["peak_torque_per_joint"].tolist(),
            },
        ),
    ]


def _torque_claims(s: dict, after: dict) -> list[dict]:
    """C9a, C9b: peak joint torques, AFCAIL vs PID, over the whole run and after the
    start-up (Fig. 18); ``after``: the summaries from :data:`START_UP` on, per case."""
    tp, ti = s["pid_paper"]["peak_torque_per_joint"], s["afcail_paper"]["peak_torque_per_joint"]
    tp2 = after["pid_paper"]["peak_torque_per_joint"]
    ti2 = after["afcail_paper"]["peak_torque_per_joint"]
    return [
        _claim(
            "C9a",
            "Fig. 18",
            "AFCAIL needs lower peak joint torques than PID (whole run).",
            "AFCAIL's peak |torque| below PID's on every joint, 0-5 s",
            f"peak |torque| PID {np.round(tp, 1).tolist()} Nm, AFCAIL {np.round(ti, 1).tolist()} "
            "Nm: AFCAIL's peaks come from the AFC start-up transient (start at rest)",
            bool(np.all(ti < tp)),
            {"pid_peak_nm": tp.tolist(), "afcail_peak_nm": ti.tolist()},
        ),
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
        ),
    ]


def _relearning(phases: dict) -> tuple[list[float], list[float]]:
    """[s] the restarts of the learning from :data:`RETRIGGER_TIME` on, and the stops after
    the first of them, from :func:`learning_phases`."""
    restarts = [t for t in phases["restarts"] if t >= RETRIGGER_TIME]
    stops = [t for t in phases["stops"] if restarts and t > restarts[0]]
    return restarts, stops


def _retrigger_claims(results: dict) -> list[dict]:
    """C10a, C10b: a new disturbance, and a new input, at 5 s retrigger the learning, which
    then stops again (Sec. 3.2)."""
    rt, ic = results["afcail_retrigger"], results["afcail_input_change"]
    rp, ip = learning_phases(rt), learning_phases(ic)
    after_change = summarize(rt, RETRIGGER_TIME)
    restarted, stopped_again = _relearning(rp)
    i_restart, i_stop = _relearning(ip)
    ic_last = summarize(ic, LONG_DURATION - 1.0)
    return [
        _claim(
            "C10a",
            "Sec. 3.2, 4, Conclusion",
            "A new disturbance retriggers the learning, which then stops again.",
            "with 15 sin t -> 30 sin t + 5 Nm at 5 s: learning restarts after 5 s and stops again",
            f"learning stopped at {rp['first_stop']} s and never restarted: after the change the "
            f"peak position error is {_mm(after_change['peak_position_error']):.2f} mm (< 1 mm "
            "goal). AFC cancels any joint torque disturbance at its fixed point (the PID then "
            "sees a plant of inertia IN), so the error does not depend on the disturbance.",
            bool(restarted and stopped_again),
            {
                "restarts_after_change": restarted,
                "stops": rp["stops"],
                "peak_position_after_change_mm": _mm(after_change["peak_position_error"]),
            },
        ),  # fmt: skip
        _claim(
            "C10b",
            "Sec. 3.2 (supplementary)",
            "A new input retriggers the learning, which then stops again.",
            "path y amplitude 0.1 -> 0.12 m at 5 s: learning restarts after 5 s, stops again, "
            "and the last-second RMS error is <= 1 mm",
            f"restarts at {i_restart[:3]} s ..., last stop at "
            f"{i_stop[-1] if i_stop else None} s, learning at the end: {ip['learning_at_end']}; "
            f"IN {np.round(ic['IN'][-1], 3).tolist()}; last-second RMS position "
            f"{_mm(ic_last['rms_position_error']):.2f} mm",
            bool(i_restart and i_stop and not ip["learning_at_end"])
            and ic_last["rms_position_error"] <= GOAL,
            {
                "restarts": ip["restarts"],
                "stops": ip["stops"],
                "last_second_rms_position_mm": _mm(ic_last["rms_position_error"]),
            },
        ),  # fmt: skip
    ]


def _random_initial_claim(results: dict) -> dict:
    """C11: AFCAIL converges from seeded random initial IN (Sec. 4)."""
    rnd = results["afcail_random"]
    rnd_last = summarize(rnd, *LAST_SECOND)
    return _claim(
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


def _literal_eq13_claim(results: dict) -> dict:
    """C12: Eq. 13 read literally, beside it as a continuous-time law."""
    lit, cont = results["afcail_literal"], results["afcail_continuous"]
    fail = lit["failure"]
    continuous_change = float(np.max(np.abs(cont["IN"] - cont["IN"][0])))
    return _claim(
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
        f"{continuous_change:.4f} kg m^2 in 5 s.",
        fail is None,
        {"failure": fail, "continuous_max_IN_change": continuous_change},
    )


def evaluate_claims(results: dict) -> list[dict]:
    """The paper's claims (Section 4, Figs. 10-18, Conclusion), each with the measured
    numbers and a verdict. Needs every case of :data:`CASES`."""
    completed = {name: r for name, r in results.items() if r["failure"] is None}
    s = {name: summarize(r) for name, r in completed.items()}
    last = {name: summarize(r, *LAST_SECOND) for name, r in completed.items()}
    after = {name: summarize(r, START_UP) for name, r in completed.items()}
    return [
        *_pid_claims(results, s),
        *_afc_claims(s),
        *_learning_claims(results, last),
        *_ordering_claims(s, last),
        *_torque_claims(s, after),
        *_retrigger_claims(results),
        _random_initial_claim(results),
        _literal_eq13_claim(results),
    ]
