"""The dataclass command line of ``train.py`` and the scripts, and their JSON output.

:func:`parse_args` turns a typed ``Args`` dataclass into ``argparse``: each
field becomes ``--field-name`` (underscores as dashes) with its type and default, and the
string literal written under the field is its ``--help`` text (the CleanRL pattern of
``tyro.cli(Args)``, without the dependency)::

    @dataclass
    class Args:
        total_timesteps: int = 100_000
        \"\"\"environment steps to train for\"\"\"

    args = parse_args(Args)                               # sys.argv[1:]
    args = parse_args(Args, ["--total-timesteps", "5000"])

Field types: ``int``, ``float``, ``str``, ``Path``, ``bool`` (``--flag`` / ``--no-flag``),
``Literal[...]`` (choices), ``X | None`` (the word ``None`` on the command line) and
``tuple[X, ...]`` (any number of values after the flag).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
import types
import typing
from pathlib import Path

import numpy as np

__all__ = ["field_docs", "build_parser", "parse_args", "write_json"]


def field_docs(cls: type) -> dict[str, str]:
    """The docstring written under each field of dataclass ``cls`` (source order)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):  # e.g. defined in an interactive session
            continue
        body = ast.parse(source).body[0].body  # type: ignore[attr-defined]
        for node, nxt in zip(body, body[1:] + [None]):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(inspect.cleandoc(nxt.value.value).split())
    return docs


def _strip_optional(tp) -> tuple[object, bool]:
    """``X | None`` -> (X, True); anything else -> (tp, False)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
    return tp, False


def _converter(tp, optional: bool, name: str):
    def convert(text: str):
        if optional and text == "None":
            return None
        try:
            return tp(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(
                f"--{name}: expected {tp.__name__}{' or None' if optional else ''}, got {text!r}"
            ) from exc

    convert.__name__ = tp.__name__  # argparse names the type in its error messages
    return convert


def build_parser(cls: type, description: str | None = None) -> argparse.ArgumentParser:
    """An ``argparse`` parser for dataclass ``cls`` (module docstring)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"cls must be a dataclass type, got {cls!r}")
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    parser = argparse.ArgumentParser(
        description=description if description is not None else inspect.getdoc(cls),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        help_text = docs.get(f.name, "")
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        kwargs: dict = {"dest": f.name, "default": default, "help": help_text}
        if default is None and f.default is dataclasses.MISSING:
            kwargs["required"] = True
        tp, optional = _strip_optional(hints[f.name])
        origin = typing.get_origin(tp)
        if tp is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif origin is typing.Literal:
            choices = typing.get_args(tp)
            kind = type(choices[0])
            kwargs["type"] = _converter(kind, optional, f.name)
            kwargs["choices"] = [c for c in choices] + ([None] if optional else [])
            kwargs["metavar"] = "{" + ",".join(str(c) for c in kwargs["choices"]) + "}"
        elif origin is tuple:
            item = typing.get_args(tp)[0]
            kwargs["nargs"] = "*"
            kwargs["type"] = _converter(item, False, f.name)
        elif tp in (int, float, str, Path):
            kwargs["type"] = _converter(tp, optional, f.name)
        else:
            raise TypeError(f"field {f.name!r} of {cls.__name__}: unsupported type {tp!r}")
        parser.add_argument(flag, **kwargs)
    return parser


def parse_args(cls: type, argv: list[str] | None = None, description: str | None = None):
    """An instance of dataclass ``cls`` from ``argv`` (default ``sys.argv[1:]``)."""
    namespace = build_parser(cls, description).parse_args(argv)
    values = vars(namespace)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp, _ = _strip_optional(hints[f.name])
        if typing.get_origin(tp) is tuple and values[f.name] is not None:
            values[f.name] = tuple(values[f.name])
    return cls(**values)


def write_json(path, data) -> None:
    """``data`` as indented JSON (numpy scalars and arrays as numbers and lists)."""

    def default(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return o.item()
        raise TypeError(f"not JSON serializable: {type(o).__name__}")

    Path(path).write_text(json.dumps(data, indent=2, default=default) + "\n")
