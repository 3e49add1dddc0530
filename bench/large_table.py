"""The large-scale table (the paper's Tables 3-6 shape) from bench results: rows of the
named policies picked from several ``olsf bench`` CSVs, merged into one file, then the
paired comparison of ``bench/paired_table.py`` against C-SGH (and, with ``--against``, a
second policy) and the mean tote moves per set.

Each source is ``PATH:POLICY[,POLICY...]``: only those policies' rows are taken from it
(a file may hold an older version of another policy under the same name); ``POLICY=NAME``
takes them under another name (an earlier training run beside the served one). Rows of the
same run in two sources must agree (the same code gives the same trace).

    python bench/large_table.py --out docs/results/large_L.csv \\
        docs/results/bq_v2_online_L.csv:csgh,bq-order,bq runs/large_s5-9/results.csv:csgh,bq-order,bq,r3,g3 ...
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paired_table import set_number, table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sources", nargs="+", metavar="PATH:POLICIES")
    ap.add_argument("--out", required=True, help="the merged CSV")
    ap.add_argument("--reference", default="csgh")
    ap.add_argument("--against", default=None)
    args = ap.parse_args()
    runs: dict[tuple, dict] = {}
    fields = None
    for source in args.sources:
        path, _, names = source.rpartition(":")
        wanted = dict(n.split("=", 1) if "=" in n else (n, n) for n in names.split(","))
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            fields = fields or reader.fieldnames
            for r in reader:
                if r["policy"] not in wanted:
                    continue
                r = {**r, "policy": wanted[r["policy"]]}
                key = (r["system"], r["policy"], r["instance"], r["seed"])
                if key in runs and runs[key]["z_final"] != r["z_final"]:
                    raise SystemExit(f"large_table: {key} has z_final {runs[key]['z_final']} and {r['z_final']}")
                runs[key] = r
    rows = sorted(runs.values(), key=lambda r: (r["system"], set_number(r["instance"]), r["policy"], int(r["seed"])))
    with open(args.out, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    typed = [{**r, "z_final": float(r["z_final"]), "decision_ms_p99": float(r["decision_ms_p99"])} for r in rows]
    print(table(typed, args.reference, args.against))
    policies = sorted({r["policy"] for r in rows})
    for system in sorted({r["system"] for r in rows}):
        print(f"\n{system}: mean tote moves (runs)\n")
        print("| set | " + " | ".join(policies) + " |")
        print("|---|" + "---|" * len(policies))
        for name in sorted({r["instance"] for r in rows}, key=set_number):
            cells = []
            for p in policies:
                zs = [
                    float(r["z_final"]) for r in rows if (r["system"], r["instance"], r["policy"]) == (system, name, p)
                ]
                cells.append(f"{sum(zs) / len(zs):.1f} ({len(zs)})" if zs else "")
            print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
