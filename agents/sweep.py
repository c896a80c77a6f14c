"""Sweeps of ``train.py`` on Ray Tune: seeds x algorithms x bases x tasks x hyperparameters
(a grid or a list), or a search (Optuna's sampler, ASHA early stopping) over declared
ranges; embedded on this machine by default, on any Ray cluster by address.

    python scripts/sweep.py sweeps/ppo_seeds.yaml                  # an embedded local Ray
    python scripts/sweep.py sweeps/ppo_seeds.yaml --address HEAD_IP:6379   # a cluster
    python scripts/sweep.py sweeps/ppo_seeds.yaml --resume         # after the driver died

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

import copy
import csv
import dataclasses
import datetime
import functools
import io
import itertools
import json
import math
import os
import re
import resource
import shutil
import sys
import tempfile
import types
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from rrr3_gym._validate import check_int, is_real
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

REPO_ROOT = Path(__file__).resolve().parents[1]
"""The checkout this module lies in (``train.py`` is at its root)."""

EVAL_METRICS = ("eval_reward_mean", "eval_reward_std", "eval_rms_position_error_mm_mean")
"""Reported at every evaluation of the EvalCallback (a search's ``metric`` is one of
these: ASHA compares trials at every report). They are scored on the EvalCallback's own
episodes (``Args.eval_callback_seed``), not on the comparison's or the leaderboard's."""
FINAL_METRICS = ("reward", "rms_position_error_mm", "ratio_rms_position_error_vs_afcail")
"""Reported once a trial finished: its policy in comparison.json (the paper's scenario,
``Args.eval_episodes`` episodes); the ratio is to AFCAIL's RMS position error."""
SWEEP_LOG = "sweep_log.jsonl"
"""File of a trial's run folder: one JSON line per event (start / restore / finish)."""
MANAGED_FIELDS = ("out", "resume")
"""``train.Args`` fields the sweep sets itself (a config must not)."""
CONFIG_KEYS = ("name", "storage_path", "cpus_per_trial", "max_failures",
               "max_concurrent_trials", "metric", "mode", "args", "grid", "trials", "search")  # fmt: skip
SEARCH_KEYS = ("num_samples", "space", "seed", "asha")
ASHA_KEYS = ("grace_period", "reduction_factor", "max_t")
DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")
"""Forms of a search range: ``{uniform: [low, high]}``, ``{loguniform: [low, high]}``,
``{randint: [low, high]}`` (integers low <= x < high, Tune's convention) and
``{choice: [a, b, ...]}`` (scalars: Optuna's categorical)."""


# --- train.py ---------------------------------------------------------------------------


def import_train(repo_root: str | Path | None = None):
    """``import train`` with the repository root on ``sys.path`` (module docstring): the
    given ``repo_root`` if ``train.py`` is there, else this package's checkout."""
    if "train" in sys.modules and hasattr(sys.modules["train"], "main"):
        return sys.modules["train"]
    for root in (repo_root, REPO_ROOT):
        if root is not None and (Path(root) / "train.py").is_file():
            if str(root) not in sys.path:
                sys.path.insert(0, str(root))
            import train

            return train
    raise InvalidInputError(
        f"cannot import train.py: not in {str(repo_root)!r} nor in {str(REPO_ROOT)!r}; on a "
        f"cluster, put the checkout at the same path on every node or install it there with "
        f"pip install -e"
    )


