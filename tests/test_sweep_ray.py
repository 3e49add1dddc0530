"""``olsf bench --ray-address local``: the process pool's sweep on a local Ray with 2 workers.

The rows must be the process pool's byte for byte once the wall-clock columns are dropped
(run time and decision times differ from run to run wherever the runs are), and the bar of
episodes must still move.
"""

import csv
import io
import subprocess
import sys

import pytest

from olsf.cli.sweep import COLUMNS, WALL_CLOCK_COLUMNS

pytestmark = pytest.mark.slow  # a local Ray cluster

pytest.importorskip("ray")


def bench(out, *extra) -> subprocess.CompletedProcess:
    args = ["bench", "--instances", "S-1,S-3", "--systems", "hai,exotec", "--policies", "r3,csgh"]
    args += ["--seeds", "2", "--workers", "2", "--out", str(out), *extra]
    proc = subprocess.run([sys.executable, "-m", "olsf.cli", *args], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc


def without_wall_clock(path) -> str:
    kept = [c for c in COLUMNS if c not in WALL_CLOCK_COLUMNS]
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=kept, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def test_bench_on_a_local_ray_gives_the_process_pools_rows(tmp_path):
    bench(tmp_path / "pool")
    on_ray = bench(tmp_path / "ray", "--ray-address", "local")
    pool_rows = without_wall_clock(tmp_path / "pool" / "results.csv")
    assert pool_rows.count("\n") == 1 + 2 * 2 * 2 * 2
    assert without_wall_clock(tmp_path / "ray" / "results.csv") == pool_rows
    assert "episodes: 100%" in on_ray.stderr and "16/16" in on_ray.stderr  # the bar, to the end


def test_replays_on_a_remote_cluster_are_refused(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "olsf.cli", "bench", "--instances", "S-1", "--replays", "--ray-address", "10.0.0.1:6379"]
        + ["--out", str(tmp_path), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "--replays" in proc.stderr
