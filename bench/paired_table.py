"""Paired comparisons across one or more ``olsf bench`` results files: each policy against a
reference (and, optionally, a second one), run by run, over all sets and over the paper's
two halves (L-1..L-9, L-10..L-15), with the worst decision p99 at the largest set.

    python bench/paired_table.py docs/results/bq_v2_online_L.csv [more.csv ...] [--reference csgh] [--against bq]
    python bench/paired_table.py new.csv "docs/results/large_L.csv#bq-order=bq-order@default-profile"

Rows of the same (system, policy, instance, seed) in several files must agree; they are the
same run (a reference rerun beside new policies).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from olsf.simulator.metrics import paired_ratios


def load(specs: list[str]) -> list[dict]:
    """Rows of ``FILE`` or ``FILE#OLD=NEW`` (that file's policy OLD read as NEW: a committed
    run of a model that the store now serves under another name)."""
    runs: dict[tuple, dict] = {}
    for spec in specs:
        path, _, rename = spec.partition("#")
        old, _, new = rename.partition("=")
        with open(path, newline="") as fh:
            for r in csv.DictReader(fh):
                r = {**r, "z_final": float(r["z_final"]), "decision_ms_p99": float(r["decision_ms_p99"])}
                if rename and r["policy"] == old:
                    r["policy"] = new
                key = (r["system"], r["policy"], r["instance"], r["seed"])
                if key in runs and runs[key]["z_final"] != r["z_final"]:
                    raise SystemExit(f"paired_table: {key} has two different z_final in the inputs")
                runs[key] = r
    return list(runs.values())


def set_number(name: str) -> int:
    return int(name.split("-")[1])


def table(rows: list[dict], reference: str, against: str | None, metric: str = "z_final") -> str:
    head = f"| system | policy | runs | total {'z' if metric == 'z_final' else metric} ratio | L-1..L-9 | L-10..L-15 |"
    head += " mean ratio [95% CI] |"
    head += " wins / ties / losses |"
    if against:
        head += f" vs {against}: total ratio, mean ratio [95% CI], wins / losses |"
    head += " decision p99 at the largest set, worst seed (ms) |"
    lines = [head, "|" + "---|" * head.count(" |")]
    largest = max({r["instance"] for r in rows}, key=set_number)
    for system in sorted({r["system"] for r in rows}, reverse=True):
        for policy in dict.fromkeys(r["policy"] for r in rows if r["system"] == system):
            p99 = [
                r["decision_ms_p99"]
                for r in rows
                if (r["system"], r["policy"], r["instance"]) == (system, policy, largest)
            ]
            if policy == reference:  # its own row: only the decision time
                cells = " - |" * (head.count(" |") - 3)
                lines.append(f"| {system} | {policy} (reference) |{cells} {max(p99):.1f} |")
                continue
            all_runs = paired_ratios(rows, system, policy, reference, metric)
            if all_runs is None:
                continue
            halves = []
            for lo, hi in ((1, 9), (10, 15)):
                part = paired_ratios(
                    [r for r in rows if lo <= set_number(r["instance"]) <= hi], system, policy, reference, metric
                )
                halves.append(f"{part['total_ratio']:.4f}" if part else "-")
            lo, hi = all_runs["ci95"]
            line = (
                f"| {system} | {policy} | {all_runs['runs']} | {all_runs['total_ratio']:.4f}"
                f" | {halves[0]} | {halves[1]} | {all_runs['mean_ratio']:.4f} [{lo:.4f}, {hi:.4f}]"
                f" | {all_runs['wins']} / {all_runs['ties']} / {all_runs['losses']} |"
            )
            if against:
                other = paired_ratios(rows, system, policy, against, metric) if policy != against else None
                if other:
                    o_lo, o_hi = other["ci95"]
                    line += f" {other['total_ratio']:.4f}, {other['mean_ratio']:.4f} [{o_lo:.4f}, {o_hi:.4f}],"
                    line += f" {other['wins']} / {other['losses']} |"
                else:
                    line += " - |"
            p99 = [
                r["decision_ms_p99"]
                for r in rows
                if (r["system"], r["policy"], r["instance"]) == (system, policy, largest)
            ]
            line += f" {max(p99):.1f} |" if p99 else " - |"
            lines.append(line)
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "results", nargs="+", help="results.csv files of olsf bench; FILE#OLD=NEW reads that file's policy OLD as NEW"
    )
    parser.add_argument("--reference", default="csgh")
    parser.add_argument("--against", default=None, help="a second policy to compare with, run by run")
    parser.add_argument("--policies", default=None, help="only these policies (comma list; default all)")
    parser.add_argument(
        "--metric",
        default="z_final",
        help="the results column compared, lower is better (default z_final, the tote moves; makespan_s, ...)",
    )
    args = parser.parse_args()
    missing = [p for p in args.results if not Path(p.partition("#")[0]).is_file()]
    if missing:
        print(f"paired_table: no such file: {', '.join(map(str, missing))}", file=sys.stderr)
        return 2
    rows = load(args.results)
    measured = [r for r in rows if r.get(args.metric) not in (None, "")]
    if not measured:
        print(f"paired_table: --metric {args.metric!r} is not a column of the results", file=sys.stderr)
        return 2
    if len(measured) < len(rows):  # results files written before the column was
        print(f"paired_table: {len(rows) - len(measured)} rows without {args.metric} left out", file=sys.stderr)
        rows = measured
    if args.policies:
        keep = set(args.policies.split(",")) | {args.reference} | ({args.against} if args.against else set())
        rows = [r for r in rows if r["policy"] in keep]
    print(table(rows, args.reference, args.against, args.metric))
    return 0


if __name__ == "__main__":
    sys.exit(main())
