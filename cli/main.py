"""``olsf``: the one command-line entry point for every job.

Exit codes: 0 done, 2 bad input (a message naming the field or rule), 1 a run that could
not finish (for example a policy that stalls the warehouse). Never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

from olsf.cli import train_site
from olsf.cli.options import UsageError
from olsf.policies.learned import model_store
from olsf.policies.learned.model_store import DEFAULT_STORE, ModelStoreError
from olsf.policies.registry import ON_CHANNELS, REGISTRY, UnknownPolicy, check_name, make_policy
from olsf.simulator import instance_io, instances, profiles
from olsf.simulator.domain import SYSTEMS
from olsf.simulator.feasibility import InfeasibleDecision
from olsf.simulator.seeds import EVALUATION, TRAINING, VALIDATION
from olsf.simulator.simulation import Stall
from olsf.stages.spec import STAGE_NAMES, STATIC_STAGE_NAMES

BAD_INPUT = 2
RUN_FAILED = 1


def _csv(text: str, known, what: str) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    for item in items:
        if known is None:
            check_name(item)  # a policy: the registry's rule, channels (bq-order@site) included
        elif item not in known:
            raise UsageError(f"unknown {what} {item!r}; known: {', '.join(known)}")
    if not items:
        raise UsageError(f"no {what} given")
    return items


def _site(args):
    """``olsf instance --orders ...``: a user's site from its WMS files (simulator/site_import.py)."""
    if args.name is not None:
        raise UsageError(f"give an instance set ({args.name}) or --orders, not both")
    if args.robots is None or args.stations is None:
        raise UsageError("--orders needs --robots N and --stations M")
    return train_site.site_from_orders(args, name=args.site_name, profile=_member(args))


PROFILE_HELP = (
    "order profile of the generated instances: default (every existing table), paper (calibrated to the paper's "
    "R3 figures), family:SEED (one member of the profile family), holdout:SEED (the held-out corner: never "
    "trained or tuned on); docs/simulator.md"
)


def _member(args) -> str:
    """``--profile`` for one instance of ``--seed``: family / holdout alone draw the seed's member."""
    return profiles.member_for(_profile(args.profile), args.seed)


def _profile(name: str) -> str:
    try:
        return profiles.check_spec(name)
    except ValueError as exc:
        raise UsageError(f"--profile: {exc}") from None


def cmd_instance(args) -> int:
    if args.orders is not None:
        inst = _site(args)
    else:
        if args.name is None:
            raise UsageError("give an instance set (L-3) or --orders orders.csv")
        for flag in ("stock", "robots", "stations"):
            if getattr(args, flag) is not None:
                raise UsageError(f"--{flag} goes with --orders")
        inst = instances.generate(args.name, args.system, args.seed, _member(args))
    instance_io.write(inst, args.out)
    print(
        f"wrote {args.out}: {inst.name} {inst.system} seed {inst.seed}: "
        f"{len(inst.skus)} SKUs, {len(inst.orders)} orders, "
        f"{len(inst.robots)} robots, {len(inst.layout.stations)} stations, {len(inst.totes)} totes"
    )
    if args.describe:
        _describe(inst, None if args.orders is not None else profiles.profile_named(_member(args)))
    return 0


def _describe(inst, profile) -> None:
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
    print(f"  {'r3_tote_moves_per_order':22s} {summary['z_final'] / max(len(inst.orders), 1):.3f}")


def _channel(args) -> str | None:
    """``--channel``: a model-store channel for the learned policies (a site's own model)."""
    if args.channel is None:
        return None
    if args.policy not in ON_CHANNELS:
        raise UsageError(f"--channel goes with --policy {' or '.join(ON_CHANNELS)}, not {args.policy!r}")
    try:
        return model_store.check_channel(args.channel)
    except model_store.ModelStoreError as exc:
        raise UsageError(f"--channel: {exc}") from None


def cmd_simulate(args) -> int:
    from olsf.cli.episode import load_instance, simulate

    if args.policy == "remote":
        return _simulate_remote(args)
    if args.url is not None:
        raise UsageError("--url goes with --policy remote")
    check_name(args.policy)
    inst = load_instance(args.instance, system=args.system, seed=args.seed, profile=_member(args))
    if args.time_limit is not None and args.time_limit <= 0:
        raise UsageError("--time-limit must be > 0 seconds")
    summary = simulate(
        inst,
        args.policy,
        seed=args.seed,
        trace_path=args.trace,
        time_limit_s=args.time_limit,
        progress=args.progress,
        channel=_channel(args),
    )
    return _print_summary(summary, args)


