"""Sweeps of ``train.py`` on Ray Tune: seeds x algorithms x bases x tasks x hyperparameters
(a grid or a list), or a search (Optuna's sampler, ASHA early stopping) over declared
ranges; embedded on this machine by default, on any Ray cluster by address.

    python scripts/sweep.py sweeps/ppo_seeds.yaml                  # an embedded local Ray
    python scripts/sweep.py sweeps/ppo_seeds.yaml --address HEAD_IP:6379   # a cluster
    python scripts/sweep.py sweeps/ppo_seeds.yaml --resume         # after the driver died

This module runs the sweep on Ray Tune and writes its summary; the config and each trial's
``train.Args`` are :mod:`agents.sweep_config` (:class:`SweepConfig` lists every key), one
trial is :mod:`agents.sweep_trial`; their names are importable from here as well.

**A trial** is one ``train.main(train.Args(**fields), callbacks=[TuneReportCallback])`` call
in the Ray worker's process (not the command line in a subprocess). ``Args`` is built from
the config's keys generically: a field of ``train.Args`` (``seed``, ``base``, ``algo``,
``env_id``, ``total_timesteps``, ... as that dataclass has them) is that field; any other
key is a hyperparameter of the trial's algorithm (``learning_rate``, ``gamma``,
``n_epochs``, ...: an entry of ``hyperparams/<algo>.yml``) and goes into ``Args.hyperparams``,
overriding the file's value. Every trial is judged before Ray starts as ``train.main``
judges it (``check_args``, the task, ``agents.training.resolve_hyperparams`` and
``check_hyperparams``): a key that is neither a field nor a hyperparameter of the trial's
algorithm is an error naming it.
:class:`TuneReportCallback` reports each of the EvalCallback's evaluations to Tune
(``eval_reward_mean`` ...) with a checkpoint (model + VecNormalize + the run folder's
evaluation log and best model); the last report carries the comparison's metrics
(``reward``, ``rms_position_error_mm``, ...) and the finished run folder.

**Resources.** Each trial asks Ray for ``cpus_per_trial`` CPUs and uses as many threads:
torch (``Args.torch_threads``) and numba (``numba.set_num_threads``; the vector env's
threaded kernel then splits its robots over that many threads, bitwise the same result),
so that the trials Ray packs onto a node do not oversubscribe its cores.

**Output** (``<storage_path>/<name>/``, a local or shared folder, or a bucket URI):

======================  =================================================================
``runs/<trial>/``       the trial's run folder as ``train.py --out`` writes it (model.zip,
                        vecnormalize.pkl, comparison.json, eval/, ...), and
                        ``sweep_log.jsonl``: one line per attempt (start / restore) and
                        one at the finish, ``sweep_result.json``: the final metrics; the
                        leaderboard reads these folders as they are
``summary.csv``, ``.md`` one row per trial: status, the swept fields, metrics, attempts
``sweep.yaml``          the config the sweep started with (``--resume`` must match it)
``<trial dir>/``        Tune's own: result.json, progress.csv, checkpoint_*/
======================  =================================================================

**Fault tolerance.** A trial whose worker dies is retried (``max_failures`` times) from its
last checkpoint: the run folder's model, VecNormalize and evaluation log are put back and
``train.main`` resumes (``Args.resume``). A sweep whose driver died is resumed with
``--resume`` (``Tuner.restore``): finished trials are not run again, the others continue
from their last checkpoints. (Tune records its state every ~10 s: a trial that finished
just before the driver died is handed out again, finds its finished run folder or final
checkpoint and reports it without training.)

**Importing train.py on the workers.** ``train.py`` lies at the repository root, outside
the installed packages, and Tune runs trials in the trial's own working directory. The
trial function therefore puts the repository root on ``sys.path`` before ``import train``:
the driver's checkout if it exists on the worker's node (one machine, or the same path on
every node), else the root of the worker's own installed ``agents`` package (a checkout
installed with ``pip install -e`` at another path).
"""

from __future__ import annotations

import csv
import functools
import io
import os
import re
from pathlib import Path

