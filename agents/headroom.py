"""How much room each task's reward leaves above today's controllers.

Per registered task id, three returns (episode reward, the env's :class:`TrackingReward`,
the same function in every mode) and RMS Cartesian position errors:

- **perfect tracker**: zero tracking error at every step, so both tracking terms at their
  maximum, ``w_p + w_o`` per agent step, minus the effort of the torque that tracks
  exactly. Along the reference (:func:`rrr3_gym.closed_loop.joint_reference`) the NOC
  dynamics (Eq. 5, :func:`rrr3_gym.dynamics.joint_space_dynamics`) give the joint torque
  ``tau_ID = M(th_d) th_d'' + C(th_d, th_d') th_d' + G(th_d)``; the robot receives the
  control torque plus the disturbance, so the control torque is ``tau_ID - d``. The env
  holds both over each physics step ``[t_k, t_k + dt]`` (zero-order hold, ``d`` sampled at
  ``t_k``), so the perfect tracker's held torque is ``tau_ID(t_k + dt/2) - d(t_k)``: the
  mean of ``tau_ID`` over the step to second order in ``dt`` (sampling ``tau_ID`` at ``t_k``
  instead is first order: driven open loop it drifts to 0.67 mm by 5 s, the midpoint to
  2.3 um; the two returns differ by 2e-6). The return is computed from these torques
  alone (:func:`perfect_tracker`), without the env loop, and checked against the env
  (:func:`feed_forward_run`): the torque-action form of the task, started on the
  reference (``start="reference"``), driven by that torque sequence as a pure
  feed-forward at ``frame_skip=1`` (one action per physics step), its frame rewards
  rebuilt from the reward terms in ``info``. Its errors stay at a few micrometres.
- **best classical controller**: every scripted baseline (the names of
  :data:`agents.evaluation.BASELINES` and :func:`agents.scripted.controllers`), each the
  env's built-in base controller with a zero residual in the task's options (how the
  comparison scores them), evaluated by :func:`agents.evaluation.evaluate`.
- **best learned policy**: of the run folders given, those acting in this task (their
  base controller is the task's), evaluated the same way in the task's options.

- **achievable reference** (:func:`achievable_run`): what a controller that *knows the
  drawn robot* reaches while seeing what a policy sees (the same measured, delayed,
  noisy signals, the same actuators): :mod:`controllers.ctc_afc`, computed torque on the
  episode's true masses, inertias and payload plus AFC's estimate of the rest (the
  disturbance, friction), with the best gains of :data:`ACHIEVABLE_GAINS` chosen on
  selection episodes (:func:`select_achievable`: seeds 500-504 of the task's paper
  scenario, disjoint from the evaluation's). The geometry stays nominal: the env's
  measured pose is the forward kinematics of the measured joints on the nominal links, so
  a model on the drawn links would disagree with it. It is a reference, not a bound: a
  policy may find a better law; the perfect tracker is the bound no measured loop reaches.

The perfect tracker is the reference for "how much is left", not a strict bound: every
return is at most ``(w_p + w_o) * steps`` (500 by default), and the perfect tracker's sits
below that by its effort term alone (0.80 on the paper's task), so a policy trading a
little error for less torque could pass it by at most that much. No policy reaches it
exactly either: the env starts at rest on a moving reference. A random disturbance is
drawn per episode (seed ``seed + i``, as the evaluation's episodes): the perfect tracker's
return is then the mean over the same draws.

**Realistic ids** (:data:`rrr3_gym.REALISTIC_TASKS`: ``realism="realistic"``,
``randomize=True``): "perfect" means that the *true* state tracks the reference exactly
(the reward, the errors and the termination use the true state; what the sensors report
does not matter to a tracker that is perfect). Each episode draws its robot from the seed
(masses, inertias, link lengths, payload, friction: ``core.episode_params`` and
``core.episode_realism``), so the torque is that plant's, the same way as above:
:func:`plant_tracker_torque` solves the forward dynamics with that robot's friction and
payload for the torque that gives the reference's acceleration at the mid-step, along the
drawn robot's own joint reference (its inverse kinematics), less the disturbance. The
effort term is then the reward's effort of the robot's applied torques, which is this
torque: the command latency and the motor lag are known and invertible, so a tracker that
knows the reference ahead issues the command that makes the applied torque this one. What
it cannot undo is the torque limit: ``within_torque_limit`` says whether every episode's
torque stays inside its drawn limit (it does on the paper's path: 28 Nm against 80-120 Nm);
were it not, exact tracking would be out of reach. The feed-forward check drives the
episode's plant (masses, inertias, payload, friction) with that torque through ideal
actuators and nominal link lengths (:func:`feed_forward_run`): micrometres again.

**Parts.** This module builds the table and its Markdown; the perfect tracker
(``agents._perfect_tracker``) and the achievable reference (``agents._achievable``) live
beside it, every public name imported here.
"""

