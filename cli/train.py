"""``olsf train imitate|site|mappo|ippo``: the stage heads trained, their options made from the trainers' configs."""

from __future__ import annotations

import argparse
from pathlib import Path

from olsf.cli import train_site
from olsf.cli.common import command_line
from olsf.cli.options import DefaultsHelp, UsageError, add_options, from_options
from olsf.policies.learned.model_store import DEFAULT_STORE, ModelStoreError
from olsf.simulator.domain import SYSTEMS
from olsf.stages.spec import STAGE_NAMES

#: the trainers, what each does (``olsf train --help``), and the extras each needs
TRAINERS = {
    "imitate": ("imitation-learn one stage's policy head and export it to the model store", "train,solve"),
    "site": ("a site's own model from its order history (olsf train site --help)", "train,solve"),
    "mappo": ("fine-tune the stage heads together by PPO with a centralized GRU critic (MAPPO)", "train,env"),
    "ippo": ("the ablation: the same with one local critic per agent (IPPO)", "train,env"),
}


def add_parser(sub: argparse._SubParsersAction, *, trainers: bool = True) -> None:
    """``olsf train KIND``. The trainers' options are their config dataclasses' fields (one
    default and one help each, so a default changes in one place); a trainer whose extras
    are not installed still parses, and says which extra it needs. ``trainers=False``: the
    command alone, for a command line that is not ``olsf train`` (the configs' modules import
    torch and the env: seconds that ``olsf serve`` should not wait)."""
    p = sub.add_parser("train", help="train policies (imitate: a BQ-NCO head from expert data)")
    if not trainers:
        return
    train_sub = p.add_subparsers(dest="train_command", required=True, metavar="KIND")
    for kind, add in (("imitate", _add_imitate), ("site", train_site.add_parser), ("mappo", _add_coordination)):
        try:
            add(train_sub)
        except ImportError as exc:
            for name in ("mappo", "ippo") if kind == "mappo" else (kind,):
                _needs_extra(train_sub, name, exc)


