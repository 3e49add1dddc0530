"""``olsf models``: the heads in the model store, channel by channel, and which teacher each had."""

from __future__ import annotations

import argparse
from pathlib import Path

from olsf.cli.options import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("models", help="list the model store's heads by channel, with the teacher each had")
    p.add_argument("--system", choices=("hai", "exotec"), default=None, help="one robot system (default: both)")
    p.add_argument("--channel", default=None, help="one channel, e.g. current, family, mappo or a site's name")
    p.add_argument("--store", default=None, help="the model store (default: the installed one, or OLSF_MODEL_STORE)")
    p.set_defaults(func=cmd_models)


def cmd_models(args: argparse.Namespace) -> int:
    """One row a (system, channel, stage): the version the channel names, its teacher and its
    validation figure (policies/learned/provenance.py reads them from the manifest)."""
    from olsf.policies.learned import model_store
    from olsf.policies.learned.provenance import teacher, validation
    from olsf.stages.spec import STAGE_NAMES

    store = Path(args.store) if args.store else model_store.DEFAULT_STORE
    if not store.is_dir():
        raise UsageError(f"--store: {store} is not a folder")
    if args.channel is not None:
        model_store.check_channel(args.channel)
    rows = []
    for system in (args.system,) if args.system else ("hai", "exotec"):
        for stage in STAGE_NAMES:
            for channel in model_store.channels(store, system, stage):
                if args.channel in (None, channel):
                    manifest = model_store.manifest_of(store, system, stage, channel)
                    rows.append((system, channel, STAGE_NAMES.index(stage), stage, manifest))
    if not rows:
        missing = f"--channel: no channel {args.channel!r} in {store}" if args.channel else f"{store}: no models"
        raise UsageError(missing)
    print("| system | channel | stage | version | teacher | validation |")
    print("|---|---|---|---|---|---|")
    for system, channel, _, stage, manifest in sorted(rows, key=lambda r: r[:3]):
        cells = (system, channel, stage, manifest["version"], teacher(manifest), validation(manifest))
        print("| " + " | ".join(str(c) for c in cells) + " |")
    return 0
