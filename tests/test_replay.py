"""``olsf view``: the replay page, opened in a real headless Chromium: it loads without a
script error, the time slider moves the robots, and its screenshot is not blank. Without
Chromium the browser test is skipped (``apt-get install chromium``; ``.ci/run`` does)."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from olsf.cli.main import main
from olsf.viewer.replay import read_trace, replay_data

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)

#: put before the page's own script: every error is kept; after load, the robots at t=0 and mid-shift
PROBE_HEAD = (
    "<script>window.__errors = [];"
    ' window.addEventListener("error", e => window.__errors.push(String(e.message)));</script>'
)
PROBE_TAIL = """<script>
window.addEventListener("load", () => {
  const r = window.olsfReplay, at = t => { r.seek(t); return [0, 1, 2].map(k => r.position(0, k)); };
  const out = {errors: window.__errors, start: at(0), middle: at(r.end / 2), end: r.end};
  const pre = document.createElement("pre"); pre.id = "probe"; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def _probed(html: str) -> str:
    """The page with the probe around its script, and without its Content-Security-Policy
    meta tag (the policy allows the page's own script only, so it would refuse the probe)."""
    html = re.sub(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "", html, count=1)
    return html.replace("<head>", "<head>" + PROBE_HEAD, 1).replace("</body>", PROBE_TAIL + "</body>", 1)


def _data(html: str) -> list:
    return json.loads(html.split('<script type="application/json" id="replay-data">', 1)[1].split("</script>", 1)[0])


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    where = tmp_path_factory.mktemp("traces")
    for policy in ("csgh", "bq-order"):
        assert main(["simulate", "L-3", "--policy", policy, "--trace", str(where / f"{policy}.jsonl")]) == 0
    assert main(["simulate", "L-2", "--system", "exotec", "--trace", str(where / "exotec.jsonl")]) == 0
    return where


def test_view_writes_one_self_contained_page(traces, tmp_path, capsys):
    out = tmp_path / "replay.html"
    assert main(["view", str(traces / "csgh.jsonl"), str(traces / "bq-order.jsonl"), "--out", str(out)]) == 0
    html = out.read_text()
    assert "http://" not in html.replace("http://www.w3.org", "") and "https://" not in html  # nothing fetched
    assert "<script src" not in html and "/*DATA*/null" not in html
    data = replay_data(read_trace(traces / "csgh.jsonl"), "csgh")
    assert len(data["moves"]) == data["z"]  # every tote journey ends in one unload
    assert data["lb"] and data["end"] > 0 and len(data["robots"]) == 20
    # two different instances are refused, as are files that are not traces
    assert main(["view", str(traces / "csgh.jsonl"), str(traces / "exotec.jsonl"), "--out", str(out)]) == 2
    assert "different instances" in capsys.readouterr().err
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"not": "a trace"}\n')
    assert main(["view", str(bad), "--out", str(out)]) == 2
    assert "olsf-trace/1" in capsys.readouterr().err


@pytest.mark.parametrize(
    "edit,says",
    [
        (lambda e: e.update({"from": ["</script><script>alert(1)</script>", 0]}), "two finite numbers"),
        (lambda e: e.update(t_end=float("nan")), "t_end must be a number, a finite one"),
        (lambda e: e.update(robot="R-nobody"), "robot 'R-nobody', which is not in the trace's instance"),
        (lambda e: e.update(robot=["R0"]), "robot must be a string"),
    ],
    ids=("markup-in-a-point", "nan-time", "unknown-robot", "id-not-a-string"),
)
def test_a_hostile_or_broken_trace_file_is_exit_2_and_writes_no_page(traces, tmp_path, capsys, edit, says):
    """A point, a time or an id the page would draw is checked where the file is read: the
    page holds numbers as their repr and ids as indexes, so nothing else may reach it."""
    lines = (traces / "csgh.jsonl").read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if '"type":"travel"' in line.replace(" ", ""))
    event = json.loads(lines[k])
    edit(event)
    lines[k] = json.dumps(event)
    bad, out = tmp_path / "bad.jsonl", tmp_path / "page.html"
    bad.write_text("\n".join(lines) + "\n")
    assert main(["view", str(bad), "--out", str(out)]) == 2
    assert says in capsys.readouterr().err and not out.exists()