def _simulate_remote(args) -> int:
    """The simulator as the WMS of a running decision service (docs/service.md)."""
    from olsf.cli.episode import load_instance

    if not args.url:
        raise UsageError("--policy remote needs --url http://HOST:PORT (REST) or grpc://HOST:PORT (gRPC)")
    try:
        from olsf.service.remote import RemoteError, connect, simulate_remote
    except ImportError as exc:
        raise UsageError(f"--policy remote needs the serve extra (pip install '.[serve]'): {exc}") from None
    try:
        connect(args.url).close()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    inst = load_instance(args.instance, system=args.system, seed=args.seed, profile=_member(args))
    api_key = os.environ.get("OLSF_API_KEY") or None
    try:
        summary = simulate_remote(
            inst, args.url, seed=args.seed, warehouse_id=args.warehouse, api_key=api_key, trace_path=args.trace
        )
    except RemoteError as exc:
        print(f"olsf: the service failed: {exc}", file=sys.stderr)
        return RUN_FAILED
    return _print_summary(summary, args)


def _print_summary(summary: dict, args) -> int:
    if args.json:
        print(json.dumps(summary))
    else:
        width = max(map(len, summary))
        for key, value in summary.items():
            print(f"{key:<{width}}  {value}")
        if args.trace:
            print(f"trace written to {args.trace}")
    return 0


def cmd_bench(args) -> int:
    from olsf.cli.sweep import Job, run_bench, trace_path, write_outputs

    names = instances.expand_names(args.instances)
    systems = _csv(args.systems, SYSTEMS, "system")
    policies = _csv(args.policies, None, "policy")
    if args.seeds < 1:
        raise UsageError("--seeds must be >= 1")
    seeds = range(args.seed_base, args.seed_base + args.seeds)
    if args.time_limit is not None and args.time_limit <= 0:
        raise UsageError("--time-limit must be > 0 seconds")
    if args.reference is not None and args.reference not in policies:
        raise UsageError(f"--reference {args.reference!r} is not among --policies ({', '.join(policies)})")
    reference = args.reference or ("csgh" if "csgh" in policies else policies[-1])
    profile = _profile(args.profile)
    out = Path(args.out)
    if args.replays and args.ray_address not in (None, "local"):
        raise UsageError("--replays writes traces where the runs are: use it with no --ray-address or 'local'")
    if args.replays:  # the first seed of every set traced, for the replay pages
        (out / "traces").mkdir(parents=True, exist_ok=True)

    def trace(s, n, p, seed):
        return str(trace_path(out, s, n, p)) if args.replays and seed == seeds[0] else None

    jobs = [
        Job(n, s, p, seed, args.time_limit, profile, trace(s, n, p, seed))
        for s in systems
        for n in names
        for seed in seeds
        for p in policies
    ]
    workers = args.workers or os.cpu_count() or 1
    rows = run_bench(jobs, workers=workers, progress=not args.quiet, ray_address=args.ray_address)
    command = "olsf " + " ".join(shlex.quote(a) for a in args.argv)
    table = write_outputs(rows, out, names, systems, policies, command, reference)
    print(table.read_text())
    print(f"results in {args.out}/ (results.csv, table.md)")
    return 0


def cmd_view(args) -> int:
    """A self-contained HTML replay of one trace, or of two side by side (viewer/replay.py)."""
    from olsf.viewer.replay import TraceError, write_replay

    try:
        out = write_replay(args.traces, args.out)
    except TraceError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {out}: open it in a browser (no network needed)")
    return 0


def cmd_solve(args) -> int:
    from olsf.cli.episode import load_instance
    from olsf.stages.solve import solve, stage_input

    if args.time_limit <= 0:
        raise UsageError("--time-limit must be > 0 seconds")
    if args.beam < 1:
        raise UsageError("--beam must be >= 1")
    inst = load_instance(args.instance, system=args.system, seed=args.seed)
    if args.method == "bq":
        from olsf.policies.learned.stage_solve import solve_bq  # needs onnxruntime and a trained head

        result = solve_bq(
            args.stage, stage_input(inst, args.stage), system=inst.system, store=args.store, beam=args.beam
        )
    else:
        result = solve(inst, args.stage, args.method, args.time_limit)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        gap = f"{100 * result.gap:.2f}%" if result.gap is not None else "-"
        print(
            f"{args.stage} stage, {args.method}: {result.status}  objective {result.objective}"
            f"  bound {result.bound}  gap {gap}  {result.solve_s:.3f} s"
        )
        if result.reason:
            print(f"  {result.reason}")
    return 0 if result.status != "INFEASIBLE" else RUN_FAILED


