"""A sweep's configuration (:func:`load_config`, :class:`SweepConfig`) and each trial's
``train.Args`` (:func:`trial_args`), judged as ``train.main`` judges them before Ray starts
(:mod:`agents.sweep` describes the sweep). Importable from :mod:`agents.sweep` as well.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import math
import re
import sys
import types
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr3_gym._validate import check_int, is_real
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "SweepConfig",
    "load_config",
    "trial_args",
    "import_train",
    "EVAL_METRICS",
    "FINAL_METRICS",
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
    """``import train`` with the repository root on ``sys.path`` (:mod:`agents.sweep`'s
    docstring): the given ``repo_root`` if ``train.py`` is there, else this package's
    checkout."""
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
    path = Path(path)
    raw = _read_raw(path)
    train = import_train(repo_root)
    settings = _settings(raw, path, storage_path)
    fixed = _check_fields(train.Args, raw.get("args") or {}, "args")
    cpus = settings["cpus_per_trial"]
    if raw.get("search") is not None:
        trials = None
        search, swept = _search_config(raw, train, fixed, cpus, settings["metric"])
    else:
        search = None
        trials, swept = _grid_trials(raw, train, fixed, cpus)
    return SweepConfig(**settings, args=fixed, trials=trials, search=search, swept=swept,
                       raw=raw)  # fmt: skip


def _read_raw(path: Path) -> dict:
    """The parsed config file at ``path``: a mapping of :data:`CONFIG_KEYS`."""
    import yaml

    if not path.is_file():
        raise InvalidInputError(f"sweep config: no file {str(path)!r}")
    raw = yaml.safe_load(path.read_text())
    if not isinstance(raw, dict):
        raise InvalidInputError(f"sweep config {str(path)!r}: expected a mapping at the top")
    unknown = sorted(set(raw) - set(CONFIG_KEYS))
    if unknown:
        raise InvalidInputError(f"sweep config: unknown key {unknown[0]!r} (keys: {', '.join(CONFIG_KEYS)})")  # fmt: skip
    return raw


def _settings(raw: dict, path: Path, storage_path: str | None) -> dict:
    """The sweep-wide :class:`SweepConfig` fields of ``raw``, checked, with their defaults:
    ``name`` (the file's stem), ``storage_path`` (``storage_path`` overrides the file's; a
    local one made absolute), ``cpus_per_trial``, ``max_failures``,
    ``max_concurrent_trials``, ``metric`` and ``mode``."""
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
    return dict(name=name, storage_path=storage, cpus_per_trial=cpus,
                max_failures=max_failures, max_concurrent_trials=concurrent, metric=metric,
                mode=mode)  # fmt: skip


def _search_config(raw: dict, train, fixed: dict, cpus: int, metric: str):
    """``(search, swept)`` of the config's ``search`` section: :attr:`SweepConfig.search`
    (the space with each key's type, ASHA's settings) and the space's keys. The space is
    judged as trials (with ``fixed``, the ``args``) at every choice of every key, each
    other key at its lower bound."""
    search = raw["search"]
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
    asha = _asha_settings(search.get("asha"), budget)
    search = {
        "num_samples": _positive_int(search, "num_samples", 8),
        "seed": _positive_int(search, "seed", 0, minimum=0),
        "space": dict(space),
        "types": types,
        "asha": asha,
    }
    return search, tuple(space)


def _asha_settings(asha, budget: int) -> dict | None:
    """A search's ``asha`` section, checked, with its defaults (``max_t``: the trials'
    ``budget`` in env steps), or None without one."""
    if asha is None:
        return None
    if not isinstance(asha, dict) or sorted(set(asha) - set(ASHA_KEYS)):
        raise InvalidInputError(f"sweep config search.asha: expected keys {list(ASHA_KEYS)}, got {asha!r}")  # fmt: skip
    asha = {"grace_period": 1, "reduction_factor": 2, "max_t": budget, **asha}
    for key in ASHA_KEYS:
        value = asha[key]
        if not is_real(value) or value <= (1 if key == "reduction_factor" else 0):
            raise InvalidInputError(f"sweep config search.asha: {key!r} must be a number > {1 if key == 'reduction_factor' else 0}, got {value!r}")  # fmt: skip
    if asha["grace_period"] > asha["max_t"]:
        raise InvalidInputError(f"sweep config search.asha: grace_period {asha['grace_period']} exceeds max_t {asha['max_t']}")  # fmt: skip
    return asha


def _grid_trials(raw: dict, train, fixed: dict, cpus: int):
    """``(trials, swept)`` of a grid/list config: every entry of ``trials`` with every
    point of ``grid``, over ``fixed`` (the ``args``), each judged as a trial; the keys whose
    values differ between trials, in the config's order."""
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
    return trials, swept