def _browser(page: Path, *flags: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", *flags, page.as_uri()],
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
        env=dict(os.environ, HOME=str(page.parent)),
    )


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed: apt-get install chromium")
@pytest.mark.parametrize("which", (("csgh.jsonl", "bq-order.jsonl"), ("exotec.jsonl",)), ids=("hai-pair", "exotec"))
def test_the_page_runs_in_a_real_browser(traces, tmp_path, which):
    page = tmp_path / "replay.html"
    assert main(["view", *(str(traces / w) for w in which), "--out", str(page)]) == 0
    probed = tmp_path / "probed.html"
    html = page.read_text()
    probed.write_text(_probed(html))
    r = _browser(probed, "--virtual-time-budget=5000", "--dump-dom")
    assert r.returncode == 0, r.stderr[-2000:]
    probe = json.loads(r.stdout.split('<pre id="probe">', 1)[1].split("</pre>", 1)[0].replace("&quot;", '"'))
    assert probe["errors"] == []
    assert probe["start"] != probe["middle"]  # the slider's time moved the robots
    shot = tmp_path / "shot.png"
    r = _browser(page, f"--screenshot={shot}", "--window-size=1300,1100")
    assert r.returncode == 0 and shot.is_file()
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.std() > 0.05  # not one colour: something was drawn