def cmd_serve(args) -> int:
    """The decision service: REST and gRPC from one process, settings from OLSF_* (docs/service.md)."""
    try:
        from pydantic import ValidationError

        from olsf.service.errors import ServiceError
        from olsf.service.server import PolicyUnavailable, serve, supervise
        from olsf.service.settings import Settings
    except ImportError as exc:
        raise UsageError(f"olsf serve needs the serve extra (pip install '.[serve]'): {exc}") from None
    overrides = {
        k: v
        for k, v in {
            "host": args.host,
            "port": args.port,
            "grpc_port": args.grpc_port,
            "policy": args.policy,
            "redis_url": args.redis_url,
            "workers": args.workers,
        }.items()
        if v is not None
    }
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "settings"
        raise UsageError(f"{where}: {first['msg']}") from None
    try:
        if settings.workers > 1 and args.worker_index is None:
            return supervise(settings)
        serve(settings, worker=args.worker_index, rest_fd=args.rest_fd)
    except ServiceError as exc:  # the store cannot be reached, say
        print(f"olsf: the service cannot start: {exc.message}", file=sys.stderr)
        return RUN_FAILED
    except (OSError, PolicyUnavailable) as exc:  # a port taken, models missing
        print(f"olsf: the service cannot start: {exc}", file=sys.stderr)
        return RUN_FAILED
    return 0


