"""The small-scale table (the paper's Table 2 shape): policy heads against the expert.

On the held-out validation records of ``data/expert`` (instances the heads never saw),
per stage and system: the mean gap of each method's objective to the expert's, twice: over
all references (the CP-SAT optimum where proven, else its best solution) and over the
proven optima only; and the p50/p99 time per stage
decision (one whole stage solution) of the ``bq`` head, greedy and with beam search.
Gaps are on the stage's primary objective: tote moves (order and tote stages), makespan
(robot stage).

    python bench/bq_table.py [--store model_store] [--channel current] [--beam 4] [--limit N] [--k K] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from olsf.policies.learned.onnx_head import OnnxHead
from olsf.policies.learned.stage_solve import solve_bq
from olsf.stages.solve import run_method
from olsf.stages.spec import STAGE_NAMES as HEAD_STAGES
from olsf.stages.spec import STATIC_STAGE_NAMES as STAGES
from olsf.training.expert import read_records, record_input

HEURISTICS = ("r3", "g3", "csgh")


def primary(stage: str, objective) -> float:
    return float(objective[0] if isinstance(objective, (tuple, list)) else objective)


class TimedModel(OnnxHead):
    """A head that keeps the wall time of every model run (one decision step)."""

    run_ms: list[float]

    def run(self, feed, deadline=None):
        started = time.perf_counter()
        try:
            return super().run(feed, deadline)
        finally:
            self.run_ms.append(1000 * (time.perf_counter() - started))


def rows_for(
    system: str,
    stage: str,
    data: Path,
    store: str,
    beam: int,
    limit: int | None,
    k: int | None = None,
    channel: str = "current",
) -> list[dict]:
    model = TimedModel.load(store, system, stage, channel=channel)
    if k is not None:  # decode with another candidate bound than the model was trained with
        model.k = k
    rows = []
    records = list(read_records(data / system / stage / "val.jsonl.gz"))[:limit]
    for rec in tqdm(records, desc=f"{system}/{stage}", leave=False):
        inp = record_input(stage, rec)
        expert = primary(stage, rec["objective"])
        row = {
            "system": system,
            "stage": stage,
            "instance": rec["instance"],
            "seed": rec["seed"],
            "expert_status": rec["status"],
            "expert": expert,
        }
        for method in HEURISTICS:
            row[method] = primary(stage, run_method(stage, method, inp).objective)
        for name, width in (("bq", 1), (f"bq_beam{beam}", beam)):
            model.run_ms = []
            started = time.perf_counter()
            result = solve_bq(stage, inp, model, beam=width)
            row[f"{name}_ms"] = 1000 * (time.perf_counter() - started)
            row[name] = primary(stage, result.objective)
            if width == 1:
                row["bq_model_runs"] = len(model.run_ms)
                row["bq_run_ms"] = ";".join(f"{t:.3f}" for t in model.run_ms)
        rows.append(row)
    return rows


def gap(rows: list[dict], method: str) -> float:
    return 100 * float(np.mean([r[method] / r["expert"] - 1 if r["expert"] else 0.0 for r in rows]))


def gaps(rows: list[dict], method: str) -> str:
    """The gap on all references, then on proven optima only (CP-SAT's best solution where it
    proved nothing is a weaker reference: a gap to it understates the true gap)."""
    proven = [r for r in rows if r["expert_status"] == "OPTIMAL"]
    return f"{gap(rows, method):.2f} / " + (f"{gap(proven, method):.2f}" if proven else "-")


def table(rows: list[dict], beam: int) -> str:
    methods = [*HEURISTICS, "bq", f"bq_beam{beam}"]
    lines = [
        "| system | stage | instances | expert proven | "
        + " | ".join(f"{m} gap % all / proven" for m in methods)
        + " | bq p50 / p99 ms | beam p50 / p99 ms | head runs per solution | one run p50 / p99 ms |",
        "|---|---|---|---|" + "---|" * len(methods) + "---|---|---|---|",
    ]
    for system in sorted({r["system"] for r in rows}):
        for stage in STAGES:
            part = [r for r in rows if r["system"] == system and r["stage"] == stage]
            if not part:
                continue
            proven = sum(r["expert_status"] == "OPTIMAL" for r in part) / len(part)
            ms = np.array([r["bq_ms"] for r in part])
            bms = np.array([r[f"bq_beam{beam}_ms"] for r in part])
            runs = np.array([float(t) for r in part for t in r["bq_run_ms"].split(";") if t])
            lines.append(
                f"| {system} | {stage} | {len(part)} | {100 * proven:.0f}% | "
                + " | ".join(gaps(part, m) for m in methods)
                + f" | {np.percentile(ms, 50):.1f} / {np.percentile(ms, 99):.1f}"
                f" | {np.percentile(bms, 50):.1f} / {np.percentile(bms, 99):.1f}"
                + f" | {np.mean([r['bq_model_runs'] for r in part]):.0f}"
                f" | {np.percentile(runs, 50):.2f} / {np.percentile(runs, 99):.2f} |"
            )
    return "\n".join(lines)


def gap_table(path: str, stages: list[str], beam: int) -> str:
    """The gap columns of :func:`table`, again, from the per-instance rows a run wrote."""
    with open(path, newline="") as fh:
        rows = [
            {k: v if k in ("system", "stage", "instance", "expert_status") else float(v) for k, v in r.items()}
            for r in csv.DictReader(fh)
        ]
    methods = [*HEURISTICS, "bq", f"bq_beam{beam}"]
    lines = [
        "| system | stage | instances | expert proven | "
        + " | ".join(f"{m} gap % all / proven" for m in methods)
        + " |",
        "|---|---|---|---|" + "---|" * len(methods),
    ]
    for system in sorted({r["system"] for r in rows}):
        for stage in stages:
            part = [r for r in rows if r["system"] == system and r["stage"] == stage]
            if part:
                proven = sum(r["expert_status"] == "OPTIMAL" for r in part) / len(part)
                cells = " | ".join(gaps(part, m) for m in methods)
                lines.append(f"| {system} | {stage} | {len(part)} | {100 * proven:.0f}% | {cells} |")
    return "\n".join(lines)


def training_table(store: str, systems: list[str]) -> str:
    """What trained each shipped head: from the manifests in the store."""
    lines = [
        "| system | stage | version | targets | samples train / val | forced steps | expert cut by k (train / val)"
        " | epochs | minutes | best epoch | val accuracy | val CE |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for system in systems:
        for stage in HEAD_STAGES:
            m = OnnxHead.load(store, system, stage).manifest
            r, s, v = m["replay"], m["samples"], m["metrics"]["val"]
            lines.append(
                f"| {system} | {stage} | {m['version']} | {m.get('targets', 'static')} | {s['train']} / {s['val']}"
                f" | {r['forced']}"
                f" | {r['cut_by_k']} / {r['val_cut_by_k']} | "
                f"{m['epochs_run']} | {m['train_minutes']} | {m['best_epoch']} | {v['accuracy']:.4f} | {v['ce']:.4f} |"
            )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="data/expert")
    parser.add_argument("--store", default="model_store")
    parser.add_argument("--channel", default="current", help="the model-store channel of the heads (default current)")
    parser.add_argument("--systems", default="hai,exotec")
    parser.add_argument("--stages", default=",".join(STAGES))
    parser.add_argument("--beam", type=int, default=4)
    parser.add_argument("--limit", type=int, default=None, help="validation records per stage and system (default all)")
    parser.add_argument("--k", type=int, default=None, help="candidate bound at decoding (default: the model's)")
    parser.add_argument("--out", default=None, help="write bq_table.md and bq_table_rows.csv here")
    parser.add_argument("--training", action="store_true", help="only print what trained the shipped heads")
    parser.add_argument(
        "--from-rows", default=None, help="only re-tabulate the gaps of a bq_table_rows.csv written by --out"
    )
    args = parser.parse_args()
    if args.training:
        print(training_table(args.store, args.systems.split(",")))
        return 0
    if args.from_rows:
        print(gap_table(args.from_rows, args.stages.split(","), args.beam))
        return 0
    rows = []
    for system in args.systems.split(","):
        for stage in args.stages.split(","):
            rows += rows_for(system, stage, Path(args.data), args.store, args.beam, args.limit, args.k, args.channel)
    text = table(rows, args.beam)
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "bq_table.md").write_text(text + "\n")
        with open(out / "bq_table_rows.csv", "w", newline="") as fh:  # per instance; the per-run times stay out
            fields = [f for f in rows[0] if f != "bq_run_ms"]
            writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
