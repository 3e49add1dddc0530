"""The stages are declared once (stages/spec.py) and every layer's spec extends that one list."""

from __future__ import annotations

from typing import get_args

import pytest

from olsf.features import hold, order, robot, tote
from olsf.features.spec import STAGE_FEATURES, features_of, subproblem_of
from olsf.policies.compose import STAGE_PARTS, compose, csgh
from olsf.policies.csgh import CSGHHold, CSGHOrder, CSGHRobot, CSGHTote
from olsf.policies.csgh_params import CSGHParams
from olsf.policies.learned.rows import HoldRows, RobotRows, ToteRows
from olsf.stages.spec import STAGE_NAMES, STAGES, STATIC_STAGE_NAMES, StageName, check_subset, stage, static_stage


def test_each_layer_has_one_spec_per_stage_in_pipeline_order():
    assert STAGE_NAMES == ("order", "tote", "hold", "robot") == get_args(StageName)
    assert tuple(STAGE_FEATURES) == STAGE_NAMES
    assert tuple(STAGE_PARTS) == STAGE_NAMES
    assert [p.features for p in STAGE_PARTS.values()] == list(STAGE_FEATURES.values())
    assert [f.stage for f in STAGE_FEATURES.values()] == list(STAGES)


def test_the_static_stages_are_those_with_solvers_and_a_static_subproblem():
    pytest.importorskip("ortools")
    from olsf.stages.solve import SOLVERS

    assert STATIC_STAGE_NAMES == ("order", "tote", "robot")
    assert tuple(SOLVERS) == STATIC_STAGE_NAMES
    assert tuple(n for n, f in STAGE_FEATURES.items() if f.subproblem is not None) == STATIC_STAGE_NAMES


def test_the_features_spec_reads_the_feature_modules_numbers():
    for module, name in ((order, "order"), (tote, "tote"), (hold, "hold"), (robot, "robot")):
        spec = features_of(name)
        assert (spec.n_features, spec.k, spec.coupling) == (module.N_FEATURES, module.K_DEFAULT, module.COUPLING)
    assert [n for n, f in STAGE_FEATURES.items() if f.expert == "online"] == ["tote", "hold"]
    # the robot head learns from exact schedules by default, from C-SGH's trips online if asked
    assert {n: f.sources for n, f in STAGE_FEATURES.items() if len(f.sources) > 1} == {"robot": ("static", "online")}


def test_unknown_stages_are_refused_naming_the_known():
    with pytest.raises(ValueError, match="known: order, tote, hold, robot"):
        stage("pick")
    with pytest.raises(ValueError, match="known: order, tote, robot"):
        static_stage("hold")
    with pytest.raises(ValueError, match="has no static input"):
        subproblem_of("hold")
    with pytest.raises(ValueError, match="non-empty subset"):
        check_subset(("order", "pick"))
    with pytest.raises(ValueError, match="non-empty subset"):
        check_subset(())
    assert check_subset(["robot", "order"]) == ("order", "robot")  # pipeline order


def test_compose_picks_each_stages_part():
    p = CSGHParams()
    plain = compose("c", params=p)
    assert [type(c) for c in plain.choosers] == [CSGHOrder, CSGHTote, CSGHHold, CSGHRobot]
    assert [type(c) for c in csgh(p).choosers] == [CSGHOrder, CSGHTote, CSGHHold, CSGHRobot]
    mine = CSGHTote(p)
    mixed = compose("m", params=p, rows=("tote", "hold", "robot"), choosers={"tote": mine})
    assert mixed.tote is mine  # a given chooser wins over the rows
    assert [type(c) for c in mixed.choosers] == [CSGHOrder, CSGHTote, HoldRows, RobotRows]
    assert isinstance(compose("r", rows=("tote",)).tote, ToteRows)
    with pytest.raises(ValueError, match="rows must be a non-empty subset"):
        compose("bad", rows=("pick",))


def test_the_assign_response_reports_every_stage_once():
    from olsf.service.schemas import PolicyParts

    assert tuple(PolicyParts.model_fields) == STAGE_NAMES


def test_compose_names_the_part_each_stage_got():
    from types import SimpleNamespace

    heads = SimpleNamespace(stages=("order",))  # the heads' stages are all compose reads (nothing is run)
    mixed = compose("mix", heads=heads, rows=("hold",))
    assert mixed.parts == {"order": "mix-head", "tote": "csgh-rule", "hold": "mix-rows", "robot": "csgh-rule"}
