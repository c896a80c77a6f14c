"""One trial of a sweep: the Tune trainable :func:`run_trial` (one ``train.main`` run in the
trial's run folder, started afresh, restored from its checkpoint or found finished), the
reporter :class:`TuneReportCallback`, and the run folder's :data:`SWEEP_LOG`
(:mod:`agents.sweep` describes the sweep). Importable from :mod:`agents.sweep` as well.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import resource
import shutil
import tempfile
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from agents.sweep_config import _is_uri, import_train, trial_args

__all__ = ["TuneReportCallback", "run_trial", "read_log", "SWEEP_LOG", "SWEEP_STATE"]

SWEEP_LOG = "sweep_log.jsonl"
"""File of a trial's run folder: one JSON line per event (start / restore / finish)."""
SWEEP_STATE = "sweep_result.json"
"""File of a trial checkpoint: the metrics reported with it; in the run folder once the
trial finished (its final metrics, ``finished: true``)."""


def _callbacks_in(callback):
    """``callback`` and, for a ``CallbackList``, every callback inside it."""
    yield callback
    for child in getattr(callback, "callbacks", ()):
        yield from _callbacks_in(child)


class TuneReportCallback(BaseCallback):
    """Reports each evaluation of the run's ``EvalCallback`` to Ray Tune (``timesteps``,
    ``eval_reward_mean``, ``eval_reward_std``, ``context``, the torch and numba threads in
    use), but the one at the ``budget`` (it goes with the final report), each with a
    checkpoint once the model has trained past its start: the model, VecNormalize and (SAC,
    TD3) replay buffer as SB3's ``CheckpointCallback`` names them
    (``<prefix>_<steps>_steps.zip``, what ``agents.training.find_checkpoint`` and
    ``train.main``'s resume read) and the run folder's ``eval/``, ``best/``
    and :data:`SWEEP_LOG`, so a retried trial continues its learning curve and best model.

    The EvalCallback is found in the callback list SB3 hands to its callbacks (whatever the
    algorithm), so this works with any ``train.main`` that evaluates with one."""

    def __init__(self, run_dir, *, context: dict, budget: int, prefix: str,
                 resumed: bool = False):  # fmt: skip
        super().__init__()
        self.run_dir = Path(run_dir)
        self.budget = budget
        self.context = dict(context)
        self.prefix = prefix
        self.resumed = resumed
        self.reports = 0
        self._eval: EvalCallback | None = None
        self._seen = 0

    def _on_training_start(self) -> None:
        if not self.resumed:  # train.main has made the new run folder
            _log_event(self.run_dir, "start", timesteps=0, **self.context)
        found = [c for c in _callbacks_in(self.locals.get("callback")) if isinstance(c, EvalCallback)]  # fmt: skip
        if not found:
            raise RuntimeError("TuneReportCallback: train.main passed no EvalCallback to learn()")
        self._eval = found[0]
        # a resumed EvalCallback holds the evaluations restored from the checkpoint; a fresh
        # one has evaluated the initial policy already (EvalCallbackFromStart): report that
        self._seen = len(self._eval.evaluations_timesteps) if self.resumed else 0
        self._report_new()

    def _on_step(self) -> bool:
        self._report_new()
        return True

    def _report_new(self) -> None:
        import numba
        import torch
        from ray import tune

        evaluations = self._eval.evaluations_timesteps
        if len(evaluations) <= self._seen:
            return
        self._seen = len(evaluations)
        if evaluations[-1] >= self.budget:
            # the last evaluation goes with the final report: reported now, ASHA would stop
            # the trial at its budget (max_t) before its comparison is evaluated
            return
        rewards = np.asarray(self._eval.evaluations_results[-1], dtype=float)
        rms = getattr(self._eval, "evaluations_rms", None)
        metrics = {"timesteps": int(evaluations[-1]), "eval_reward_mean": float(rewards.mean()),
                   "eval_reward_std": float(rewards.std()),
                   "eval_rms_position_error_mm_mean": float(np.mean(rms[-1])) if rms else math.nan,
                   **self.context,
                   # the threads training really uses (numba's are per thread: this one's)
                   "torch_threads": torch.get_num_threads(),
                   "numba_threads": numba.get_num_threads()}  # fmt: skip
        self.reports += 1
        if self.model.num_timesteps <= self.context["restored_from"]:
            tune.report(metrics)  # nothing trained since the start: no checkpoint to keep
            return
        with tempfile.TemporaryDirectory(prefix="checkpoint-") as tmp:
            self._write_checkpoint(Path(tmp), metrics)
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))

    def _write_checkpoint(self, folder: Path, metrics: dict) -> None:
        steps = self.model.num_timesteps
        (folder / "checkpoints").mkdir()
        self.model.save(folder / "checkpoints" / f"{self.prefix}_{steps}_steps.zip")
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(str(folder / "checkpoints" / f"{self.prefix}_vecnormalize_{steps}_steps.pkl"))  # fmt: skip
        if hasattr(self.model, "replay_buffer"):  # SAC, TD3: resumed with their experience
            self.model.save_replay_buffer(folder / "checkpoints" / f"{self.prefix}_replay_buffer_{steps}_steps.pkl")  # fmt: skip
        for sub in ("eval", "best"):
            if (self.run_dir / sub).is_dir():
                shutil.copytree(self.run_dir / sub, folder / sub)
        shutil.copyfile(self.run_dir / SWEEP_LOG, folder / SWEEP_LOG)
        (folder / SWEEP_STATE).write_text(json.dumps(metrics))