def cmd_train_imitate(args) -> int:
    try:
        from olsf.training.imitation.train import TrainConfig, train
    except ImportError as exc:
        raise UsageError(f"olsf train needs the train extra (pip install '.[train]'): {exc}") from None
    for name in ("epochs", "batch", "threads"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be >= 1")
    if args.lr <= 0 or args.coupling < 0 or args.max_minutes <= 0 or (args.k is not None and args.k < 1):
        raise UsageError("--lr and --max-minutes must be > 0, --coupling >= 0, --k >= 1")
    from olsf.features.spec import features_of
    from olsf.training.imitation.train import DATA

    source = features_of(args.stage).expert
    data = args.data or DATA[source]
    first = f"{args.system}/{args.stage}/" + ("train.npz" if source == "online" else "train.jsonl.gz")
    if not (Path(data) / first).is_file():
        make = "olsf expert --online" if source == "online" else "olsf expert"
        raise UsageError(f"--data: no {first} under {data} (the {args.stage} head learns from `{make}`)")
    cfg = TrainConfig(
        args.stage,
        args.system,
        data=data,
        epochs=args.epochs,
        batch=args.batch,
        lr=args.lr,
        coupling=args.coupling,
        k=args.k,
        seed=args.seed,
        threads=args.threads,
        max_minutes=args.max_minutes,
        limit=args.limit,
        init_channel=args.init_channel,
        proven_only=args.proven_only,
    )
    command = "olsf " + " ".join(shlex.quote(a) for a in args.argv)
    out = train(
        cfg,
        store=args.store,
        checkpoints=args.checkpoints,
        version=args.version,
        progress=not args.quiet,
        command=command,
    )
    val, replay = out["metrics"]["val"], out["replay"]
    print(
        f"{args.system}/{args.stage}: {out['samples']['train']} training samples "
        f"({replay['forced']} forced steps skipped, {replay['cut_by_k']} cut by k), "
        f"{out['epochs_run']} epochs in {out['train_minutes']} min, best epoch {out['best_epoch']}"
    )
    print(f"validation: accuracy {val['accuracy']:.4f}, cross-entropy {val['ce']:.4f}, coupling {val['coupling']:.4f}")
    print(f"model written to {out['folder']} (now current)")
    return 0


def cmd_train_coordination(args) -> int:
    try:
        from olsf.training.mappo.train import CoordinationConfig, train
    except ImportError as exc:
        raise UsageError(f"olsf train {args.train_command} needs the train and env extras: {exc}") from None
    try:
        cfg = CoordinationConfig(
            args.train_command,
            args.system,
            stages=tuple(part.strip() for part in args.stages.split(",") if part.strip()),
            curriculum=tuple(part.strip() for part in args.curriculum.split(";") if part.strip()),
            iterations=args.iterations,
            episodes=args.episodes,
            epochs=args.epochs,
            lr_actor=args.lr_actor,
            kl_imitation=args.kl_imitation,
            val_sets=args.val_sets,
            val_seeds=args.val_seeds,
            eval_every=args.eval_every,
            seed=args.seed,
            workers=args.workers,
            ray_address=args.ray_address,
            max_minutes=args.max_minutes,
            store=args.store,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.max_minutes <= 0 or args.lr_actor <= 0 or args.kl_imitation < 0:
        raise UsageError("--max-minutes and --lr-actor must be > 0, --kl-imitation >= 0")
    command = "olsf " + " ".join(shlex.quote(a) for a in args.argv)
    try:
        out = train(cfg, out=args.out, resume=args.resume, progress=not args.quiet, command=command)
    except ModelStoreError as exc:
        raise UsageError(f"the warm start needs the imitation-learned heads: {exc}") from None
    print(
        f"{args.train_command} {args.system}: {out['iterations']} iterations in {out['minutes']} min; "
        f"best at iteration {out['best_iteration']}, validation tote moves {out['val_ratio_to_csgh']:.4f} x C-SGH's"
        + (
            f" (the warm start: {out['val_ratio_to_csgh_warm_start']:.4f})"
            if out.get("val_ratio_to_csgh_warm_start") is not None
            else ""
        )
    )
    print(f"curves and checkpoint in {out['folder']}; models under the {args.train_command!r} channel of {args.store}")
    return 0


def cmd_expert(args) -> int:
    from olsf.training.expert import generate_experts

    if args.online:
        return cmd_expert_online(args)
    names = instances.expand_names(args.instances or "S-1..S-9")
    bad = [n for n in names if not n.startswith("S-")]
    if bad:
        raise UsageError(f"expert trajectories come from the small sets S-1..S-9, not {', '.join(bad)}")
    if args.per_instance is None:
        args.per_instance = 111
    if args.per_instance < 1 or args.time_limit <= 0:
        raise UsageError("--per-instance must be >= 1 and --time-limit > 0")
    val = args.per_instance // 3 if args.val_per_instance is None else args.val_per_instance
    stages = tuple(filter(None, (s.strip() for s in args.stages.split(","))))
    unknown = [s for s in stages if s not in STATIC_STAGE_NAMES]
    if unknown or not stages:
        raise UsageError(f"--stages {args.stages!r}: known stages {', '.join(STATIC_STAGE_NAMES)}")
    try:
        profiles.check_trainable(args.profile)
    except ValueError as exc:
        raise UsageError(f"--profile: {exc}") from None
    manifest = generate_experts(
        names,
        args.system,
        args.per_instance,
        val,
        Path(args.out or "runs/expert"),
        workers=args.workers or os.cpu_count() or 1,
        time_limit_s=args.time_limit,
        profile=args.profile,
        stages=stages,
    )
    for stage, splits in manifest["counts"].items():
        for split, c in splits.items():
            print(
                f"{args.system} {stage:5s} {split:5s}: {c['instances']} instances, {c['steps']} steps,"
                f" status {c['status']}"
            )
    print(f"written to {args.out or 'runs/expert'}/{args.system}/ (manifest.json)")
    return 0


def cmd_expert_online(args) -> int:
    from olsf.training.imitation.online import generate_online

    names = instances.expand_names(args.instances or "L-1..L-8")
    per = 6 if args.per_instance is None else args.per_instance
    val = 2 if args.val_per_instance is None else args.val_per_instance
    if per < 1 or val < 1:
        raise UsageError("--per-instance and --val-per-instance must be >= 1")
    out = args.out or "runs/online"
    manifest = generate_online(
        args.system,
        names,
        TRAINING.take(per),
        VALIDATION.take(val),
        out,
        workers=args.workers or os.cpu_count() or 1,
        progress=not args.quiet,
        command="olsf " + " ".join(shlex.quote(a) for a in args.argv),
    )
    for stage, splits in manifest["counts"].items():
        for split, c in splits.items():
            print(f"{args.system} {stage:5s} {split:5s}: {c['samples']} samples of {c['steps']} choices")
    print(f"written to {out}/{args.system}/ (manifest.json)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="olsf", description="Order-fulfillment decisions for tote-handling robot warehouses."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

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
    p.add_argument(
        "--profile",
        default="default",
        help=PROFILE_HELP,
    )
    p.add_argument("--out", required=True, help="output JSON file")
    p.add_argument(
        "--describe",
        action="store_true",
        help="also print the profile's parameters, the instance's measured figures (mean lines, SKU "
        "concentration, ...) and R3's tote moves per order (runs one R3 episode)",
    )
    p.set_defaults(func=cmd_instance)

    p = sub.add_parser("simulate", help="run one episode and print its summary")
    p.add_argument("instance", metavar="INSTANCE", help="instance set name (L-3) or instance JSON file")
    p.add_argument("--policy", default="csgh", help=f"policy: {', '.join(REGISTRY)}, remote (default csgh)")
    p.add_argument("--system", choices=SYSTEMS, default=None, help="robot system for a set name (default hai)")
    p.add_argument("--seed", type=int, default=0, help="instance generator seed for a set name, and the policy's seed")
    p.add_argument("--trace", metavar="FILE.jsonl", help="write the event trace (olsf-trace/1)")
    p.add_argument("--progress", action="store_true", help="a bar of orders done (long shifts: XL)")
    p.add_argument(
        "--profile",
        default="default",
        help=PROFILE_HELP,
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--channel",
        default=None,
        help="with --policy bq or bq-order: the model-store channel (default current; a site's own "
        "model: olsf train site --name NAME)",
    )
    p.add_argument(
        "--time-limit", type=float, default=None, help="solver seconds per stage and epoch (cpsat-rh; default 0.05)"
    )
    p.add_argument(
        "--url", default=None, help="with --policy remote: the decision service, http://HOST:PORT or grpc://HOST:PORT"
    )
    p.add_argument(
        "--warehouse",
        default=None,
        help="with --policy remote: the warehouse id to register (default sim-NAME-SYSTEM-SEED)",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("serve", help="run the decision service (REST and gRPC; settings from OLSF_* variables)")
    p.add_argument("--host", default=None, help="address to listen on (default 127.0.0.1; OLSF_HOST)")
    p.add_argument("--port", type=int, default=None, help="REST port (default 8080; OLSF_PORT)")
    p.add_argument("--grpc-port", type=int, default=None, help="gRPC port (default 50051; OLSF_GRPC_PORT)")
    p.add_argument(
        "--policy",
        default=None,
        help="bq-order (default: the best measured), csgh, bq, mappo, ippo, csgh-v1, g3, r3 (OLSF_POLICY)",
    )
    p.add_argument(
        "--redis-url", default=None, help="keep warehouses in Redis (OLSF_REDIS_URL); default: in this process only"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="service processes over one Redis, sharing the REST port; worker i serves gRPC on grpc-port + i "
        "(default 1; OLSF_WORKERS)",
    )
    p.add_argument("--worker-index", type=int, default=None, help=argparse.SUPPRESS)  # set by the supervisor
    p.add_argument("--rest-fd", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("view", help="replay a trace (or two side by side) as one self-contained HTML page")
    p.add_argument("traces", nargs="+", metavar="TRACE.jsonl", help="a trace of olsf simulate --trace; two to compare")
    p.add_argument("--out", default="replay.html", help="the HTML file to write (default replay.html)")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("solve", help="solve one decision stage of an instance, exactly or with a stage heuristic")
    p.add_argument("instance", metavar="INSTANCE", help="instance set name (S-3) or instance JSON file")
    p.add_argument("--stage", choices=STATIC_STAGE_NAMES, required=True, help="decision stage (docs/stages.md)")
    p.add_argument(
        "--method",
        choices=("exact", "r3", "g3", "csgh", "bq"),
        default="exact",
        help="method (default exact: CP-SAT; bq: the learned head of the stage)",
    )
    p.add_argument("--time-limit", type=float, default=10.0, help="seconds for the exact solver (default 10)")
    p.add_argument("--beam", type=int, default=1, help="with --method bq: beam width (default 1: greedy)")
    p.add_argument(
        "--store", default=str(DEFAULT_STORE), help="with --method bq: the model store (default model_store/)"
    )
    p.add_argument("--system", choices=SYSTEMS, default=None, help="robot system for a set name (default hai)")
    p.add_argument("--seed", type=int, default=0, help="instance generator seed for a set name")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser(
        "expert", help="expert construction sequences from exact stage solutions (for imitation learning)"
    )
    p.add_argument(
        "--online",
        action="store_true",
        help="record the tuned C-SGH's tote and hold choices in episodes instead (the tote and hold heads' data)",
    )
    p.add_argument("--instances", default=None, help="sets (default S-1..S-9; --online: L-1..L-8)")
    p.add_argument("--system", choices=SYSTEMS, required=True, help="robot system")
    p.add_argument(
        "--per-instance",
        type=int,
        default=None,
        help=f"training instances per set, seeds from {TRAINING.start} (default 111: ~1,000 in all; --online: 6)",
    )
    p.add_argument(
        "--val-per-instance",
        type=int,
        default=None,
        help=f"validation instances per set, seeds from {VALIDATION.start} (default a third; --online: 2)",
    )
    p.add_argument("--time-limit", type=float, default=2.0, help="CP-SAT seconds per stage solve (default 2)")
    p.add_argument(
        "--stages",
        default=",".join(STATIC_STAGE_NAMES),
        help=f"static stages to solve, comma list (default {','.join(STATIC_STAGE_NAMES)})",
    )
    p.add_argument(
        "--profile",
        default="default",
        help="order profile of the instances: a name (default, paper, family:SEED, ...), or family: one member "
        "of the profile family per instance seed (docs/simulator.md)",
    )
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: one per core)")
    p.add_argument("--out", default=None, help="output folder (default runs/expert; --online: runs/online)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (--online)")
    p.set_defaults(func=cmd_expert)

    p = sub.add_parser("train", help="train policies (imitate: a BQ-NCO head from expert data)")
    train_sub = p.add_subparsers(dest="train_command", required=True, metavar="KIND")
    p = train_sub.add_parser("imitate", help="imitation-learn one stage's policy head and export it to the model store")
    p.add_argument("--stage", choices=STAGE_NAMES, required=True, help="decision stage")
    p.add_argument("--system", choices=SYSTEMS, required=True, help="robot system")
    p.add_argument(
        "--data",
        default=None,
        help="expert data folder (default data/expert for order and robot, data/online for tote and hold)",
    )
    p.add_argument("--epochs", type=int, default=20, help="epochs (default 20)")
    p.add_argument("--batch", type=int, default=256, help="batch size (default 256)")
    p.add_argument("--lr", type=float, default=1e-3, help="peak learning rate, one-cycle schedule (default 1e-3)")
    p.add_argument("--coupling", type=float, default=0.1, help="lambda of the soft coupling term (default 0.1)")
    p.add_argument(
        "--k",
        type=int,
        default=None,
        help="candidate bound (default: the stage's, order 48, tote 16, robot 24; tote and hold: fixed)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of initialisation and shuffling (default 0)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--max-minutes", type=float, default=30.0, help="stop after the epoch that passes this (default 30)")
    p.add_argument("--limit", type=int, default=None, help="use only the first N records of each split (quick runs)")
    p.add_argument(
        "--proven-only",
        action="store_true",
        help="static targets: train on the records CP-SAT proved optimal only (validation keeps them all)",
    )
    p.add_argument(
        "--init-channel",
        default=None,
        help="warm start from this channel's head (its feature scale kept; a head of an older feature schema is "
        "widened, the new columns starting at zero weight); default: a fresh head",
    )
    p.add_argument("--store", default=str(DEFAULT_STORE), help="model store (default model_store/)")
    p.add_argument("--version", default=None, help="version name (default: the next integer)")
    p.add_argument("--checkpoints", default="runs/train", help="checkpoint folder (default runs/train)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train_imitate)
    train_site.add_parser(train_sub)

    for trainer, what in (
        ("mappo", "fine-tune the stage heads together by PPO with a centralized GRU critic (MAPPO)"),
        ("ippo", "the ablation: the same with one local critic per agent (IPPO)"),
    ):
        p = train_sub.add_parser(trainer, help=what)
        p.add_argument("--system", choices=SYSTEMS, required=True, help="robot system")
        p.add_argument(
            "--stages",
            default="order,tote,hold",
            help="the agents trained, comma list of order,tote,hold,robot; the others decide as C-SGH does "
            "(default order,tote,hold: the robot head's imitation costs 8-17%% on hai)",
        )
        p.add_argument(
            "--curriculum",
            default="L-1,L-2;L-1..L-4;L-1..L-6",
            help="instance sets per curriculum step, ';' between steps, each an equal share of the iterations "
            "(default L-1,L-2;L-1..L-4;L-1..L-6; keep to L-10 and below: L-11..L-15 are scored only)",
        )
        p.add_argument("--iterations", type=int, default=30, help="PPO iterations (default 30)")
        p.add_argument("--episodes", type=int, default=8, help="episodes per iteration (default 8)")
        p.add_argument("--epochs", type=int, default=4, help="PPO epochs per iteration (default 4)")
        p.add_argument("--lr-actor", type=float, default=3e-5, help="actors' learning rate (default 3e-5)")
        p.add_argument(
            "--kl-imitation", type=float, default=0.1, help="weight of the KL term to the imitation policy at the start"
        )
        p.add_argument("--val-sets", default="L-1..L-6", help="validation sets (default L-1..L-6)")
        p.add_argument(
            "--val-seeds", type=int, default=2, help=f"validation seeds per set, from {VALIDATION.start} (default 2)"
        )
        p.add_argument("--eval-every", type=int, default=5, help="validate every N iterations (default 5)")
        p.add_argument("--seed", type=int, default=0, help="seed: sampling, shuffling, instance draws (default 0)")
        p.add_argument("--workers", type=int, default=2, help="rollout worker processes (default 2)")
        p.add_argument("--ray-address", default=None, help="run rollouts on this Ray cluster ('local': start one here)")
        p.add_argument("--max-minutes", type=float, default=60.0, help="wall-clock budget (default 60)")
        p.add_argument("--resume", action="store_true", help="go on from the checkpoint in --out")
        p.add_argument("--store", default=str(DEFAULT_STORE), help="model store to warm-start from and export to")
        p.add_argument("--out", default="runs/coordination", help="checkpoints and curves (default runs/coordination)")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.set_defaults(func=cmd_train_coordination)

    p = sub.add_parser("bench", help="run policies over instance sets, systems and seeds; write a CSV and a table")
    p.add_argument("--instances", default="L-1..L-15", help="sets, e.g. L-1..L-15 or S-1,S-3 (default L-1..L-15)")
    p.add_argument("--systems", default="hai,exotec", help="comma list (default hai,exotec)")
    p.add_argument("--policies", default="r3,g3,csgh", help="comma list (default r3,g3,csgh)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per instance (default 5)")
    p.add_argument(
        "--profile",
        default="default",
        help=PROFILE_HELP,
    )
    p.add_argument(
        "--seed-base",
        type=int,
        default=EVALUATION.start,
        help=f"first seed (default {EVALUATION.start}; evaluation seeds end at {EVALUATION.stop - 1})",
    )
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: one per core)")
    p.add_argument(
        "--ray-address",
        default=None,
        help="run the episodes on this Ray cluster, olsf installed on its nodes ('local': start one here with"
        " --workers CPUs); the same rows as the process pool but for the wall-clock columns",
    )
    p.add_argument("--out", default="runs/bench", help="output folder (default runs/bench)")
    p.add_argument(
        "--time-limit", type=float, default=None, help="solver seconds per stage and epoch (cpsat-rh; default 0.05)"
    )
    p.add_argument(
        "--reference",
        default=None,
        help="policy the others are compared with, paired (default csgh if run, else the last)",
    )
    p.add_argument(
        "--replays",
        action="store_true",
        help="trace the first seed of every set and link a replay page (beside the reference's) in table.md",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)  # recorded with results, as typed
    try:
        return args.func(args)
    except (instance_io.InstanceError, instances.UnknownInstanceSet, UnknownPolicy, UsageError, ModelStoreError) as exc:
        print(f"olsf: error: {exc}", file=sys.stderr)
        return BAD_INPUT
    except (InfeasibleDecision, Stall) as exc:
        print(f"olsf: run failed: {exc}", file=sys.stderr)
        return RUN_FAILED
    except BrokenPipeError:  # the reader went away (| head): nothing left to say
        return 0
    except OSError as exc:
        print(f"olsf: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return BAD_INPUT
    except KeyboardInterrupt:
        print("olsf: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
