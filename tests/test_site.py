"""``olsf train site``: the split, the site generator, and the whole workflow on a tiny budget."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("ortools")

from olsf.cli.main import main
from olsf.policies.compose import csgh
from olsf.policies.learned import model_store
from olsf.policies.registry import PolicyOptions, make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.simulator.site_import import build_site
from olsf.training.site import (
    SiteConfig,
    SiteGenerator,
    SiteHistoryError,
    replicate,
    split_history,
    thin_training,
    train_site,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def example_site():
    return build_site(
        EXAMPLES / "orders.csv", system="hai", robots=6, stations=3, stock_csv=EXAMPLES / "stock.csv", name="ex"
    )


def test_the_split_keeps_the_last_fifth_out():
    site = example_site()
    fit, held = split_history(site, 0.2)
    assert len(fit.orders) + len(held.orders) == len(site.orders) and len(held.orders) == round(0.2 * len(site.orders))
    last_fit = max(o.arrival_s for o in fit.orders)
    held_ids = {o.id for o in held.orders}
    assert all(o.arrival_s >= last_fit for o in site.orders if o.id in held_ids)
    assert min(o.arrival_s for o in held.orders) == 0.0  # its clock starts at its first order


def test_a_history_too_short_to_split_says_so():
    site = example_site()
    short = replace(site, orders=site.orders[:12])
    with pytest.raises(SiteHistoryError, match="12 orders"):
        split_history(short, 0.2)


def test_the_cli_refuses_a_short_history_with_exit_2(tmp_path, capsys):
    rows = (EXAMPLES / "orders.csv").read_text().splitlines()
    ids = []
    kept = [rows[0]]
    for row in rows[1:]:
        oid = row.split(",")[0]
        if oid not in ids:
            ids.append(oid)
        if len(ids) <= 10:
            kept.append(row)
    (tmp_path / "orders.csv").write_text("\n".join(kept) + "\n")
    store = tmp_path / "store"
    code = main(
        ["train", "site", "--orders", str(tmp_path / "orders.csv"), "--system", "hai", "--robots", "4",
         "--stations", "2", "--name", "tiny", "--store", str(store), "--out", str(tmp_path / "runs")]
    )  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "olsf: error: the history has 10 orders" in err and "Traceback" not in err
    assert not store.exists()


def test_the_generator_resamples_the_fit_part_only():
    fit, _ = split_history(example_site(), 0.2)
    gen = SiteGenerator(fit)
    baskets = {o.lines for o in fit.orders}
    a = gen.shift(np.random.default_rng(3), 40, "a")
    assert a == gen.shift(np.random.default_rng(3), 40, "a")
    assert all(o.lines in baskets for o in a.orders)
    arrivals = [o.arrival_s for o in a.orders]
    assert arrivals == sorted(arrivals) and max(arrivals) < 3 * max(o.arrival_s for o in fit.orders)
    static = gen.static(np.random.default_rng(4), "s")
    assert all(o.arrival_s == 0 for o in static.orders) and 2 <= len(static.layout.stations) <= 3


@pytest.mark.slow
def test_the_workflow_writes_a_channel_that_serves(tmp_path):
    store = tmp_path / "store"
    shutil.copytree(model_store.DEFAULT_STORE, store)
    site = generate("L-1", "hai", 4, "family:4")
    cfg = SiteConfig(name="famsite", expert_instances=4, epochs=1, tune_shifts=1, replicates=2)
    verdict = train_site(site, cfg, store=store, out=tmp_path / "runs")
    assert set(verdict["rows"]) == {"csgh", "csgh@famsite", "bq-order", "bq-order@famsite"}
    # the shipped C-SGH's moves are those of its own runs on the copies of the last fifth
    _, held = split_history(site, 0.2)
    alone = [Simulation(replicate(held, r), csgh(), seed=r).run().z_final for r in range(2)]
    assert verdict["rows"]["csgh"]["tote_moves"] == sum(alone)
    assert verdict["rows"]["csgh"]["copies"] == 2
    _, manifest = model_store.load(store, "hai", "order", channel="famsite")
    assert manifest["site"]["orders"]["held_out"] == 10 and manifest["site"]["csgh_params"]
    assert manifest["site"]["verdict"]["rows"] == verdict["rows"]
    assert json.loads((tmp_path / "runs" / "famsite" / "verdict.json").read_text())["version"] == "famsite-1"
    expert = verdict["expert"]
    assert expert["records"]["train"] == 4 and 0 <= expert["proven"]["train"] <= 4
    options = PolicyOptions(model_store=store)
    assert make_policy("bq-order@famsite", options, system="hai").name == "bq-order@famsite"
    assert make_policy("csgh@famsite", options, system="hai").name == "csgh@famsite"
    # a second run of the same name is a new version of the channel, the first one kept
    (model_store.stage_dir(store, "hai", "order") / "famsite-x").mkdir()  # a folder that is no version of it
    again = train_site(site, cfg, store=store, out=tmp_path / "runs")
    assert again["version"] == "famsite-2"
    assert again["rows"]["bq-order@famsite"]["tote_moves"] == verdict["rows"]["bq-order@famsite"]["tote_moves"]


def test_a_head_adapted_on_few_proven_optima_is_warned_of():
    def verdict(proven: int) -> dict:
        expert = {"records": {"train": 90, "val": 30}, "proven": {"train": proven, "val": 9}, "time_limit_s": 1.0}
        return {"expert": expert, "training": {"samples": {"train": 22, "val": 1412}}}

    warning = thin_training(verdict(2), proven_only=True)
    assert warning is not None and "only 2 of 90" in warning and "22 samples" in warning
    assert "--expert-time-limit-s" in warning
    assert thin_training(verdict(30), proven_only=True) is None  # a third proven: enough
    assert thin_training(verdict(2), proven_only=False) is None  # every instance trained on


def test_one_copy_of_the_held_out_part_is_refused(tmp_path):
    with pytest.raises(SiteHistoryError, match="--replicates must be at least 2"):
        train_site(example_site(), SiteConfig(name="one", replicates=1), store=tmp_path, out=tmp_path / "runs")


def test_a_one_station_site_still_draws_static_instances():
    site = example_site()
    fit, _ = split_history(replace(site, layout=replace(site.layout, stations=site.layout.stations[:1])), 0.2)
    static = SiteGenerator(fit).static(np.random.default_rng(0), "s")
    assert len(static.layout.stations) == 1 and len(static.orders) >= 2