def _coerce(key: str, hint, value, where: str):
    """``value`` as the type of field ``key`` (YAML reads ``3e-4`` as a string and lists for
    tuples), or an InvalidInputError naming the key."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None and len(options) < len(typing.get_args(hint)):
            return None
        if len(options) == 1:
            return _coerce(key, options[0], value, where)
        return value
    bad = InvalidInputError(f"sweep config {where}: {key!r} expects {hint}, got {value!r}")
    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise bad
        return bool(value)
    if hint in (int, float):
        number = value
        if isinstance(value, str):
            try:
                number = float(value)
            except ValueError:
                raise bad from None
        if not is_real(number):
            raise bad
        if hint is float:
            return float(number)
        if float(number) != math.floor(float(number)):
            raise bad
        return int(number)
    if hint is str:
        if not isinstance(value, str):
            raise bad
        return value
    if origin is typing.Literal:
        if value not in typing.get_args(hint):
            raise InvalidInputError(
                f"sweep config {where}: {key!r} must be one of {list(typing.get_args(hint))}, "
                f"got {value!r}"
            )
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad
        item = typing.get_args(hint)[0] if typing.get_args(hint) else object
        if item is object or item is Ellipsis:
            return tuple(value)
        return tuple(_coerce(key, item, v, where) for v in value)
    return value  # other types: train.Args / check_args judge them


def _check_fields(args_cls, fields: dict, where: str) -> dict:
    """``fields`` with the ``train.Args`` fields' values of the fields' types; the other keys
    are the algorithm's hyperparameters, kept as given (judged with the trial's algorithm:
    :func:`_judged`). An error names a key the sweep sets itself."""
    if not isinstance(fields, dict):
        raise InvalidInputError(f"sweep config {where}: expected a mapping of train.Args fields and hyperparameters, got {fields!r}")  # fmt: skip
    hints = typing.get_type_hints(args_cls)
    out = {}
    for key, value in fields.items():
        _check_key(key, where)
        out[key] = _coerce(key, hints[key], value, where) if key in hints else value
    return out


def _check_key(key, where: str) -> None:
    if not isinstance(key, str):
        raise InvalidInputError(f"sweep config {where}: keys must be names, got {key!r}")
    if key in MANAGED_FIELDS:
        raise InvalidInputError(f"sweep config {where}: {key!r} is set by the sweep, not the config")  # fmt: skip


def trial_args(train_module, fields: dict, run_dir: str | Path, cpus: int = 1):
    """``train.Args`` of one trial: ``fields`` (``train.Args`` fields; any other key is a
    hyperparameter of the algorithm and goes into ``Args.hyperparams``, with those the
    config gives there), the run folder ``out=run_dir``, no progress bar and
    ``torch_threads=cpus`` unless given (a trial must not use more threads than the CPUs it
    reserved)."""
    args_cls = train_module.Args
    names = {f.name for f in dataclasses.fields(args_cls)}
    fields = _check_fields(args_cls, dict(fields), "trial")
    hyperparams = {k: fields.pop(k) for k in list(fields) if k not in names}
    given = fields.get("hyperparams", {})
    if not isinstance(given, dict):
        raise InvalidInputError(f"sweep config: 'hyperparams' must be a mapping, got {given!r}")  # fmt: skip
    twice = sorted(set(given) & set(hyperparams))
    if twice:
        raise InvalidInputError(f"sweep config: {twice[0]!r} is both a key of its own and in 'hyperparams'")  # fmt: skip
    if hyperparams:
        fields["hyperparams"] = {**given, **hyperparams}
    if "torch_threads" in names:
        threads = fields.setdefault("torch_threads", cpus)
        if threads > cpus:
            raise InvalidInputError(
                f"sweep config: torch_threads={threads} exceeds cpus_per_trial={cpus}"
            )
    if "progress_bar" in names:
        fields.setdefault("progress_bar", False)
    return dataclasses.replace(args_cls(), **fields, out=str(run_dir))


def _judged(train_module, fields: dict, cpus: int, where: str):
    """``(args, hyperparameters, total_timesteps)`` of a trial's ``fields``, judged as
    ``train.main`` judges them before it trains (``check_args``, the task, and
    ``agents.training.check_hyperparams``: a hyperparameter the trial's algorithm does not
    take is an error naming it), before Ray starts."""
    from agents.training import check_hyperparams, env_kwargs_of, resolve_hyperparams

    args = trial_args(train_module, fields, "unused", cpus)
    try:
        train_module.check_args(copy.deepcopy(args))
        env_kwargs_of(args)
        hp, total_timesteps, _ = resolve_hyperparams(args)
        check_hyperparams(args.algo, hp)
    except InvalidInputError as exc:
        raise InvalidInputError(
            f"sweep config {where} (algo {args.algo!r}; a key that is not a train.Args field is "
            f"one of its hyperparameters): {exc}"
        ) from exc
    return args, hp, total_timesteps


# --- the config ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepConfig:
    """A sweep configuration file (yaml), checked. See ``sweeps/*.yaml`` for examples::

        name: ppo_seeds            # the experiment's folder under storage_path
        storage_path: runs/sweeps  # local/shared folder or bucket URI (s3://..., gs://...)
        cpus_per_trial: 1          # CPUs Ray reserves per trial = its torch/numba threads
        max_failures: 2            # retries of a trial whose worker died (from its checkpoint)
        max_concurrent_trials: 4   # optional cap (default: as many as the CPUs allow)
        metric: eval_reward_mean   # ranks the summary; the search's objective
        mode: max
        args: {total_timesteps: 200000}    # train.Args fields / hyperparameters of every trial
        grid: {seed: [0, 1, 2, 3], base: [afcail, pid]}   # every combination
        trials: [{learning_rate: 3.0e-4}, {learning_rate: 1.0e-4, n_epochs: 5}]
        # or, instead of grid/trials:
        search: {num_samples: 16, seed: 0,
                 space: {learning_rate: {loguniform: [1.0e-5, 1.0e-3]}},
                 asha: {grace_period: 20000, reduction_factor: 2}}   # in env steps

    Keys that are not ``train.Args`` fields are hyperparameters of the algorithm (they may
    also be given as ``hyperparams: {...}``, the field). A grid over ``algo`` takes the
    hyperparameters that every algorithm in it takes; per-algorithm ones go in ``trials``
    (``[{algo: ppo, n_epochs: 5}, {algo: sac, learning_starts: 1000}]``). Entries of the
    file's ``policy_kwargs`` are not keys of their own: a ``policy_kwargs`` value replaces
    the file's mapping. ``grid`` and ``trials`` combine as a product (each list entry with
    each grid point); a search samples ``num_samples`` trials with Optuna's TPE sampler,
    ASHA stopping the weakest at ``grace_period * reduction_factor^k`` env steps
    (``max_t``: the budget; a search's ``space`` is judged at its lower bounds and at every
    choice before Ray starts).
    """

    name: str
    storage_path: str
    cpus_per_trial: int
    max_failures: int
    max_concurrent_trials: int | None
    metric: str
    mode: str
    args: dict
    trials: tuple[dict, ...] | None  # the grid/list expanded; None for a search
    search: dict | None
    swept: tuple[str, ...]  # the fields that differ between trials (they name the trials)
    raw: dict  # the parsed file (compared on --resume)

    @property
    def experiment_path(self) -> str:
        """``<storage_path>/<name>`` (a local absolute path or a URI)."""
        return f"{self.storage_path.rstrip('/')}/{self.name}"


def _is_uri(path: str) -> bool:
    return "://" in path and not path.startswith("file://")


def _positive_int(raw: dict, key: str, default, minimum: int = 1):
    value = raw.get(key, default)
    if value is None and default is None:
        return None
    return check_int(f"sweep config: {key!r}", value, minimum)


def _space_domain(key: str, hint, spec):
    """A Tune search domain from ``{form: [arguments]}`` (:data:`DISTRIBUTIONS`)."""
    from ray import tune

    where = f"search.space.{key}"
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise InvalidInputError(f"sweep config {where}: expected one of {{form: [...]}} with form in {list(DISTRIBUTIONS)}, got {spec!r}")  # fmt: skip
    form, values = next(iter(spec.items()))
    if not isinstance(values, list) or not values:
        raise InvalidInputError(f"sweep config {where}: {form} takes a non-empty list, got {values!r}")  # fmt: skip
    if form == "choice":
        values = [_coerce(key, hint, v, where) for v in values]
        if not all(v is None or isinstance(v, (bool, int, float, str)) for v in values):
            raise InvalidInputError(f"sweep config {where}: choice takes scalars (Optuna's categorical); sweep {key!r} with a grid instead")  # fmt: skip
        return tune.choice(values)
    if len(values) != 2:
        raise InvalidInputError(f"sweep config {where}: {form} takes [low, high], got {values!r}")  # fmt: skip
    kind = int if form == "randint" else float
    low, high = (_coerce(key, kind, v, where) for v in values)
    if not low < high or (form == "loguniform" and low <= 0):
        raise InvalidInputError(f"sweep config {where}: {form} needs {'0 < ' if form == 'loguniform' else ''}low < high, got {values!r}")  # fmt: skip
    if hint is int and form != "randint" or hint is float and form == "randint":
        raise InvalidInputError(f"sweep config {where}: {key!r} is {getattr(hint, '__name__', hint)}; use {'randint' if hint is int else 'uniform/loguniform'}")  # fmt: skip
    return {"uniform": tune.uniform, "loguniform": tune.loguniform, "randint": tune.randint}[form](low, high)  # fmt: skip


def _space_values(key: str, hint, spec) -> list:
    """Values a search range of :func:`_space_domain` (checked) can give: every choice, or
    the lower bound."""
    form, values = next(iter(spec.items()))
    if form == "choice":
        return [_coerce(key, hint, v, f"search.space.{key}") for v in values]
    return [_coerce(key, int if form == "randint" else float, values[0], f"search.space.{key}")]


def load_config(path: str | Path, *, storage_path: str | None = None,
                repo_root: str | Path | None = None) -> SweepConfig:  # fmt: skip
    """Read and check the sweep config at ``path`` (:class:`SweepConfig`). ``storage_path``
    overrides the file's. Every grid/list trial's ``train.Args`` is built and checked here
    (``train.check_args``), before Ray starts."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"sweep config: no file {str(path)!r}")
    raw = yaml.safe_load(path.read_text())
    if not isinstance(raw, dict):
        raise InvalidInputError(f"sweep config {str(path)!r}: expected a mapping at the top")
    unknown = sorted(set(raw) - set(CONFIG_KEYS))
    if unknown:
        raise InvalidInputError(f"sweep config: unknown key {unknown[0]!r} (keys: {', '.join(CONFIG_KEYS)})")  # fmt: skip
    train = import_train(repo_root)
    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9._-]+", name):
        raise InvalidInputError(f"sweep config: 'name' must be a folder name ([A-Za-z0-9._-]), got {name!r}")  # fmt: skip
    storage = storage_path if storage_path is not None else raw.get("storage_path", "runs/sweeps")
    if not isinstance(storage, str) or not storage:
        raise InvalidInputError(f"sweep config: 'storage_path' must be a path or URI, got {storage!r}")  # fmt: skip
    if not _is_uri(storage):  # Tune wants absolute local paths; relative to the driver's cwd
        storage = str(Path(storage.removeprefix("file://")).expanduser().resolve())
    cpus = _positive_int(raw, "cpus_per_trial", 1)
    max_failures = _positive_int(raw, "max_failures", 2, minimum=0)
    concurrent = _positive_int(raw, "max_concurrent_trials", None)
    mode = raw.get("mode", "max")
    if mode not in ("max", "min"):
        raise InvalidInputError(f"sweep config: 'mode' must be 'max' or 'min', got {mode!r}")
    metric = raw.get("metric", "eval_reward_mean")
    if metric not in EVAL_METRICS + FINAL_METRICS:
        raise InvalidInputError(f"sweep config: 'metric' must be one of {list(EVAL_METRICS + FINAL_METRICS)}, got {metric!r}")  # fmt: skip
    fixed = _check_fields(train.Args, raw.get("args") or {}, "args")

    search = raw.get("search")
    trials = None
    if search is not None:
        if "grid" in raw or "trials" in raw:
            raise InvalidInputError("sweep config: 'search' excludes 'grid' and 'trials' (a search samples its trials)")  # fmt: skip
        if not isinstance(search, dict) or sorted(set(search) - set(SEARCH_KEYS)):
            raise InvalidInputError(f"sweep config search: expected keys {list(SEARCH_KEYS)}, got {search!r}")  # fmt: skip
        if metric not in EVAL_METRICS:
            raise InvalidInputError(f"sweep config: a search's 'metric' must be reported at every evaluation: one of {list(EVAL_METRICS)}, got {metric!r}")  # fmt: skip
        space = search.get("space")
        if not isinstance(space, dict) or not space:
            raise InvalidInputError("sweep config search: 'space' must map train.Args fields or hyperparameters to ranges")  # fmt: skip
        _, hp, budget = _judged(train, fixed, cpus, "args")
        hints = typing.get_type_hints(train.Args)
        types = {}
        for key in space:
            _check_key(key, "search.space")
            if key in fixed:
                raise InvalidInputError(f"sweep config: {key!r} is both in 'args' and in search.space")  # fmt: skip
            # a hyperparameter's type: that of its value in the file (int or float), if any
            default = type(hp.get(key))
            types[key] = hints.get(key, default if default in (int, float) else None)
            _space_domain(key, types[key], space[key])  # checks the range
        # every choice of every key, each other key at its lower bound, judged as a trial
        options = [_space_values(key, types[key], space[key]) for key in space]
        for i, values in enumerate(itertools.product(*options)):
            _judged(train, {**fixed, **dict(zip(space, values))}, cpus, f"search.space (point {i}: {dict(zip(space, values))})")  # fmt: skip
        asha = search.get("asha")
        if asha is not None:
            if not isinstance(asha, dict) or sorted(set(asha) - set(ASHA_KEYS)):
                raise InvalidInputError(f"sweep config search.asha: expected keys {list(ASHA_KEYS)}, got {asha!r}")  # fmt: skip
            asha = {"grace_period": 1, "reduction_factor": 2, "max_t": budget, **asha}
            for key in ASHA_KEYS:
                value = asha[key]
                if not is_real(value) or value <= (1 if key == "reduction_factor" else 0):
                    raise InvalidInputError(f"sweep config search.asha: {key!r} must be a number > {1 if key == 'reduction_factor' else 0}, got {value!r}")  # fmt: skip
            if asha["grace_period"] > asha["max_t"]:
                raise InvalidInputError(f"sweep config search.asha: grace_period {asha['grace_period']} exceeds max_t {asha['max_t']}")  # fmt: skip
        search = {
            "num_samples": _positive_int(search, "num_samples", 8),
            "seed": _positive_int(search, "seed", 0, minimum=0),
            "space": dict(space),
            "types": types,
            "asha": asha,
        }
        swept = tuple(space)
    else:
        grid = raw.get("grid") or {}
        if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
            raise InvalidInputError(f"sweep config grid: expected field: [values, ...] lists, got {grid!r}")  # fmt: skip
        entries = raw.get("trials") or [{}]
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise InvalidInputError(f"sweep config trials: expected a list of mappings, got {entries!r}")  # fmt: skip
        points = [dict(zip(grid, values)) for values in itertools.product(*grid.values())]
        trials = []
        for i, (entry, point) in enumerate(itertools.product(entries, points)):
            overlap = set(entry) & set(point)
            if overlap:
                raise InvalidInputError(f"sweep config: {sorted(overlap)[0]!r} is both in 'grid' and in trials[{i % len(entries)}]")  # fmt: skip
            fields = {**fixed, **_check_fields(train.Args, {**entry, **point}, f"trial {i}")}
            _judged(train, fields, cpus, f"trial {i}")  # every trial judged before Ray starts
            trials.append(fields)
        if len({json.dumps(t, sort_keys=True, default=str) for t in trials}) < len(trials):
            raise InvalidInputError("sweep config: two trials have the same arguments (a grid value repeated?)")  # fmt: skip
        trials = tuple(trials)
        order = dict.fromkeys([k for entry in entries for k in entry] + list(grid))
        swept = tuple(k for k in order if len({repr(t.get(k)) for t in trials}) > 1)
    return SweepConfig(name=name, storage_path=storage, cpus_per_trial=cpus,
                       max_failures=max_failures, max_concurrent_trials=concurrent,
                       metric=metric, mode=mode, args=fixed, trials=trials, search=search,
                       swept=swept, raw=raw)  # fmt: skip


# --- one trial ------------------------------------------------------------------------------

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
    trial's run folder ``<experiment_path>/runs/<trial name>`` (module docstring), starting
    afresh or from ``ray.tune.get_checkpoint()``."""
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
