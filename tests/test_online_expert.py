"""Online expert data: C-SGH's tote and hold choices labelled on the pipeline's own rows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from olsf.cli.main import main
from olsf.policies.csgh_params import FAMILY_TUNED, TUNED
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.training.imitation.online import (
    ONLINE_STAGES,
    dagger_pipeline,
    labelling_csgh,
    load_samples,
    merge,
    save_samples,
)
from olsf.training.imitation.replay import Samples


@pytest.mark.parametrize("system", ("hai", "exotec"))
def test_labelling_records_without_changing_csgh_and_its_labels_are_valid_rows(tmp_path, system):
    out = {stage: Samples() for stage in ONLINE_STAGES}
    traces = []
    for policy in (labelling_csgh(system, out, TUNED), make_policy("csgh", system=system)):
        sim = Simulation(generate("L-1", system, 3), policy, seed=3, trace=True)
        sim.run()
        sim.write_trace(tmp_path / "t.jsonl")
        traces.append((tmp_path / "t.jsonl").read_text().splitlines()[1:])
    assert traces[0] == traces[1]  # the episode is C-SGH's, decision for decision
    for stage, samples in out.items():
        assert len(samples) > 0
        # C-SGH's tote and hold choices are always among the rows; its matching may leave a
        # robot idle while another takes what is left, which the robot rows do not allow
        assert samples.cut == 0 if stage != "robot" else samples.cut <= 0.02 * samples.steps
        for mask, target in zip(samples.mask, samples.target):
            assert mask.sum() >= 2 and target.sum() >= 1 and not (target & ~mask).any()
    picked = [k[t] for k, t in zip(out["robot"].kind, out["robot"].target)]
    # a trip ends, loads and unloads (exotec's one tote a trip: its drop and end are forced)
    assert {int(x) for kinds in picked for x in kinds} == ({0, 1, 2} if system == "hai" else {1})
    assert any((k == 2).any() for k in out["tote"].kind)  # transfers are rows of their own kind
    chosen = set(np.concatenate([k[t] for k, t in zip(out["hold"].kind, out["hold"].target)]).tolist())
    assert 1 in chosen and chosen <= {1, 2}  # C-SGH holds (and returns where holding is allowed)


def test_samples_survive_a_round_trip(tmp_path):
    out = {stage: Samples() for stage in ONLINE_STAGES}
    Simulation(generate("S-3", "hai", 1), labelling_csgh("hai", out, TUNED), seed=1).run()
    samples = merge([out["tote"], out["tote"]])
    save_samples(samples, tmp_path / "s.npz")
    back = load_samples(tmp_path / "s.npz")
    assert len(back) == len(samples) == 2 * len(out["tote"]) and back.steps == samples.steps
    for name in ("cont", "kind", "mask", "target"):
        assert all(np.array_equal(a, b) for a, b in zip(getattr(back, name), getattr(samples, name)))


def test_expert_online_command(tmp_path, capsys):
    argv = ["expert", "--online", "--system", "exotec", "--instances", "S-2", "--per-instance", "1"]
    argv += ["--val-per-instance", "1", "--workers", "1", "--out", str(tmp_path), "--quiet"]
    assert main(argv) == 0
    assert "hold  train" in capsys.readouterr().out
    manifest = json.loads((tmp_path / "exotec" / "manifest.json").read_text())
    assert manifest["train_seeds"] == [10000, 10000] and manifest["val_seeds"] == [20000, 20000]
    assert (
        len(load_samples(tmp_path / "exotec" / "tote" / "train.npz")) == manifest["counts"]["tote"]["train"]["samples"]
    )


def test_expert_online_on_the_family_records_the_family_tuned_csgh_on_each_seeds_member(tmp_path):
    argv = ["expert", "--online", "--system", "hai", "--instances", "L-1", "--per-instance", "1"]
    argv += ["--val-per-instance", "1", "--workers", "1", "--quiet", "--profile", "family", "--out", str(tmp_path)]
    assert main(argv) == 0
    manifest = json.loads((tmp_path / "hai" / "manifest.json").read_text())
    assert manifest["expert"].startswith("csgh-family") and manifest["profile"].startswith("family:SEED")
    # the samples are those of csgh-family's own episode on seed 10000's member, not csgh's on `default`
    expected = {stage: Samples() for stage in ONLINE_STAGES}
    Simulation(
        generate("L-1", "hai", 10000, "family:10000"), labelling_csgh("hai", expected, FAMILY_TUNED), seed=10000
    ).run()
    default = {stage: Samples() for stage in ONLINE_STAGES}
    Simulation(generate("L-1", "hai", 10000), labelling_csgh("hai", default, TUNED), seed=10000).run()
    got = load_samples(tmp_path / "hai" / "tote" / "train.npz")
    assert len(got) == len(expected["tote"]) != len(default["tote"])
    assert all(np.array_equal(a, b) for a, b in zip(got.cont, expected["tote"].cont))


def test_expert_online_refuses_the_held_out_corner(tmp_path, capsys):
    argv = [
        "expert",
        "--online",
        "--system",
        "hai",
        "--instances",
        "L-1",
        "--profile",
        "holdout",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 2
    assert "held-out" in capsys.readouterr().err and not any(tmp_path.iterdir())


def test_expert_counts_below_one_are_refused_not_defaulted(tmp_path, capsys):
    for online in ([], ["--online"]):
        assert main(["expert", *online, "--system", "hai", "--per-instance", "0", "--out", str(tmp_path)]) == 2
        assert "--per-instance" in capsys.readouterr().err


def test_expert_online_records_only_the_stages_asked_for(tmp_path, capsys):
    argv = ["expert", "--online", "--system", "hai", "--instances", "S-3", "--per-instance", "1"]
    argv += ["--val-per-instance", "1", "--workers", "1", "--quiet", "--out", str(tmp_path)]
    assert main([*argv, "--stages", "robot"]) == 0
    manifest = json.loads((tmp_path / "hai" / "manifest.json").read_text())
    assert list(manifest["counts"]) == ["robot"] and sorted(p.name for p in (tmp_path / "hai").iterdir()) == [
        "manifest.json",
        "robot",
    ]
    # the same samples as a recording of every stage holds
    every = {stage: Samples() for stage in ONLINE_STAGES}
    Simulation(generate("S-3", "hai", 10000), labelling_csgh("hai", every, TUNED), seed=10000).run()
    got = load_samples(tmp_path / "hai" / "robot" / "train.npz")
    assert len(got) == len(every["robot"]) > 0
    assert all(np.array_equal(a, b) for a, b in zip(got.cont, every["robot"].cont))
    assert main([*argv, "--stages", "order"]) == 2  # the order head learns from exact solves only
    assert "known stages tote, hold, robot" in capsys.readouterr().err


def _episode(policy, tmp_path) -> list[str]:
    sim = Simulation(generate("L-1", "hai", 3), policy, seed=3, trace=True)
    sim.run()
    sim.write_trace(tmp_path / "t.jsonl")
    return (tmp_path / "t.jsonl").read_text().splitlines()[1:]


def test_dagger_carries_out_the_actors_trips_and_labels_csghs_own(tmp_path):
    dagger, alone = Samples(), Samples()
    # the actor's episode, decision for decision, whatever C-SGH plans on the fork
    assert _episode(dagger_pipeline("hai", dagger, TUNED, "bq", DEFAULT_STORE), tmp_path) == _episode(
        make_policy("bq", system="hai"), tmp_path
    )
    assert len(dagger) > 0 and all(t.sum() >= 1 and not (t & ~m).any() for m, t in zip(dagger.mask, dagger.target))
    # with C-SGH acting too, the labels planned on the fork are those planned on the draft itself
    with_fork = Samples()
    assert _episode(dagger_pipeline("hai", with_fork, TUNED, "csgh", DEFAULT_STORE), tmp_path) == _episode(
        labelling_csgh("hai", {"robot": alone}, TUNED), tmp_path
    )
    assert len(with_fork) == len(alone) > 0 and (with_fork.steps, with_fork.cut) == (alone.steps, alone.cut)
    assert all(np.array_equal(a, b) for a, b in zip(with_fork.cont, alone.cont))
    assert all(np.array_equal(a, b) for a, b in zip(with_fork.target, alone.target))


def test_expert_online_acting_is_for_the_robot_stage_and_a_learned_pipeline(tmp_path, capsys):
    argv = ["expert", "--online", "--system", "hai", "--instances", "S-3", "--out", str(tmp_path), "--quiet"]
    assert main([*argv, "--acting", "bq"]) == 2
    assert "--acting: DAgger is for the robot stage alone" in capsys.readouterr().err
    assert main([*argv, "--stages", "robot", "--acting", "r3"]) == 2
    assert "--acting: 'r3' is not an epoch pipeline" in capsys.readouterr().err
    assert main([*argv, "--stages", "robot", "--acting", "bq@nothing"]) == 2
    assert "--acting: no hai/order model" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_acting_and_store_without_dagger_are_refused_not_ignored(tmp_path, capsys):
    argv = ["expert", "--system", "hai", "--instances", "S-3", "--out", str(tmp_path), "--quiet"]
    assert main([*argv, "--acting", "bq"]) == 2  # exact solves: nothing acts
    assert "--acting and --store are for --online" in capsys.readouterr().err
    assert main([*argv, "--online", "--store", str(tmp_path)]) == 2
    assert "without --acting it is not read" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