def _log_event(run_dir: Path, event: str, **fields) -> list[dict]:
    """Append one event to the run folder's :data:`SWEEP_LOG`; returns all its events."""
    entry = {"event": event, "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
             "pid": os.getpid(), **fields}  # fmt: skip
    with open(run_dir / SWEEP_LOG, "a") as f:
        f.write(json.dumps(entry) + "\n")
    return read_log(run_dir)


def read_log(run_dir) -> list[dict]:
    """The events of a trial's :data:`SWEEP_LOG` (start / restore / finish / already_finished)."""
    path = Path(run_dir) / SWEEP_LOG
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []


def _last_evaluation(run_dir: Path) -> dict:
    """``timesteps`` and the :data:`EVAL_METRICS` of the run's last evaluation."""
    path = run_dir / "eval" / "evaluations.npz"
    if not path.is_file():
        return {}
    with np.load(path) as saved:
        if not len(saved["timesteps"]):
            return {}
        rewards = np.asarray(saved["results"][-1], dtype=float)
        rms = (float(np.mean(saved["rms_position_error_mm"][-1]))
               if "rms_position_error_mm" in saved else math.nan)  # fmt: skip
        return {"timesteps": int(saved["timesteps"][-1]), "eval_reward_mean": float(rewards.mean()),
                "eval_reward_std": float(rewards.std()), "eval_rms_position_error_mm_mean": rms}  # fmt: skip


def _final_metrics(comparison: dict, run_dir: Path) -> dict:
    """:data:`FINAL_METRICS` of the trained policy in ``comparison`` (train.main's)."""
    meta = comparison["meta"]
    entry = comparison[meta["trained"]]  # <algo>_residual or <algo>_scratch
    return {
        **_last_evaluation(run_dir),
        "timesteps": int(meta["total_timesteps"]),
        "reward": float(entry["reward_mean"]),
        "rms_position_error_mm": float(entry["rms_position_error_mm_mean"]),
        "ratio_rms_position_error_vs_afcail": float(meta["ratio_rms_position_error_vs_afcail"]),
        "finished": True,
        # the cost of the trial's last attempt: train.main's wall-clock, and the CPU time
        # of its worker process (start-up and imports included) [s]
        "wall_s": float(meta["total_seconds"]),
        "cpu_s": round(sum(resource.getrusage(resource.RUSAGE_SELF)[:2]), 1),
    }


def _upload(local: Path, uri: str) -> None:
    """Copy the folder ``local`` to ``uri`` (a bucket or any pyarrow filesystem URI)."""
    import pyarrow.fs as pafs

    fs, path = pafs.FileSystem.from_uri(uri)
    fs.create_dir(path, recursive=True)
    pafs.copy_files(str(local), path, destination_filesystem=fs)