from __future__ import annotations

import json
import math

from agents._achievable import (
    ACHIEVABLE_GAINS,
    _score,
    achievable_run,
    select_achievable,
    true_model,
)

# public names of this module too (the "as" marks them re-exported)
from agents._achievable import SELECTION_EPISODES as SELECTION_EPISODES
from agents._achievable import SELECTION_SEED as SELECTION_SEED
from agents._perfect_tracker import (
    feed_forward_run,
    perfect_tracker,
    perfect_tracker_torque,
    plant_tracker_torque,
)
from agents.evaluation import BASELINES, ZeroResidualPolicy, config_key, evaluate, task_config
from agents.scripted import controllers as scripted_controllers
from rrr3_gym.envs.configs import ActionConfig, EnvConfig
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "TASK_IDS",
    "task_ids",
    "plant_tracker_torque",
    "baseline_names",
    "task_kwargs",
    "perfect_tracker_torque",
    "perfect_tracker",
    "feed_forward_run",
    "headroom",
    "headroom_markdown",
    "ACHIEVABLE_GAINS",
    "true_model",
    "achievable_run",
    "select_achievable",
]


def task_ids() -> tuple[str, ...]:
    """The ids of every registered task with a base controller, each ideal then realistic
    (:data:`rrr3_gym.TASKS`, :data:`rrr3_gym.REALISTIC_TASKS`, registration order); the
    torque-action ids (no base) are left out: no classical controller acts in them."""
    import rrr3_gym

    return tuple(
        env_id
        for base in rrr3_gym.TASKS
        if base is not None
        for env_id in (rrr3_gym.TASKS[base], rrr3_gym.REALISTIC_TASKS[base])
    )


TASK_IDS = task_ids()
"""The default task ids of :func:`headroom` (:func:`task_ids` at import; a law registered
later joins :func:`task_ids`)."""

PERFECT = "perfect tracker"
"""The perfect tracker's row name."""


def baseline_names() -> tuple[str, ...]:
    """Every scripted baseline: :data:`agents.evaluation.BASELINES` then the other names of
    :func:`agents.scripted.controllers` (registration order, no repeats)."""
    return tuple(dict.fromkeys((*BASELINES, *scripted_controllers())))


def task_kwargs(env_id: str) -> tuple[str | None, dict]:
    """``(base, options)`` of a registered task id (:func:`rrr3_gym.task_of`)."""
    from rrr3_gym import task_of

    return task_of(env_id)


_DEFINITIONS = {
    "return": "episode reward (sum over the agent steps), mean over the episodes",
    "rms_position_error_mm": "RMS ||(x, y) - (x_d, y_d)|| over the 1 ms samples [mm]",
    "perfect_tracker": "zero error of the true state; effort of tau_ID(t_k + dt/2) "
    "- d(t_k) along the reference, tau_ID the inverse dynamics of each episode's "
    "robot (on a realistic id its drawn plant, friction and payload; "
    "agents.headroom)",
    "gap_closed": "(best learned - best classical) / (perfect - best classical)",
    "achievable": "CTC + AFC on each episode's true masses, inertias and payload, "
    "on the measured signals (controllers.ctc_afc), gains selected on seeds "
    "500-504 (agents.headroom.select_achievable)",
    "gap_closed_achievable": "(best learned - best classical) / (achievable - best classical)",
}
"""headroom.json's ``meta["definitions"]``: what each number is."""


class _Evaluations:
    """The headroom's evaluations, ``n_episodes`` seeded from ``seed``, each setting once
    (the ideal ids share their options)."""

    def __init__(self, n_episodes: int, seed: int):
        self.n_episodes, self.seed = n_episodes, seed
        self.cache: dict = {}

    def score(self, policy, owner: str, config: EnvConfig) -> dict:
        """``policy`` (``owner`` names it) acting in ``config``, as a row (:func:`_score`)."""
        key = json.dumps([owner, config_key(config)])
        if key not in self.cache:
            self.cache[key] = _score(evaluate(policy, config, n_episodes=self.n_episodes,
                                              seed=self.seed))  # fmt: skip
        return self.cache[key]

    def achievable(self, options: dict, task: EnvConfig) -> dict:
        """The achievable reference in ``task`` (a task of ``options``) with the gains
        :func:`select_achievable` picks there, and that selection."""
        key = json.dumps(["achievable", options], sort_keys=True, default=str)
        if key not in self.cache:
            selection = select_achievable(task)
            self.cache[key] = {**achievable_run(task, selection["gains"], n_episodes=self.n_episodes,
                                                seed=self.seed), "selection": selection}  # fmt: skip
        return self.cache[key]