# the names marked noqa are re-exported: this module's own before the config and the trial
# moved out (scripts, tests and users import them from here)
from agents.sweep_config import (
    ASHA_KEYS,  # noqa: F401
    CONFIG_KEYS,  # noqa: F401
    DISTRIBUTIONS,  # noqa: F401
    EVAL_METRICS,
    FINAL_METRICS,
    MANAGED_FIELDS,  # noqa: F401
    REPO_ROOT,  # noqa: F401
    SEARCH_KEYS,  # noqa: F401
    SweepConfig,
    _is_uri,
    _space_domain,
    import_train,
    load_config,
    trial_args,
)
from agents.sweep_trial import (
    SWEEP_LOG,
    SWEEP_STATE,  # noqa: F401
    TuneReportCallback,
    _last_evaluation,  # noqa: F401
    read_log,  # noqa: F401
    run_trial,
)
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "SweepConfig",
    "load_config",
    "trial_args",
    "TuneReportCallback",
    "run_trial",
    "run_sweep",
    "EVAL_METRICS",
    "FINAL_METRICS",
    "SWEEP_LOG",
]


# --- the sweep ------------------------------------------------------------------------------


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (tuple, list)):
        return "-".join(_short(v) for v in value)
    return str(value)


def trial_name(trial, keys: tuple[str, ...] = ()) -> str:
    """``<index>_<field>=<value>_...`` over the swept ``keys`` (folder-safe, at most 120
    characters): the trial's name, its Tune folder and its run folder's name."""
    index = trial.trial_id.rsplit("_", 1)[-1]
    fields = trial.config.get("args", {})
    name = "_".join([index, *(f"{k}={_short(fields.get(k))}" for k in keys)])
    return re.sub(r"[^A-Za-z0-9=.,+_-]", "", name)[:120]


def _read_text(target: str) -> str | None:
    if not _is_uri(target):
        path = Path(target)
        return path.read_text() if path.is_file() else None
    import pyarrow.fs as pafs

    fs, path = pafs.FileSystem.from_uri(target)
    if fs.get_file_info(path).type != pafs.FileType.File:
        return None
    with fs.open_input_stream(path) as f:
        return f.read().decode()


def _write_text(target: str, text: str) -> None:
    if not _is_uri(target):
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        Path(target).write_text(text)
        return
    import pyarrow.fs as pafs

    fs, path = pafs.FileSystem.from_uri(target)
    fs.create_dir(path.rsplit("/", 1)[0], recursive=True)
    with fs.open_output_stream(path) as f:
        f.write(text.encode())


def summary_rows(results, config: SweepConfig) -> list[dict]:
    """One row per trial of a Tune ``ResultGrid``: ``status`` is ``finished``, ``error``
    (its retries exhausted) or ``stopped`` (by ASHA, before its budget), then the swept
    fields and the last reported metrics; finished trials first, best first by
    ``config.metric``."""
    rows = []
    for result in results:
        metrics = result.metrics or {}
        fields = (result.config or {}).get("args", {})
        status = "finished" if metrics.get("finished") else "error" if result.error else "stopped"
        trial = Path(result.path).name
        row = {"trial": trial, "status": status}
        row.update({k: _short(fields.get(k)) for k in config.swept})
        row.update({k: metrics.get(k) for k in ("timesteps", "eval_reward_mean", "eval_rms_position_error_mm_mean")})  # fmt: skip
        row.update({k: metrics.get(k) for k in FINAL_METRICS})
        row.update(wall_s=metrics.get("wall_s"), cpu_s=metrics.get("cpu_s"),
                   attempts=metrics.get("attempt"), node_id=metrics.get("node_id"),
                   run=f"runs/{trial}" if status == "finished" else "")  # fmt: skip
        rows.append(row)
    sign = -1.0 if config.mode == "max" else 1.0

    def rank(row):  # finished trials first, each group best first
        value = row[config.metric]
        return row["status"] != "finished", value is None, sign * (value or 0.0)

    return sorted(rows, key=rank)


def _tables(rows: list[dict]) -> tuple[str, str]:
    """``rows`` as CSV and as a markdown table."""
    if not rows:
        return "", "(no trials)\n"
    columns = list(rows[0])
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)

    def cell(v):
        return "" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]
    return text.getvalue(), "\n".join(lines) + "\n"


