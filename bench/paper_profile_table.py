"""The baseline table on the ``paper`` order profile, side by side with the paper's ratios.

Reads ``olsf bench ... --profile paper`` results (one or more CSVs) and prints, per system
and instance set, the mean tote moves (z_final) of each policy and its ratio to R³ and to
C-SGH, next to the same ratios of the paper's tables (its figures are claims we compare
with, kept here as published: OLSF-TRS, C-SGH, IPPO, R³, G³).

    olsf bench --instances L-1..L-15 --systems hai,exotec --policies r3,g3,csgh,bq-order \
        --seeds 5 --profile paper --out runs/paper_table
    python bench/paper_profile_table.py runs/paper_table/results.csv [more.csv ...]

A run found in two files (C-SGH, the reference of each) counts once, and must agree.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict

from olsf.simulator.metrics import paired_ratios

#: the paper's tote moves per set: (OLSF-TRS, C-SGH, IPPO, R³, G³); 2D = hai, 3D = exotec
PAPER = {
    "hai": {
        "L-1": (687, 710, 722, 985, 812),
        "L-2": (984, 1025, 1058, 1282, 1093),
        "L-3": (1198, 1258, 1321, 1489, 1352),
        "L-4": (1367, 1426, 1495, 1845, 1525),
        "L-5": (1642, 1720, 1784, 2219, 1850),
        "L-6": (1819, 1915, 1985, 2582, 2126),
        "L-7": (2086, 2180, 2315, 2892, 2450),
        "L-8": (2579, 2714, 2850, 3525, 2989),
        "L-9": (2894, 3150, 3223, 4158, 3420),
        "L-10": (3313, 3621, 3712, 4823, 3950),
        "L-11": (3784, 4182, 4310, 5652, 4581),
        "L-12": (4325, 4855, 5026, 6685, 5354),
        "L-13": (5052, 5752, 5987, 8053, 6382),
        "L-14": (6124, 7083, 7423, 10155, 7854),
        "L-15": (7280, 8566, 9058, 12584, 9527),
    },
    "exotec": {
        "L-1": (731, 755, 757, 1045, 864),
        "L-2": (1043, 1096, 1123, 1361, 1159),
        "L-3": (1268, 1325, 1397, 1580, 1435),
        "L-4": (1449, 1517, 1584, 1963, 1616),
        "L-5": (1754, 1835, 1913, 2340, 1960),
        "L-6": (1902, 2005, 2124, 2732, 2256),
        "L-7": (2207, 2310, 2453, 3068, 2582),
        "L-8": (2719, 2863, 2984, 3731, 3152),
        "L-9": (3032, 3380, 3355, 4404, 3628),
        "L-10": (3484, 3890, 3881, 5127, 4183),
        "L-11": (3985, 4522, 4527, 6024, 4877),
        "L-12": (4560, 5283, 5310, 7152, 5728),
        "L-13": (5340, 6325, 6382, 8689, 6853),
        "L-14": (6480, 7858, 7962, 10989, 8483),
        "L-15": (7727, 9569, 9781, 13656, 10354),
    },
}
PAPER_NAMES = ("OLSF-TRS", "C-SGH", "IPPO", "R³", "G³")


def _set_number(name: str) -> int:
    return int(name.split("-")[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="olsf bench CSVs (paper profile)")
    ap.add_argument(
        "--plot", metavar="PNG", help="also draw each policy's moves per set over C-SGH's, beside the paper's"
    )
    args = ap.parse_args()
    runs: dict[tuple[str, str, str, int], dict] = {}  # one row a run: a policy run in two files counts once
    for path in args.results:
        with open(path, newline="") as fh:
            for r in csv.DictReader(fh):
                r["z_final"], r["seed"] = int(r["z_final"]), int(r["seed"])
                key = (r["system"], r["instance"], r["policy"], r["seed"])
                if key in runs and runs[key]["z_final"] != r["z_final"]:
                    raise SystemExit(f"{path}: {key} has z_final {r['z_final']}, another file {runs[key]['z_final']}")
                runs[key] = r
    z: dict[tuple[str, str, str], list[int]] = defaultdict(list)
    for (system, name, policy, _), r in sorted(runs.items()):
        z[(system, name, policy)].append(r["z_final"])
    baselines = ("r3", "g3", "csgh")
    policies = sorted({p for _, _, p in z}, key=lambda p: (baselines.index(p) if p in baselines else 3, p))
    for system in ("hai", "exotec"):
        sets = sorted({i for s, i, _ in z if s == system}, key=_set_number)
        if not sets:
            continue
        seeds = len(z[(system, sets[0], "r3")]) if (system, sets[0], "r3") in z else "?"
        print(f"\n### {system}: mean z_final over {seeds} seeds; ratio to R³ / to C-SGH\n")
        head = " | ".join(f"{p} z (/R³, /C-SGH)" for p in policies)
        print(f"| set | {head} | paper: C-SGH/R³ | G³/R³ | OLSF-TRS/C-SGH | IPPO/C-SGH |")
        print("|---|" + "---|" * (len(policies) + 4))
        totals: dict[str, float] = defaultdict(float)
        paper_totals = [0.0] * 5
        for name in sets:
            mean = {p: sum(v) / len(v) for p in policies if (v := z.get((system, name, p)))}
            for p, m in mean.items():
                totals[p] += m
            cells = []
            for p in policies:
                if p not in mean:
                    cells.append("-")
                    continue
                r3, cs = mean.get("r3"), mean.get("csgh")
                cells.append(
                    f"{mean[p]:.0f} ({mean[p] / r3:.3f}, {mean[p] / cs:.3f})" if r3 and cs else f"{mean[p]:.0f}"
                )
            olsf, csgh, ippo, r3, g3 = PAPER[system][name]
            for k, v in enumerate(PAPER[system][name]):
                paper_totals[k] += v
            print(
                f"| {name} | {' | '.join(cells)} | {csgh / r3:.3f} | {g3 / r3:.3f} | {olsf / csgh:.3f} | "
                f"{ippo / csgh:.3f} |"
            )
        if "r3" in totals and "csgh" in totals:
            cells = [
                f"{totals[p]:.0f} ({totals[p] / totals['r3']:.3f}, {totals[p] / totals['csgh']:.3f})" for p in policies
            ]
            olsf, csgh, ippo, r3, g3 = paper_totals
            print(
                f"| **total** | {' | '.join(cells)} | {csgh / r3:.3f} | {g3 / r3:.3f} | {olsf / csgh:.3f} | "
                f"{ippo / csgh:.3f} |"
            )
        print(f"\n{system}, paired with C-SGH by set and seed (95% t-interval of the mean per-run ratio):\n")
        print("| policy | runs | total ratio | mean ratio [95% CI] | wins / ties / losses |")
        print("|---|---|---|---|---|")
        rows = list(runs.values())
        for policy in policies:
            if policy != "csgh" and (c := paired_ratios(rows, system, policy, "csgh")) is not None:
                low, high = c["ci95"]
                print(
                    f"| {policy} | {c['runs']} | {c['total_ratio']:.4f} | {c['mean_ratio']:.4f} [{low:.4f}, {high:.4f}]"
                    f" | {c['wins']} / {c['ties']} / {c['losses']} |"
                )
    if args.plot:
        plot(z, policies, args.plot)


#: our policy -> the paper's column it is set against in the figure
PAPER_COLUMN = {"r3": "R³", "g3": "G³", "mappo": "OLSF-TRS", "ippo": "IPPO"}


def plot(z: dict[tuple[str, str, str], list[int]], policies: list[str], path: str) -> None:
    """Per system: each policy's mean moves per set over C-SGH's (solid), and the paper's
    figure for the same method over its C-SGH (dashed, same colour)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    systems = [s for s in ("hai", "exotec") if any(k[0] == s for k in z)]
    fig, axes = plt.subplots(1, len(systems), figsize=(6.5 * len(systems), 4.2), squeeze=False)
    for ax, system in zip(axes[0], systems):
        sets = sorted({i for s, i, _ in z if s == system}, key=_set_number)
        mean = {(i, p): sum(v) / len(v) for (s, i, p), v in z.items() if s == system}
        for n, policy in enumerate(p for p in policies if p != "csgh"):
            colour = f"C{n}"
            ours = [mean[(i, policy)] / mean[(i, "csgh")] if (i, policy) in mean else float("nan") for i in sets]
            ax.plot(sets, ours, marker="o", color=colour, label=policy)
            if policy in PAPER_COLUMN:
                k = PAPER_NAMES.index(PAPER_COLUMN[policy])
                theirs = [PAPER[system][i][k] / PAPER[system][i][1] for i in sets]
                ax.plot(sets, theirs, linestyle="--", color=colour, label=f"paper {PAPER_COLUMN[policy]}")
        ax.axhline(1.0, color="k", linewidth=0.8)
        ax.set_title(f"{system}, paper profile: tote moves / C-SGH's")
        ax.tick_params(axis="x", rotation=60)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