def _add_imitate(train_sub: argparse._SubParsersAction) -> None:
    from olsf.training.imitation.train import TrainConfig

    p = train_sub.add_parser("imitate", help=TRAINERS["imitate"][0], formatter_class=DefaultsHelp)
    p.add_argument("--stage", choices=STAGE_NAMES, required=True, help="decision stage")
    p.add_argument("--system", choices=SYSTEMS, required=True, help="robot system")
    add_options(p, TrainConfig)
    p.add_argument("--store", default=str(DEFAULT_STORE), help="model store")
    p.add_argument("--version", default=None, help="version name (default: the next integer)")
    p.add_argument(
        "--channel",
        default="current",
        help="the channel pointed at the new head (default current, what bq serves; another name "
        "leaves current as it is: bq@NAME, mappo@NAME)",
    )
    p.add_argument("--checkpoints", default="runs/train", help="checkpoint folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train_imitate)


def _add_coordination(train_sub: argparse._SubParsersAction) -> None:
    from olsf.training.mappo.train import TRAINERS as COORDINATION
    from olsf.training.mappo.train import CoordinationConfig

    for trainer in COORDINATION:
        p = train_sub.add_parser(trainer, help=TRAINERS[trainer][0], formatter_class=DefaultsHelp)
        p.add_argument("--system", choices=SYSTEMS, required=True, help="robot system")
        add_options(p, CoordinationConfig, skip=("trainer",))
        p.add_argument("--resume", action="store_true", help="go on from the checkpoint in --out")
        p.add_argument("--out", default="runs/coordination", help="checkpoints and curves")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.set_defaults(func=cmd_train_coordination)


def _needs_extra(train_sub: argparse._SubParsersAction, name: str, exc: ImportError) -> None:
    """``olsf train NAME`` without its extras: any options, and a message naming them (exit 2)."""
    what, extras = TRAINERS[name]
    # "+" marks its options, so that "--system hai" and the rest are all taken as the one list
    p = train_sub.add_parser(name, help=f"{what} (needs the {extras} extras)", prefix_chars="+")
    p.add_argument("options", nargs="*", help=argparse.SUPPRESS)

    def refuse(args: argparse.Namespace) -> int:
        raise UsageError(f"olsf train {name} needs the {extras} extras (pip install '.[{extras}]'): {exc}")

    p.set_defaults(func=refuse)


def cmd_train_imitate(args: argparse.Namespace) -> int:
    try:
        from olsf.training.imitation.train import TrainConfig, train
    except ImportError as exc:
        raise UsageError(f"olsf train needs the train extra (pip install '.[train]'): {exc}") from None
    for name in ("epochs", "batch", "threads"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be >= 1")
    if args.lr <= 0 or args.coupling < 0 or args.max_minutes <= 0 or (args.k is not None and args.k < 1):
        raise UsageError("--lr and --max-minutes must be > 0, --coupling >= 0, --k >= 1")
    from olsf.training.imitation.train import DATA, expert_source

    try:
        source = expert_source(args.stage, args.source)
    except ValueError as exc:
        raise UsageError(f"--source: {exc}") from None
    data = args.data or DATA[source]
    first = f"{args.system}/{args.stage}/" + ("train.npz" if source == "online" else "train.jsonl.gz")
    if not (Path(data) / first).is_file():
        make = "olsf expert --online" if source == "online" else "olsf expert"
        raise UsageError(f"--data: no {first} under {data} (the {args.stage} head learns from `{make}`)")
    from olsf.policies.learned.model_store import ModelStoreError, check_channel

    try:
        check_channel(args.channel)
    except ModelStoreError as exc:
        raise UsageError(f"--channel: {exc}") from None
    cfg = from_options(TrainConfig, args, data=data)
    command = command_line(args)
    out = train(
        cfg,
        store=args.store,
        checkpoints=args.checkpoints,
        version=args.version,
        progress=not args.quiet,
        command=command,
        channel=args.channel,
    )
    val, replay = out["metrics"]["val"], out["replay"]
    print(
        f"{args.system}/{args.stage}: {out['samples']['train']} training samples "
        f"({replay['forced']} forced steps skipped, {replay['cut_by_k']} cut by k), "
        f"{out['epochs_run']} epochs in {out['train_minutes']} min, best epoch {out['best_epoch']}"
    )
    print(f"validation: accuracy {val['accuracy']:.4f}, cross-entropy {val['ce']:.4f}, coupling {val['coupling']:.4f}")
    if out["warm_start_val"] is not None:
        start = out["warm_start_val"]
        print(
            f"the warm start ({args.init_channel}) before: accuracy {start['accuracy']:.4f}, "
            f"cross-entropy {start['ce']:.4f}"
        )
    print(f"model written to {out['folder']} (now {args.channel})")
    return 0


def cmd_train_coordination(args: argparse.Namespace) -> int:
    try:
        from olsf.policies.csgh_params import tuned_on
        from olsf.training.mappo.train import CoordinationConfig, train
    except ImportError as exc:
        raise UsageError(f"olsf train {args.train_command} needs the train and env extras: {exc}") from None
    try:
        cfg = from_options(CoordinationConfig, args, trainer=args.train_command)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.max_minutes <= 0 or args.lr_actor <= 0 or args.kl_imitation < 0:
        raise UsageError("--max-minutes and --lr-actor must be > 0, --kl-imitation >= 0")
    command = command_line(args)
    try:
        out = train(cfg, out=args.out, resume=args.resume, progress=not args.quiet, command=command)
    except ModelStoreError as exc:
        raise UsageError(f"the warm start needs the imitation-learned heads: {exc}") from None
    print(
        f"{args.train_command} {args.system}: {out['iterations']} iterations in {out['minutes']} min; "
        f"best at iteration {out['best_iteration']}, validation tote moves {out['val_ratio_to_csgh']:.4f} x "
        f"{tuned_on(cfg.profile)[0]}'s"
        + (
            f" (the warm start: {out['val_ratio_to_csgh_warm_start']:.4f})"
            if out.get("val_ratio_to_csgh_warm_start") is not None
            else ""
        )
    )
    channel = cfg.channel or cfg.trainer
    print(f"curves and checkpoint in {out['folder']}; models under the {channel!r} channel of {args.store}")
    return 0