def run_sweep(config_path: str | Path, *, address: str | None = None, resume: bool = False,
              storage_path: str | None = None, verbose: int = 1) -> list[dict]:  # fmt: skip
    """Run (or, ``resume``, continue) the sweep of ``config_path`` and return its summary
    rows (:func:`summary_rows`), also written to ``<experiment>/summary.csv`` and ``.md``.

    ``address=None``: an embedded local Ray on this machine's loopback, started and stopped
    here; ``address="HOST:PORT"`` (or ``"auto"``): join that running cluster. A Ray already
    initialized in this process is used as it is (and left running)."""
    import yaml

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report to the internet
    if address is None:
        # Ray's switch for a local-only Ray: every process on 127.0.0.1 (read when ray is
        # first imported, so before load_config, whose search spaces import ray.tune)
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    config = load_config(config_path, storage_path=storage_path)
    import ray
    from ray import tune

    experiment = config.experiment_path
    started = _read_text(f"{experiment}/sweep.yaml")
    if resume:
        if started is None or not tune.Tuner.can_restore(experiment):
            raise InvalidInputError(f"--resume: no sweep to resume at {experiment!r} (started: {started is not None})")  # fmt: skip
        if yaml.safe_load(started) != config.raw:
            raise InvalidInputError(f"--resume: {str(config_path)!r} differs from the config the sweep started with ({experiment}/sweep.yaml)")  # fmt: skip
    elif started is not None or tune.Tuner.can_restore(experiment):
        raise InvalidInputError(f"sweep {experiment!r} exists: continue it with --resume, or give another name or --storage-path")  # fmt: skip

    train = import_train()
    trainable = tune.with_resources(
        tune.with_parameters(run_trial, repo_root=str(Path(train.__file__).resolve().parent),
                             experiment_path=experiment, cpus=config.cpus_per_trial),
        {"cpu": config.cpus_per_trial},
    )  # fmt: skip
    own_ray = not ray.is_initialized()
    if own_ray:
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=verbose >= 2)
    try:
        if resume:
            tuner = tune.Tuner.restore(experiment, trainable, resume_errored=True)
        else:
            _write_text(f"{experiment}/sweep.yaml", Path(config_path).read_text())
            tuner = tune.Tuner(trainable, param_space=_param_space(config),
                               tune_config=_tune_config(config),
                               run_config=tune.RunConfig(
                                   name=config.name, storage_path=config.storage_path,
                                   failure_config=tune.FailureConfig(max_failures=config.max_failures),
                                   # every checkpoint is kept: with num_to_keep, a resumed
                                   # Tune deletes again one it had deleted (and fails)
                                   checkpoint_config=tune.CheckpointConfig(num_to_keep=None),
                                   verbose=verbose))  # fmt: skip
        results = tuner.fit()
    finally:
        if own_ray:
            ray.shutdown()
    rows = summary_rows(results, config)
    csv_text, markdown = _tables(rows)
    _write_text(f"{experiment}/summary.csv", csv_text)
    _write_text(f"{experiment}/summary.md", markdown)
    return rows


def _param_space(config: SweepConfig) -> dict:
    from ray import tune

    if config.search is None:
        return {"args": tune.grid_search(list(config.trials))}
    types = config.search["types"]
    space = {k: _space_domain(k, types[k], spec) for k, spec in config.search["space"].items()}
    return {"args": {**config.args, **space}}


def _tune_config(config: SweepConfig):
    from ray import tune

    naming = functools.partial(trial_name, keys=config.swept)
    common = dict(trial_name_creator=naming, trial_dirname_creator=naming,
                  max_concurrent_trials=config.max_concurrent_trials)  # fmt: skip
    if config.search is None:
        return tune.TuneConfig(**common)
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    asha = config.search["asha"]
    scheduler = None if asha is None else ASHAScheduler(time_attr="timesteps", **asha)
    return tune.TuneConfig(metric=config.metric, mode=config.mode,
                           search_alg=OptunaSearch(seed=config.search["seed"]),
                           scheduler=scheduler, num_samples=config.search["num_samples"],
                           **common)  # fmt: skip
