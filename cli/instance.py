"""``olsf instance``: an instance of the paper's sets, or a site's from its WMS files, written as JSON."""

from __future__ import annotations

import argparse

from olsf.cli import train_site
from olsf.cli.common import add_profile, member
from olsf.cli.options import UsageError
from olsf.policies.registry import make_policy
from olsf.simulator import instance_io, instances, profiles
from olsf.simulator.domain import SYSTEMS, Instance
from olsf.simulator.profiles import OrderProfile


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "instance", help="generate an instance of the paper's sets, or build one from a WMS's order CSV; write JSON"
    )
    p.add_argument("name", nargs="?", default=None, help="instance set: S-1..S-9 or L-1..L-15 (or --orders)")
    p.add_argument(
        "--orders", default=None, help="a WMS's order lines: order_id,sku,qty[,arrival_s|arrival][,priority]"
    )
    p.add_argument("--stock", default=None, help="with --orders: tote_id,sku,qty[,bay,aisle,level] (default: made)")
    p.add_argument("--robots", type=int, default=None, help="with --orders: the fleet size")
    p.add_argument("--stations", type=int, default=None, help="with --orders: the workstations")
    p.add_argument("--layout", default="auto", help="with --orders: auto (sized to the totes) or BAYSxAISLES")
    p.add_argument("--site-name", default="site", help="with --orders: the instance's name (default site)")
    p.add_argument("--system", choices=SYSTEMS, default="hai", help="robot system (default hai)")
    p.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    add_profile(p)
    p.add_argument("--out", required=True, help="output JSON file")
    p.add_argument(
        "--describe",
        action="store_true",
        help="also print the profile's parameters, the instance's measured figures (mean lines, SKU "
        "concentration, ...) and R3's tote moves per order (runs one R3 episode)",
    )
    p.set_defaults(func=cmd_instance)


def cmd_instance(args: argparse.Namespace) -> int:
    if args.orders is not None:
        inst = _site(args)
    else:
        if args.name is None:
            raise UsageError("give an instance set (L-3) or --orders orders.csv")
        for flag in ("stock", "robots", "stations"):
            if getattr(args, flag) is not None:
                raise UsageError(f"--{flag} goes with --orders")
        inst = instances.generate(args.name, args.system, args.seed, member(args))
    instance_io.write(inst, args.out)
    print(
        f"wrote {args.out}: {inst.name} {inst.system} seed {inst.seed}: "
        f"{len(inst.skus)} SKUs, {len(inst.orders)} orders, "
        f"{len(inst.robots)} robots, {len(inst.layout.stations)} stations, {len(inst.totes)} totes"
    )
    if args.describe:
        _describe(inst, None if args.orders is not None else profiles.profile_named(member(args)))
    return 0


def _site(args: argparse.Namespace) -> Instance:
    """``olsf instance --orders ...``: a user's site from its WMS files (simulator/site_import.py)."""
    if args.name is not None:
        raise UsageError(f"give an instance set ({args.name}) or --orders, not both")
    if args.robots is None or args.stations is None:
        raise UsageError("--orders needs --robots N and --stations M")
    return train_site.site_from_orders(args, name=args.site_name, profile=member(args))


def _describe(inst: Instance, profile: OrderProfile | None) -> None:
    """The drawn profile's parameters, the instance's measured figures and R³'s tote moves per order."""
    from olsf.simulator.instance_stats import measure
    from olsf.simulator.simulation import Simulation

    if profile is not None:
        print(f"profile {profile.name} (version {profile.version}):")
        for key, value in profile.describe().items():
            if key not in ("name", "version"):
                print(f"  {key:22s} {value}")
    print("measured:")
    for key, value in measure(inst).items():
        print(f"  {key:22s} {value}")
    summary = Simulation(inst, make_policy("r3"), seed=inst.seed).run()
    print(f"  {'r3_tote_moves_per_order':22s} {summary.z_final / max(len(inst.orders), 1):.3f}")