def test_bench_links_each_sets_replay_in_its_table(tmp_path, capsys):
    out = tmp_path / "bench"
    args = ["bench", "--instances", "S-1,S-2", "--systems", "hai", "--policies", "csgh,g3", "--seeds", "2"]
    assert main([*args, "--workers", "1", "--quiet", "--replays", "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    for name in ("S-1", "S-2"):
        for policy in ("csgh", "g3"):
            link = f"replays/hai-{name}-{policy}.html"
            assert f"]({link})" in table and (out / link).is_file()
    assert "/*DATA*/null" not in (out / "replays/hai-S-1-g3.html").read_text()
    assert sorted(p.name for p in (out / "traces").iterdir()) == sorted(
        f"hai-{n}-{p}.jsonl" for n in ("S-1", "S-2") for p in ("csgh", "g3")
    )  # the first seed only


def test_the_live_view_of_a_served_warehouse_in_a_browser(tmp_path):
    """GET /v1/warehouses/{id}/view: the replay page of the service's own state, behind the
    key when one is set (a header, or ?key= for a browser); it loads in Chromium without a
    script error and shows the shift's tote moves."""
    import urllib.error
    import urllib.request

    from service_helpers import live_service

    from olsf.service.remote import simulate_remote
    from olsf.service.settings import Settings
    from olsf.simulator.instances import generate

    with live_service(Settings(policy="csgh", deadline_ms=30_000, api_key="k3y")) as svc:
        summary = simulate_remote(generate("L-2", "hai", 0), svc.rest_url, warehouse_id="live", api_key="k3y").summary
        url = f"{svc.rest_url}/v1/warehouses/live/view"
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(url, timeout=30)
        assert e.value.code == 401
        html = urllib.request.urlopen(url + "?key=k3y", timeout=30).read().decode()
        assert 'http-equiv="refresh"' in html and "live (live)" in html
        data = _data(html)[0]
        logged = [e["type"] for entry in svc.service.store.tail("live", 0) for e in entry["events"]]
        # every journey the WMS reported (the events after the last assign never reach the service)
        assert len(data["moves"]) == logged.count("tote_arrived") + logged.count("tote_stored")
        assert summary.z_final - 5 <= len(data["moves"]) <= summary.z_final
        assert summary.orders_done - 2 <= len(data["done"]) <= summary.orders_done
        if CHROMIUM is None:
            pytest.skip("Chromium is not installed: apt-get install chromium (the page itself was checked)")
        page = tmp_path / "live.html"
        page.write_text(_probed(html))
        r = _browser(page, "--virtual-time-budget=3000", "--dump-dom")
        probe = json.loads(r.stdout.split('<pre id="probe">', 1)[1].split("</pre>", 1)[0].replace("&quot;", '"'))
        assert probe["errors"] == [] and probe["start"] != probe["middle"]


#: a robot id that closes the page's script and opens one of its own, and an instance name
#: that is markup with a handler: each would mark the document if it ran
HOSTILE_ROBOT = "</script><script>document.documentElement.dataset.x='p'+'wned'</script>"
HOSTILE_NAME = "<img src=x onerror=\"document.documentElement.dataset.y='p'+'wned'\"><b>bold</b>"


def _hostile_instance():
    from service_helpers import instance_json

    data = instance_json("S-1")
    data["name"] = HOSTILE_NAME
    data["robots"][0]["id"] = HOSTILE_ROBOT
    return data


def test_the_live_view_renders_hostile_ids_as_text(tmp_path):
    """A robot id with ``</script>`` and an instance name with markup, registered by anyone
    who may register: the page carries them as data and shows them as text, under a
    Content-Security-Policy that allows the page's own script and style only; in Chromium no
    injected script runs and the page's own does."""
    import urllib.request

    from service_helpers import live_service

    from olsf.service.settings import Settings

    with live_service(Settings(policy="csgh", deadline_ms=30_000)) as svc:
        body = json.dumps({"request_id": "r", "instance": _hostile_instance(), "order_book_closed": True}).encode()
        put = urllib.request.Request(
            f"{svc.rest_url}/v1/warehouses/evil", data=body, method="PUT", headers={"content-type": "application/json"}
        )
        assert urllib.request.urlopen(put, timeout=30).status == 200
        url = f"{svc.rest_url}/v1/warehouses/evil/view"
        with urllib.request.urlopen(url, timeout=30) as response:
            headers, html = response.headers, response.read().decode()
        csp = headers["Content-Security-Policy"]
        assert "default-src 'none'" in csp and "script-src 'sha256-" in csp and "unsafe-inline" not in csp
        assert headers["X-Content-Type-Options"] == "nosniff" and "no-store" in headers["Cache-Control"]
        assert "</script><script>" not in html and "<img src=x" not in html  # carried as data, not markup
        if CHROMIUM is None:
            pytest.skip("Chromium is not installed: apt-get install chromium (the page itself was checked)")
        r = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"]
            + ["--virtual-time-budget=3000", "--dump-dom", url],
            capture_output=True,
            text=True,
            timeout=180,
            check=False,
            env=dict(os.environ, HOME=str(tmp_path)),
        )
    assert r.returncode == 0, r.stderr[-2000:]
    dom = r.stdout
    assert "pwned" not in dom.replace("'p'+'wned'", "")  # no injected script or handler ran
    assert "&lt;b&gt;bold&lt;/b&gt;" in dom and "<b>bold</b>" not in dom  # the page's script ran, the name is text


def test_olsf_view_renders_hostile_ids_as_text(traces, tmp_path):
    """``olsf view``'s file: the same data escaping, and the policy in a meta tag (a file has no headers)."""
    trace = read_trace(traces / "csgh.jsonl")
    header = trace["header"]
    robot = header["instance"]["robots"][0]["id"]
    header["instance"]["robots"][0]["id"] = HOSTILE_ROBOT
    header["instance"]["name"] = HOSTILE_NAME
    trace["events"] = [
        dataclasses.replace(e, robot=HOSTILE_ROBOT) if getattr(e, "robot", None) == robot else e
        for e in trace["events"]
    ]
    from olsf.viewer.replay import render

    page = tmp_path / "hostile.html"
    page.write_text(render([(trace, "<i>label</i>")]))
    html = page.read_text()
    assert "</script><script>" not in html and "<img src=x" not in html
    assert '<meta http-equiv="Content-Security-Policy"' in html
    if CHROMIUM is None:
        pytest.skip("Chromium is not installed: apt-get install chromium (the page itself was checked)")
    r = _browser(page, "--virtual-time-budget=3000", "--dump-dom")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "pwned" not in r.stdout.replace("'p'+'wned'", "")
    assert "&lt;b&gt;bold&lt;/b&gt;" in r.stdout and "&lt;i&gt;label&lt;/i&gt;" in r.stdout


def test_page_data_built_an_event_at_a_time_is_the_page_of_the_whole_trace(traces):
    """The live view keeps the page's data as events come, out of order too (a trace's
    events come sorted by start; a log's do not): its page is the page of the whole trace."""
    from olsf.viewer.replay import PageData, page_data, page_with, render

    trace = read_trace(traces / "csgh.jsonl")
    events = trace["events"]
    kept = PageData(trace["header"]["instance"], trace["header"]["policy"])
    pages = []
    for start in range(0, len(events), 97):  # several views of a growing shift
        for e in events[start : start + 97]:
            kept.add(e)
        pages.append(page_with([kept.json("<b>&</b>", trace["summary"])]))
    assert pages[-1] == render([(trace, "<b>&</b>")])
    assert len(set(pages)) == len(pages)  # each view drew more
    shuffled = PageData(trace["header"]["instance"], trace["header"]["policy"])
    late_first = sorted(events, key=lambda e: -e.start)  # the order they are added in does not matter
    for e in late_first:
        shuffled.add(e)
    at_once = page_data({**trace, "events": sorted(late_first, key=lambda e: e.start)})
    assert (
        json.loads(shuffled.json("x", trace["summary"]))["carried"]
        == json.loads(at_once.json("x", trace["summary"]))["carried"]
    )