def run_trial(config: dict, *, repo_root: str, experiment_path: str, cpus: int) -> None:
    """The Tune trainable of a sweep: one ``train.main`` run with ``config["args"]`` in the
    trial's run folder ``<experiment_path>/runs/<trial name>`` (:mod:`agents.sweep`'s
    docstring), starting afresh or from ``ray.tune.get_checkpoint()``."""
    import numba
    import ray
    import torch
    from ray import tune

    from agents.training import resolve_hyperparams

    train = import_train(repo_root)
    # numba's thread count is per thread: set in the trial's own thread, which runs train.main
    numba.set_num_threads(min(cpus, numba.config.NUMBA_NUM_THREADS))
    torch.set_num_threads(cpus)
    name = tune.get_context().get_trial_name()
    final_dir = f"{experiment_path}/runs/{name}"
    remote = _is_uri(experiment_path)
    run_dir = Path.cwd() / "run" if remote else Path(final_dir)
    context = {"trial": name, "node_id": ray.get_runtime_context().get_node_id()}

    checkpoint = tune.get_checkpoint()
    finished = _finished_state(run_dir)  # an attempt completed, the driver died unaware
    if finished is None and checkpoint is not None:
        with checkpoint.as_directory() as saved:
            saved = Path(saved)
            state = json.loads((saved / SWEEP_STATE).read_text())
            if not state.get("finished"):
                # the checkpoint's training state replaces what the dead attempt left
                for sub in ("checkpoints", "eval", "best"):
                    shutil.rmtree(run_dir / sub, ignore_errors=True)
            run_dir.mkdir(parents=True, exist_ok=True)
            shutil.copytree(saved, run_dir, dirs_exist_ok=True)
        finished = state if state.get("finished") else None
    if finished is not None:  # report the finished run again, do not train it again
        _log_event(run_dir, "already_finished", timesteps=finished["timesteps"], **context)
        if remote:
            _upload(run_dir, final_dir)
        _report_final(run_dir, finished)
        return

    if checkpoint is None:
        # train.main makes the run folder (it refuses one that holds anything): the output
        # of an attempt that died before its first checkpoint goes, and the reporter logs
        # the start once training started in the new folder
        shutil.rmtree(run_dir, ignore_errors=True)
        context.update(attempt=1, restored_from=0)
    else:
        restored_from = int(state["timesteps"])
        events = _log_event(run_dir, "restore", timesteps=restored_from, **context)
        context["attempt"] = sum(e["event"] in ("start", "restore") for e in events)
        context["restored_from"] = restored_from

    args = trial_args(train, config["args"], run_dir, cpus)
    if checkpoint is not None:  # the checkpoint is back in the run folder: resume it there
        args = dataclasses.replace(args, resume=str(run_dir))
    _, budget, _ = resolve_hyperparams(args)
    reporter = TuneReportCallback(run_dir, context=context, budget=budget, prefix=args.algo,
                                  resumed=checkpoint is not None)  # fmt: skip
    comparison = train.main(args, callbacks=[reporter])

    final = {**_final_metrics(comparison, run_dir), **context}
    (run_dir / SWEEP_STATE).write_text(json.dumps(final))  # marks the run folder finished
    _log_event(run_dir, "finish", timesteps=final["timesteps"], **context)
    if remote:
        _upload(run_dir, final_dir)
    _report_final(run_dir, final)


def _finished_state(run_dir: Path) -> dict | None:
    """The final metrics a completed attempt left in ``run_dir``, or None."""
    path = run_dir / SWEEP_STATE
    state = json.loads(path.read_text()) if path.is_file() else {}
    return state if state.get("finished") else None


def _report_final(run_dir: Path, final: dict) -> None:
    """The last report of a trial: ``final`` with the finished run folder as its checkpoint
    (without the periodic checkpoints and TensorBoard logs)."""
    from ray import tune

    def skip(folder, names):
        return [n for n in names if folder == str(run_dir) and n in ("checkpoints", "tb")]

    with tempfile.TemporaryDirectory(prefix="checkpoint-") as tmp:
        shutil.copytree(run_dir, tmp, dirs_exist_ok=True, ignore=skip)
        tune.report(final, checkpoint=tune.Checkpoint.from_directory(tmp))
