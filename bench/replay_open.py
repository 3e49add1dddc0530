"""How long a large replay page takes to open in headless Chromium (issue 14's goal: an
L-15 trace in under 3 seconds).

Writes the trace of one shift, its replay page, and a copy of the page that records, in
the page itself, the milliseconds from navigation start to the first full drawing; prints
that figure (median of ``--runs``), the page's size, and the wall time of the whole browser
run (start-up included).

    python bench/replay_open.py --instance L-15 --system hai --policy csgh --runs 3
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from olsf.cli.main import main as olsf

MARK = """<script>window.addEventListener("load", () => {
  const pre = document.createElement("pre"); pre.id = "opened";
  pre.textContent = String(performance.now()); document.body.appendChild(pre);
});</script>"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--policy", default="csgh")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    browser = next(
        (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None
    )
    if browser is None:
        raise SystemExit("Chromium is needed: apt-get install chromium")
    where = Path(tempfile.mkdtemp())
    trace, page = where / "trace.jsonl", where / "replay.html"
    olsf(["simulate", args.instance, "--system", args.system, "--policy", args.policy, "--trace", str(trace), "--json"])
    olsf(["view", str(trace), "--out", str(page)])
    timed = where / "timed.html"
    # the page's Content-Security-Policy allows its own script only: the copy drops it for the mark
    html = re.sub(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "", page.read_text(), count=1)
    timed.write_text(html.replace("</body>", MARK + "</body>", 1))
    opened, wall = [], []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        r = subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom", timed.as_uri()],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        wall.append(time.perf_counter() - t0)
        if '<pre id="opened">' not in r.stdout:
            raise SystemExit(f"the page did not load: {r.stderr[-500:]}")
        opened.append(float(r.stdout.split('<pre id="opened">', 1)[1].split("<", 1)[0]) / 1000)
    sizes = f"trace {trace.stat().st_size / 1e6:.1f} MB, page {page.stat().st_size / 1e6:.1f} MB"
    print(f"{args.instance} {args.system} {args.policy}: {sizes}")
    print(f"opened and drawn in {statistics.median(opened):.2f} s (median of {args.runs}; goal < 3 s)")
    print(f"browser run, start-up included: {statistics.median(wall):.2f} s")
    shutil.rmtree(where, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