def headroom(env_ids=TASK_IDS, runs=(), *, n_episodes: int = 10, seed: int = 1000,
             check: bool = True) -> dict:  # fmt: skip
    """headroom.json's content: per task id (``tasks``), the perfect tracker (and, with
    ``check``, its feed-forward run in the env), every baseline of :func:`baseline_names`,
    the learned policies of ``runs`` (run folders) acting in that task, the best of each
    kind and the gaps; ``meta`` the settings. ``n_episodes`` seeded episodes from ``seed``
    per policy (:func:`agents.evaluation.evaluate`)."""
    from agents.policy import load_policy

    if isinstance(env_ids, str):
        env_ids = (env_ids,)
    if not env_ids:
        raise InvalidInputError("env_ids must name at least one registered task id")
    tasks = {env_id: (*task_kwargs(env_id), task_config(env_id)) for env_id in env_ids}
    policies = [(run, load_policy(run)) for run in runs]
    used = set()
    evaluations = _Evaluations(n_episodes, seed)
    out: dict = {}
    for env_id, (base, options, task) in tasks.items():
        entry: dict = {"base": base, "options": options,
                       "perfect_tracker": _perfect_entry(env_id, n_episodes, seed)}  # fmt: skip
        entry["achievable"] = evaluations.achievable(options, task)
        if check:
            # its own episode's torque (a realistic check env keeps nominal link lengths)
            entry["perfect_tracker"]["feed_forward_check"] = feed_forward_run(env_id, seed=seed)
        entry["baselines"] = {
            name: evaluations.score(
                ZeroResidualPolicy(), "baseline", task.replace(action=ActionConfig(controller=name))
            )
            for name in baseline_names()
        }
        learned = {}
        for run, policy in policies:
            if not _trained_in(policy.config, task):
                continue  # each policy joins the task it was trained in, acting in its own config
            used.add(run)
            learned[_learned_label(run, policy)] = evaluations.score(
                policy, str(run), policy.config
            )
        entry["learned"] = learned
        entry.update(_gaps(entry))
        out[env_id] = entry
    meta = {
        "n_episodes": n_episodes,
        "seed": seed,
        "baselines": list(baseline_names()),
        "runs": [str(r) for r in runs],
        "runs_in_no_task": [str(r) for r, _ in policies if r not in used],
        "definitions": dict(_DEFINITIONS),
    }
    return {"meta": meta, "tasks": out}


def _perfect_entry(env_id: str, n_episodes: int, seed: int) -> dict:
    """The perfect tracker's record in headroom.json (:func:`perfect_tracker` of ``env_id``,
    ``n_episodes`` from ``seed``): its return, RMS error, peak torque [Nm], the lowest motor
    limit [Nm] (None: no limit) and whether the torque stays within it."""
    perfect = perfect_tracker(env_id, n_episodes=n_episodes, seed=seed)
    keys = ("return", "rms_position_error_mm", "peak_torque_nm", "torque_limit_nm",
            "within_torque_limit")  # fmt: skip
    entry = {k: perfect[k] for k in keys}
    if not math.isfinite(perfect["torque_limit_nm"]):  # JSON: null, no motor limit
        entry["torque_limit_nm"] = None
    return entry


def _learned_label(run, policy) -> str:
    """``<algo> (<run folder>)``, the folder relative to the working directory if inside it."""
    from pathlib import Path

    path = Path(run).resolve()
    try:
        path = path.relative_to(Path.cwd())
    except ValueError:
        pass
    return f"{policy.args.get('algo', 'ppo')} ({path.as_posix()})"


def _trained_in(trained: EnvConfig, task: EnvConfig) -> bool:
    """Whether a run of configuration ``trained`` was trained in ``task``: the same
    configuration but for its action units (``residual_scale``, ``action_scale``: the
    policy's, none of the task's)."""
    units = trained.action.replace(residual_scale=None, action_scale=None)
    return trained.replace(action=units) == task


def _best(table: dict) -> str | None:
    """The entry with the highest mean return among those without failures (else any)."""
    if not table:
        return None
    clean = [n for n, s in table.items() if s["failures"] == 0] or list(table)
    return max(clean, key=lambda n: table[n]["return"])


