"""The benchmark sweep's paired comparison: ratios, the t-interval and the tally, by hand."""

import math

import pytest

from olsf.cli.sweep import comparison_table
from olsf.simulator.metrics import paired_ratios


def row(instance, seed, policy, z, system="hai"):
    return {"instance": instance, "seed": seed, "policy": policy, "z_final": z, "system": system}


ROWS = [
    row("L-1", 0, "csgh", 100), row("L-1", 0, "bq", 90),
    row("L-1", 1, "csgh", 200), row("L-1", 1, "bq", 220),
    row("L-2", 0, "csgh", 50), row("L-2", 0, "bq", 50),
    row("L-2", 1, "csgh", 80),  # bq has no run here: not paired
]  # fmt: skip


def test_paired_ratios_by_hand():
    c = paired_ratios(ROWS, "hai", "bq", "csgh")
    ratios = [0.9, 1.1, 1.0]
    mean = sum(ratios) / 3
    sd = math.sqrt(sum((r - mean) ** 2 for r in ratios) / 2)  # 0.1
    half = 4.302652729911275 * sd / math.sqrt(3)  # t(0.975, 2 dof)
    assert c["runs"] == 3 and (c["wins"], c["ties"], c["losses"]) == (1, 1, 1)
    assert c["total_ratio"] == pytest.approx(360 / 350)
    assert c["mean_ratio"] == pytest.approx(mean)
    assert c["ci95"] == pytest.approx((mean - half, mean + half))


def test_paired_ratios_of_another_column_read_its_strings_as_the_results_files_hold_them():
    timed = [
        {**r, "makespan_s": str(10.0 * r["z_final"] if r["policy"] == "csgh" else 5.0 * r["z_final"])} for r in ROWS
    ]
    c = paired_ratios(timed, "hai", "bq", "csgh", "makespan_s")
    assert c is not None and c["total_ratio"] == pytest.approx(0.5 * 360 / 350) and c["wins"] == 3


def test_no_common_runs_no_row():
    assert paired_ratios(ROWS, "exotec", "bq", "csgh") is None
    table = comparison_table(ROWS, ["hai", "exotec"], ["csgh", "bq"], "csgh")
    assert "| hai | bq | 3 |" in table and "exotec" not in table.split("|---|")[-1]
