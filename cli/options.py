"""Command-line options made from a config dataclass: one source for a default and its help.

Each field becomes ``--field-name`` with the field's type and default, and its help is the
docstring written under the field (the convention of CleanRL's ``Args``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import textwrap


class UsageError(ValueError):
    """Bad options or input: ``olsf`` prints the message and exits 2."""


def field_docs(cls) -> dict[str, str]:
    """field name -> the string literal written right after it in the class body."""
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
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


def add_options(parser: argparse.ArgumentParser, cls, *, skip: tuple[str, ...] = ()) -> None:
    """``--name`` for every field of ``cls`` not in ``skip`` that has a default."""
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or f.default is dataclasses.MISSING:
            continue
        flag, text = "--" + f.name.replace("_", "-"), docs.get(f.name, "").replace("%", "%%")
        if isinstance(f.default, bool):  # --flag / --no-flag
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, help=text)
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default, help=text)


def from_options(cls, args: argparse.Namespace, **given):
    """``cls`` from the parsed options (and ``given`` for the fields without one)."""
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}
    return cls(**{**values, **given})
