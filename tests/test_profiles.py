"""The order-profile family: named members unchanged, members drawn reproducibly, the
held-out corner kept out of the training family, and ``olsf instance --describe``."""

from __future__ import annotations

import hashlib
import json

import pytest

from olsf.cli.main import main
from olsf.simulator.instance_io import to_json
from olsf.simulator.instance_stats import measure
from olsf.simulator.instances import generate
from olsf.simulator.profiles import (
    DEFAULT_PROFILE,
    FAMILY,
    HOLDOUT_MAX_ZIPF_S,
    HOLDOUT_MIN_MEAN_LINES,
    PAPER_PROFILE,
    in_holdout,
    member_for,
    profile_named,
)

#: sha256 of these instances' JSON as generated before the family existed (commit 2434de6):
#: every table made on `default` and `paper` still stands on the same instances
NAMED_PROFILES_SHA256 = "fa8d856b3f3b9436ae3a4fe131cee5d83bbbff49e20c8d32b0eea37e949c9af3"


def test_default_and_paper_instances_are_unchanged():
    h = hashlib.sha256()
    for prof in ("default", "paper"):
        for name in ("S-1", "S-9", "L-1", "L-7"):
            for system in ("hai", "exotec"):
                for seed in (0, 3):
                    h.update(json.dumps(to_json(generate(name, system, seed, prof)), sort_keys=True).encode())
    assert h.hexdigest() == NAMED_PROFILES_SHA256


def _within(p, field, value):
    lo, hi = FAMILY[field]
    return lo <= value <= hi


@pytest.mark.parametrize("p", [DEFAULT_PROFILE, PAPER_PROFILE])
def test_the_named_profiles_are_members(p):
    top, mid, _ = (share for _, share in p.abc_classes)
    assert _within(p, "mean_lines", 1 + p.mean_extra_lines)
    assert _within(p, "abc_top_share", top) and _within(p, "abc_mid_share", mid / (1 - top))
    assert _within(p, "line_qty_max", p.line_qty[1]) and _within(p, "tote_qty_min", p.tote_qty[0])
    assert _within(p, "tote_qty_span", p.tote_qty[1] - p.tote_qty[0])
    assert _within(p, "lines_growth", p.lines_growth) and _within(p, "min_totes_per_sku", p.min_totes_per_sku)
    assert max(10, 2 * (1 + p.mean_extra_lines)) <= p.max_lines <= 40
    assert not in_holdout(p)


def test_members_are_reproducible_and_distinct():
    assert profile_named("family:7") == profile_named("family:7")
    assert profile_named("family:7") != profile_named("family:8")
    assert profile_named("holdout:7") != profile_named("family:7")
    a = generate("L-2", "exotec", 1, "family:7")
    assert to_json(a) == to_json(generate("L-2", "exotec", 1, "family:7"))


def test_the_training_family_never_draws_the_held_out_corner():
    family = [profile_named(f"family:{s}") for s in range(300)]
    corner = [profile_named(f"holdout:{s}") for s in range(100)]
    assert not any(in_holdout(p) for p in family)
    assert all(in_holdout(p) for p in corner)
    # the corner is a real corner: the family has members on both of its edges
    assert any(1 + p.mean_extra_lines >= HOLDOUT_MIN_MEAN_LINES for p in family)
    assert any(p.popularity == "zipf" and p.zipf_s <= HOLDOUT_MAX_ZIPF_S for p in family)
    assert {p.popularity for p in family} == {"abc", "zipf"}


def test_a_held_out_instance_has_large_flat_baskets():
    stats = measure(generate("L-5", "hai", 0, "holdout:2"))
    default = measure(generate("L-5", "hai", 0, "default"))
    assert stats["mean_lines_per_order"] > 2 * default["mean_lines_per_order"]
    assert stats["top_fifth_sku_share"] < default["top_fifth_sku_share"]


def test_member_for_draws_one_member_per_seed():
    assert member_for("family", 12) == "family:12" and member_for("holdout", 3) == "holdout:3"
    assert member_for("paper", 12) == "paper"


@pytest.mark.parametrize("bad", ["family:", "family:x", "holdout:-1", "fam:1", "family"])
def test_unknown_profiles_name_the_known_ones(bad):
    with pytest.raises(ValueError, match="known: default, paper, family:SEED"):
        profile_named(bad)


def test_describe_prints_the_member_and_its_measured_figures(tmp_path, capsys):
    assert (
        main(
            ["instance", "S-4", "--profile", "holdout", "--seed", "5", "--out", str(tmp_path / "i.json"), "--describe"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "profile holdout:5 (version 1)" in out and "zipf_s" in out and "abc_classes" not in out
    assert "mean_lines_per_order" in out and "top_fifth_sku_share" in out
    moves = float(out.split("r3_tote_moves_per_order")[1].split()[0])
    assert moves > 0


def test_a_bad_profile_is_exit_2(tmp_path, capsys):
    assert main(["instance", "L-1", "--profile", "family:x", "--out", str(tmp_path / "i.json")]) == 2
    assert "--profile" in capsys.readouterr().err and not (tmp_path / "i.json").exists()


def test_nothing_trains_or_tunes_on_the_held_out_corner(tmp_path, capsys):
    assert main(["expert", "--system", "hai", "--profile", "holdout", "--out", str(tmp_path / "x")]) == 2
    assert "held-out corner" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_bench_draws_one_member_per_seed(tmp_path):
    out = tmp_path / "b"
    args = ["bench", "--instances", "S-1", "--systems", "hai", "--policies", "r3", "--seeds", "2"]
    assert main([*args, "--profile", "family", "--workers", "1", "--out", str(out)]) == 0
    rows = (out / "results.csv").read_text().splitlines()[1:]
    seed_one = next(r for r in rows if r.split(",")[3] == "1")
    from olsf.policies.registry import make_policy
    from olsf.simulator.simulation import Simulation

    alone = Simulation(generate("S-1", "hai", 1, "family:1"), make_policy("r3"), seed=1).run()
    assert int(seed_one.split(",")[4]) == alone.z_final
