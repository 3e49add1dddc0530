"""Command-line options made from a config dataclass: one source for a default and its help.

Each field with a default becomes ``--field-name`` with the field's type and default, and
its help is the docstring written under the field (the convention of CleanRL's ``Args``);
the command's formatter appends the default. ``X | None`` fields take an ``X``; a
``bool`` is a ``--flag`` / ``--no-flag`` pair; a ``tuple[str, ...]`` is one string of items
split at the field's ``metadata["sep"]`` (default ``,``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import textwrap
import types
import typing
from collections.abc import Callable
from typing import Any


class UsageError(ValueError):
    """Bad options or input: ``olsf`` prints the message and exits 2."""


class DefaultsHelp(argparse.HelpFormatter):
    """Each option's help with its default, ``(default 30)``: the house style, for the options
    made here (an option without a default, or a required one, says none)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        unset = action.default is None or action.default is False or action.default == argparse.SUPPRESS
        if action.required or unset or "%(default)" in text:
            return text
        return f"{text} (default %(default)s)"


def field_docs(cls: type) -> dict[str, str]:
    """field name -> the string literal written right after it in the class body."""
    definition = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0]
    assert isinstance(definition, ast.ClassDef), cls
    body = definition.body
    docs = {}
    for node, after in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def _scalar(hint: Any) -> Any:
    """``int | None`` -> ``int``; any other hint as it is."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        [inner] = [a for a in typing.get_args(hint) if a is not type(None)]
        return inner
    return hint


def _items(sep: str) -> Callable[[str], tuple[str, ...]]:
    def parse(text: str) -> tuple[str, ...]:
        return tuple(part.strip() for part in text.split(sep) if part.strip())

    return parse


def add_options(parser: argparse.ArgumentParser, cls: type, *, skip: tuple[str, ...] = ()) -> None:
    """``--name`` for every field of ``cls`` not in ``skip`` that has a default."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or f.default is dataclasses.MISSING:
            continue
        flag, text = "--" + f.name.replace("_", "-"), docs.get(f.name, "").replace("%", "%%")
        kind = _scalar(hints[f.name])
        if isinstance(f.default, bool):  # --flag / --no-flag
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, help=text)
        elif typing.get_origin(kind) is tuple:  # a string default goes through ``type`` as typed
            sep = f.metadata.get("sep", ",")
            parser.add_argument(flag, type=_items(sep), default=sep.join(f.default), help=text)
        else:
            parser.add_argument(flag, type=kind, default=f.default, help=text)


def from_options(cls: type, args: argparse.Namespace, **given: Any) -> Any:
    """``cls`` from the parsed options (and ``given`` for the fields without one)."""
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}
    return cls(**{**values, **given})
