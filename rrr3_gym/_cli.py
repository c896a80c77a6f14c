"""The dataclass command line of ``train.py`` and the scripts, and their JSON output.

:func:`parse_args` is ``tyro.cli`` (the command-line library CleanRL uses) on a typed
``Args`` dataclass: each field becomes ``--field-name`` (underscores as dashes) with its
type and default, and the string literal written under the field is its ``--help`` text::

    @dataclass
    class Args:
        total_timesteps: int = 100_000
        \"\"\"environment steps to train for\"\"\"

    args = parse_args(Args)                               # sys.argv[1:]
    args = parse_args(Args, ["--total-timesteps", "5000"])

Field types: anything tyro reads, e.g. ``int``, ``float``, ``str``, ``Path``, ``bool``
(``--flag`` / ``--no-flag``), ``Literal[...]`` (choices), ``X | None`` (the word ``None``
on the command line), ``tuple[X, ...]`` (any number of values after the flag) and
``dict[str, X]`` (``KEY VALUE`` pairs). A bad value exits with status 2 and a message
naming the flag, as argparse does.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["parse_args", "write_json"]


def parse_args(cls: type, argv: list[str] | None = None, description: str | None = None):
    """An instance of dataclass ``cls`` from ``argv`` (default ``sys.argv[1:]``);
    ``description`` heads ``--help`` (default: the class docstring)."""
    import tyro

    return tyro.cli(cls, args=argv, description=description)


def write_json(path, data) -> None:
    """``data`` as indented JSON (numpy scalars and arrays as numbers and lists)."""

    def default(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return o.item()
        raise TypeError(f"not JSON serializable: {type(o).__name__}")

    Path(path).write_text(json.dumps(data, indent=2, default=default) + "\n")
