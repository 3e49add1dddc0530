"""The figures of the large-scale comparison, from ``olsf bench``'s results.csv (the paper's
Figures 2-3 describe them):

* ``heatmap.png``: mean tote moves of each method relative to the reference (C-SGH), method x instance;
* ``pareto.png``: runtime per episode against tote moves relative to the reference, one point
  per method and system (mean over every run);
* ``scalability.png``: mean z_final and runtime per episode over the instance sets;
* ``density.png``: tote moves per order against orders per robot (each instance set's size).

    python bench/paper_figures.py runs/bench_v3/results.csv --out docs/results/figures [--reference csgh]
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from olsf.simulator.instances import SIZES


def read(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def order_of(names) -> list[str]:
    return sorted(set(names), key=lambda n: (n[0], int(n.split("-")[1])))


def figures(rows: list[dict], out: Path, reference: str) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    systems = sorted({r["system"] for r in rows})
    methods = list(dict.fromkeys(r["policy"] for r in rows))
    insts = order_of(r["instance"] for r in rows)
    z = defaultdict(list)
    runtime = defaultdict(list)
    by_run = {(r["system"], r["policy"], r["instance"], r["seed"]): float(r["z_final"]) for r in rows}
    for r in rows:
        z[(r["system"], r["policy"], r["instance"])].append(float(r["z_final"]))
        runtime[(r["system"], r["policy"], r["instance"])].append(float(r["runtime_s"]))

    def paired_ratio(system, method, inst):
        pairs = [
            by_run[(system, method, inst, seed)] / by_run[(system, reference, inst, seed)]
            for (s, p, i, seed) in by_run
            if s == system and p == method and i == inst and (system, reference, inst, seed) in by_run
        ]
        return float(np.mean(pairs)) if pairs else np.nan

    written = []
    fig, axes = plt.subplots(len(systems), 1, figsize=(1 + 0.7 * len(insts), 1.2 + 0.5 * len(methods) * len(systems)))
    for ax, system in zip(np.atleast_1d(axes), systems):
        grid = np.array([[paired_ratio(system, m, i) for i in insts] for m in methods])
        im = ax.imshow(grid, cmap="RdYlGn_r", vmin=0.8, vmax=1.2, aspect="auto")
        ax.set_xticks(range(len(insts)), insts, rotation=45, fontsize=8)
        ax.set_yticks(range(len(methods)), methods, fontsize=8)
        for (y, x), v in np.ndenumerate(grid):
            if v == v:
                ax.text(x, y, f"{v:.2f}", ha="center", va="center", fontsize=6)
        ax.set_title(f"{system}: tote moves / {reference} (mean paired ratio)")
        fig.colorbar(im, ax=ax, fraction=0.02)
    fig.tight_layout()
    written.append(out / "heatmap.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 5))
    for system, marker in zip(systems, "os^"):
        for m in methods:
            ratios = [paired_ratio(system, m, i) for i in insts]
            secs = [np.mean(runtime[(system, m, i)]) for i in insts if runtime[(system, m, i)]]
            if secs:
                ax.scatter(np.mean(secs), np.nanmean(ratios), marker=marker)
                ax.annotate(f"{m} ({system})", (np.mean(secs), np.nanmean(ratios)), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("runtime per episode, s (mean over runs)")
    ax.set_ylabel(f"tote moves / {reference}")
    ax.axhline(1.0, color="grey", lw=0.5)
    ax.set_title("runtime against quality")
    fig.tight_layout()
    written.append(out / "pareto.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, len(systems), figsize=(6 * len(systems), 7), squeeze=False)
    for col, system in enumerate(systems):
        for m in methods:
            xs = [i for i in insts if z[(system, m, i)]]
            axes[0][col].plot(xs, [np.mean(z[(system, m, i)]) for i in xs], marker=".", label=m)
            axes[1][col].plot(xs, [np.mean(runtime[(system, m, i)]) for i in xs], marker=".", label=m)
        axes[0][col].set_title(f"{system}: z_final")
        axes[1][col].set_title(f"{system}: runtime per episode, s")
        axes[1][col].set_yscale("log")
        for ax in axes[:, col]:
            ax.tick_params(axis="x", rotation=45, labelsize=7)
            ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(out / "scalability.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(systems), figsize=(6 * len(systems), 4), squeeze=False)
    for col, system in enumerate(systems):
        for m in methods:
            pts = sorted(
                (SIZES[i].orders / SIZES[i].robots, np.mean(z[(system, m, i)]) / SIZES[i].orders)
                for i in insts
                if z[(system, m, i)]
            )
            axes[0][col].plot(*zip(*pts), marker=".", ls="", label=m)
        axes[0][col].set_xlabel("orders per robot")
        axes[0][col].set_ylabel("tote moves per order")
        axes[0][col].set_title(system)
        axes[0][col].legend(fontsize=7)
    fig.tight_layout()
    written.append(out / "density.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    return written


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, help="results.csv of olsf bench")
    parser.add_argument("--out", type=Path, default=Path("docs/results/figures"))
    parser.add_argument("--reference", default="csgh")
    args = parser.parse_args()
    rows = read(args.results)
    if not any(r["policy"] == args.reference for r in rows):
        print(f"paper_figures: no runs of the reference {args.reference!r} in {args.results}", file=sys.stderr)
        return 2
    for path in figures(rows, args.out, args.reference):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
