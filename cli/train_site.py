"""``olsf train site``: a site's own model from its order history (olsf.training.site)."""

from __future__ import annotations

import hashlib
import shlex
from pathlib import Path

from olsf.cli.options import DefaultsHelp, UsageError, add_options, from_options
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.simulator.domain import SYSTEMS


def add_parser(train_sub) -> None:
    from olsf.training.site import SiteConfig

    p = train_sub.add_parser(
        "site",
        help="a site's own model from its order history: split, fit a generator, adapt the generalist, "
        "tune C-SGH on the site, evaluate both on the held-out fifth, write the channel NAME",
        formatter_class=DefaultsHelp,
    )
    p.add_argument("--name", required=True, help="the channel to write (served as bq-order@NAME, csgh@NAME)")
    p.add_argument("--instance", default=None, help="an instance file (olsf-instance/1) as the history")
    p.add_argument("--orders", default=None, help="or a WMS export: order_id,sku,qty[,arrival_s|arrival][,priority]")
    p.add_argument(
        "--stock",
        default=None,
        help="with --orders: tote_id,sku,qty[,bay,aisle,level] (default: made to cover the demand)",
    )
    p.add_argument("--system", choices=SYSTEMS, default=None, help="robot system (with --orders: required)")
    p.add_argument("--robots", type=int, default=None, help="with --orders: the fleet size")
    p.add_argument("--stations", type=int, default=None, help="with --orders: the workstations")
    p.add_argument("--layout", default="auto", help="with --orders: auto or BAYSxAISLES")
    p.add_argument("--store", default=str(DEFAULT_STORE), help="model store to write the channel to")
    p.add_argument("--out", default="runs/site", help="working folder: expert data, checkpoints, verdict")
    add_options(p, SiteConfig, skip=("name",))
    p.set_defaults(func=cmd_train_site)


def _history(args):
    """The history as an instance, and where it came from (files and their sha256)."""
    from olsf.simulator import instance_io

    if (args.instance is None) == (args.orders is None):
        raise UsageError("give the history as --instance FILE or as --orders CSV (with --robots, --stations)")
    files = [f for f in (args.instance, args.orders, args.stock) if f is not None]
    for f in files:
        if not Path(f).is_file():
            raise UsageError(f"{f}: no such file")
    source = {Path(f).name: hashlib.sha256(Path(f).read_bytes()).hexdigest() for f in files}
    if args.instance is not None:
        for flag in ("stock", "robots", "stations"):
            if getattr(args, flag) is not None:
                raise UsageError(f"--{flag} goes with --orders")
        inst = instance_io.read(args.instance)
        if args.system is not None and args.system != inst.system:
            raise UsageError(f"--system {args.system}: the instance file is a {inst.system!r} site")
        return inst, source
    if args.system is None or args.robots is None or args.stations is None:
        raise UsageError("--orders needs --system, --robots and --stations")
    return site_from_orders(args, name=args.name), source


def site_from_orders(args, *, name: str, profile: str = "default"):
    """The site of ``--orders`` (``--stock``, ``--robots``, ``--stations``, ``--layout``,
    ``--seed``), a problem in its files a :class:`UsageError` naming file, line and column."""
    from olsf.simulator.site_import import SiteDataError, build_site

    try:
        return build_site(
            args.orders,
            system=args.system,
            robots=args.robots,
            stations=args.stations,
            stock_csv=args.stock,
            layout=args.layout,
            profile=profile,
            seed=args.seed,
            name=name,
        )
    except (SiteDataError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def cmd_train_site(args) -> int:
    try:
        from olsf.training.site import SiteConfig, SiteHistoryError, thin_training, train_site, verdict_table
    except ImportError as exc:
        raise UsageError(
            f"olsf train site needs the train and solve extras (pip install '.[train,solve]'): {exc}"
        ) from None
    for name in ("expert_instances", "epochs", "tune_shifts", "replicates", "threads"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    if args.lr <= 0 or args.expert_time_limit_s <= 0:
        raise UsageError("--lr and --expert-time-limit-s must be > 0")
    instance, source = _history(args)
    cfg = from_options(SiteConfig, args, name=args.name)
    command = "olsf " + " ".join(shlex.quote(a) for a in args.argv)
    try:
        verdict = train_site(instance, cfg, store=args.store, out=args.out, command=command, source=source)
    except SiteHistoryError as exc:
        raise UsageError(str(exc)) from None
    print(
        f"\nsite {args.name} ({instance.system}), {verdict['held_out_orders']} held-out orders, "
        f"{cfg.replicates} copies:\n"
    )
    print(verdict_table(verdict["rows"], verdict["against"]))
    warning = thin_training(verdict, cfg.proven_only)
    if warning is not None:
        print(f"\n{warning}")
    print(
        f"\nchannel {args.name!r} written to {args.store} (version {verdict['version']}); "
        f"serve it with --policy bq-order@{args.name}; verdict in {args.out}/{args.name}/"
    )
    return 0
