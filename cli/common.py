"""What several ``olsf`` commands share: exit codes, the one ``--profile`` option, comma lists, the command line."""

from __future__ import annotations

import argparse
import shlex
from typing import Any, TypeVar, overload

from olsf.cli.options import UsageError
from olsf.policies.learned import model_store
from olsf.policies.registry import ON_CHANNELS, check_name
from olsf.simulator import profiles

BAD_INPUT = 2
RUN_FAILED = 1

PROFILE_HELP = (
    "order profile of the generated instances: default (every existing table), paper (calibrated to the paper's "
    "R3 figures), family:SEED (one member of the profile family), holdout:SEED (the held-out corner: never "
    "trained or tuned on); family or holdout alone: one member per instance seed; docs/simulator.md"
)


def add_profile(parser: argparse.ArgumentParser, *, trainable: bool = False) -> None:
    """The one ``--profile`` option (default ``default``); ``trainable``: a command that makes
    training data, which refuses the held-out corner (checked by :func:`profile`)."""
    text = PROFILE_HELP + ("; not holdout: this makes training data" if trainable else "")
    parser.add_argument("--profile", default="default", help=text)
    parser.set_defaults(profile_trainable=trainable)


def profile(args: argparse.Namespace) -> str:
    """``--profile``, checked: a profile name, or family / holdout alone (holdout refused for training data)."""
    try:
        if getattr(args, "profile_trainable", False):
            return profiles.check_trainable(args.profile)
        return profiles.check_spec(args.profile)
    except ValueError as exc:
        raise UsageError(f"--profile: {exc}") from None


def member(args: argparse.Namespace) -> str:
    """``--profile`` for one instance of ``--seed``: family / holdout alone draw the seed's member."""
    return profiles.member_for(profile(args), args.seed)


_Known = TypeVar("_Known", bound=str)


@overload
def csv_items(text: str, known: tuple[_Known, ...], what: str) -> list[_Known]: ...
@overload
def csv_items(text: str, known: None, what: str) -> list[str]: ...


def csv_items(text: str, known: tuple[str, ...] | None, what: str) -> list[Any]:  # the items, each checked in known
    """A comma list, each item in ``known`` (None: a policy name, by the registry's rule)."""
    items = [x.strip() for x in text.split(",") if x.strip()]
    for item in items:
        if known is None:
            check_name(item)  # a policy: the registry's rule, channels (bq-order@site) included
        elif item not in known:
            raise UsageError(f"unknown {what} {item!r}; known: {', '.join(known)}")
    if not items:
        raise UsageError(f"no {what} given")
    return items


def channel(args: argparse.Namespace) -> str | None:
    """``--channel``: a model-store channel for the learned policies (a site's own model)."""
    if args.channel is None:
        return None
    if args.policy not in ON_CHANNELS:
        raise UsageError(f"--channel goes with --policy {' or '.join(ON_CHANNELS)}, not {args.policy!r}")
    try:
        return model_store.check_channel(args.channel)
    except model_store.ModelStoreError as exc:
        raise UsageError(f"--channel: {exc}") from None


def command_line(args: argparse.Namespace) -> str:
    """The command as typed, recorded with what it writes."""
    return "olsf " + " ".join(shlex.quote(a) for a in args.argv)