def _gaps(entry: dict) -> dict:
    perfect = entry["perfect_tracker"]["return"]
    classical, learned = _best(entry["baselines"]), _best(entry["learned"])
    out: dict = {"best_classical": classical, "best_learned": learned}
    c_return = entry["baselines"][classical]["return"]
    out["headroom_over_classical"] = perfect - c_return
    if learned is not None:
        l_return = entry["learned"][learned]["return"]
        out["headroom_over_learned"] = perfect - l_return
        gap = perfect - c_return
        out["gap_closed"] = (l_return - c_return) / gap if gap > 0 else math.nan
        if "achievable" in entry:
            gap = entry["achievable"]["return"] - c_return
            out["gap_closed_achievable"] = (l_return - c_return) / gap if gap > 0 else math.nan
    return out


def _cell(s: dict | None) -> str:
    if s is None:
        return "— | —"
    fail = f" ({s['failures']}/{s['n_episodes']} failed)" if s.get("failures") else ""
    return f"{s['return']:.2f}{fail} | {s['rms_position_error_mm']:.3f}"


def headroom_markdown(data: dict) -> str:
    """headroom.json as Markdown: the summary per task, then every policy per task."""
    meta = data["meta"]
    lines = [
        "## Headroom of the reward",
        "",
        f"Return (episode reward, mean over {meta['n_episodes']} seeded episodes from seed "
        f"{meta['seed']}) and RMS position error [mm] at the 1 ms physics rate. Perfect "
        "tracker: zero error of the true state, the effort of the inverse-dynamics torque of "
        "each episode's robot (a realistic id: its drawn plant, friction and payload) along "
        "the reference minus the disturbance (agents/headroom.py). Achievable: CTC + AFC on "
        "each episode's true masses, inertias and payload, on the same measured signals as a "
        "policy (controllers/ctc_afc.py). Gap closed: (best learned - best classical) / "
        "(ceiling - best classical), against the perfect tracker and the achievable reference.",
        "",
        "| task | perfect tracker return | achievable return (RMS pos [mm]) | best classical "
        "| return | RMS pos [mm] | best learned | return | RMS pos [mm] | gap closed (perfect) "
        "| gap closed (achievable) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env_id, e in data["tasks"].items():
        c, lr = e["best_classical"], e["best_learned"]
        learned = e["learned"].get(lr) if lr else None
        gaps = [e.get("gap_closed"), e.get("gap_closed_achievable")]
        a = e.get("achievable")
        ach = "—" if a is None else f"{a['return']:.2f} ({a['rms_position_error_mm']:.3f})"
        lines.append(
            f"| {env_id} | {e['perfect_tracker']['return']:.2f} | {ach} | {c} "
            f"| {_cell(e['baselines'][c])} | {lr or '—'} | {_cell(learned)} | "
            + " | ".join("—" if g is None else f"{g:.1%}" for g in gaps)
            + " |"
        )
    for env_id, e in data["tasks"].items():
        p = e["perfect_tracker"]
        lines += ["", f"### {env_id}", "", "| policy | return | RMS pos [mm] |", "|---|---|---|"]
        lines.append(f"| {PERFECT} | {p['return']:.2f} | 0 |")
        a = e.get("achievable")
        if a is not None:
            lines.append(f"| achievable: CTC + AFC on the true model, omega_n, omega_f = "
                         f"{a['gains']} rad/s | {_cell(a)} |")  # fmt: skip
        for name, s in e["baselines"].items():
            lines.append(f"| {name} (zero residual on the built-in base) | {_cell(s)} |")
        for name, s in e["learned"].items():
            lines.append(f"| {name} | {_cell(s)} |")
        limit = p.get("torque_limit_nm") or math.inf
        lines += ["", f"Perfect tracker's peak torque {p['peak_torque_nm']:.1f} Nm"
                  + ("" if not math.isfinite(limit) else
                     f" (lowest motor limit of the episodes {limit:.1f} Nm: "
                     + ("within it" if p.get("within_torque_limit", True)
                        else "exceeds it, exact tracking is out of reach") + ")") + "."]  # fmt: skip
        ff = p.get("feed_forward_check")
        if ff is not None:
            lines += [
                "",
                f"Feed-forward check: the perfect tracker's torque driving the env from the "
                f"reference gives return {ff['return']:.2f} (computed "
                f"{ff['computed_return']:.2f}), "
                f"errors up to {1e6 * ff['max_position_error_m']:.2f} um and "
                f"{1e6 * ff['max_orientation_error_rad']:.2f} urad"
                + (f", ended early: {ff['termination_reason']}" if ff["termination_reason"]
                   else "") + ".",
            ]  # fmt: skip
    if meta["runs_in_no_task"]:
        lines += ["", f"Run folders acting in none of these tasks: {meta['runs_in_no_task']}"]
    return "\n".join(lines) + "\n"
