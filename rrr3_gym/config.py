"""Configuration objects as plain data: :func:`to_dict` and :func:`from_dict` for every frozen
configuration dataclass of the project (the robot :class:`~rrr3_gym.params.RRR3Params`, the
realism parts of :mod:`rrr3_gym.realism`, the reward, the controllers' configs).

One mechanism for all of them, driven by each class's own fields: a nested configuration
becomes a nested dict, a tuple or an array a list; :func:`from_dict` rebuilds the nested
objects from the field types and lets the class's ``__post_init__`` validate the values
(an unknown key raises :class:`~rrr3_gym.errors.InvalidInputError` naming the class).
``from_dict(type(x), to_dict(x)) == x`` for every one (``tests/test_config.py``).
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from rrr3_gym.errors import InvalidInputError

__all__ = ["to_dict", "from_dict", "PlainData"]


def to_dict(config) -> dict:
    """The fields of the dataclass instance ``config`` as a JSON-friendly dict."""
    if not (dataclasses.is_dataclass(config) and not isinstance(config, type)):
        raise InvalidInputError(f"config must be a dataclass instance, got {config!r}")
    return {f.name: _plain(getattr(config, f.name)) for f in dataclasses.fields(config)}


def _plain(value):
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_dict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):  # e.g. a law's configurations by keyword
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def from_dict(cls, data: dict):
    """The ``cls`` instance of ``data`` (a dict from :func:`to_dict`, or fewer keys: the
    others keep their defaults); nested configurations are rebuilt from their field types."""
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise InvalidInputError(f"cls must be a dataclass, got {cls!r}")
    if not isinstance(data, dict):
        raise InvalidInputError(f"{cls.__name__}: expected a dict of its fields, got {data!r}")
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise InvalidInputError(
            f"{cls.__name__}: unknown field(s) {unknown}; expected some of {names}"
        )
    hints = typing.get_type_hints(cls)
    return cls(**{name: _rebuild(hints.get(name), value) for name, value in data.items()})


def _rebuild(hint, value):
    for candidate in (hint, *typing.get_args(hint)):  # X, or X | None
        if isinstance(candidate, type) and dataclasses.is_dataclass(candidate):
            if isinstance(value, dict):
                return from_dict(candidate, value)
    if isinstance(value, list):
        return tuple(_rebuild(None, v) for v in value)
    return value


class PlainData:
    """:func:`to_dict` and :func:`from_dict` as methods, for the project's configuration
    dataclasses (the realism parts, the env's configs)."""

    def to_dict(self) -> dict:
        """The fields as plain data (:func:`to_dict`)."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict):
        """The instance of ``data`` (:func:`from_dict`)."""
        return from_dict(cls, data)
