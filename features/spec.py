"""Each stage's feature-and-mask facts, once: its subproblem, features per row, candidate bound and coupling columns.

One :class:`StageFeatures` per stage of :data:`olsf.stages.spec.STAGES`, in pipeline order.
The numbers themselves are defined beside the features they describe (``N_FEATURES``,
``K_DEFAULT``, ``COUPLING`` of :mod:`~olsf.features.order`, :mod:`~olsf.features.tote`,
:mod:`~olsf.features.hold`, :mod:`~olsf.features.robot`); this is the one place that
gathers them by stage, for the env, the trainers and the policies' run time. The
policies layer extends it with the stage's choosers (:mod:`olsf.policies.compose`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

from olsf.features import hold, order, robot, tote
from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem
from olsf.stages.spec import Stage, StageName, stage

ExpertSource = Literal["static", "online"]
#: the subproblem classes built from a static stage input (each has ``from_input(inp)``)
StaticSubproblem = OrderSubproblem | ToteSubproblem | RobotSubproblem


@dataclass(frozen=True, slots=True)
class StageFeatures:
    """What a policy head sees of one stage."""

    stage: Stage
    #: continuous features per candidate row
    n_features: int
    #: the candidate bound k the shipped heads use (top-k after merging)
    k: int
    #: the feature columns the coupling term of the imitation loss compares (the work this
    #: stage's choice hands the next one); empty for a stage with nothing downstream to couple
    coupling: tuple[int, ...]
    #: where its imitation samples can come from, the default first: ``static``, exact
    #: solutions of the stage's static problem replayed (``olsf expert``); ``online``,
    #: C-SGH's own choices on live drafts (``olsf expert --online``; the tote head so that it
    #: sees transfers, and because online the fullest tote beats the static optimum's
    #: nearest one; the robot head because online its objective is tote moves, not the
    #: static makespan, issue 27)
    sources: tuple[ExpertSource, ...]
    #: the subproblem class built from a static stage input (``from_input``); None for a
    #: stage without a static problem (hold)
    subproblem: type[StaticSubproblem] | None = None

    @property
    def name(self) -> StageName:
        return self.stage.name

    @property
    def expert(self) -> ExpertSource:
        """The default source of its imitation samples."""
        return self.sources[0]


_ALL = (
    StageFeatures(stage("order"), order.N_FEATURES, order.K_DEFAULT, order.COUPLING, ("static",), OrderSubproblem),
    StageFeatures(stage("tote"), tote.N_FEATURES, tote.K_DEFAULT, tote.COUPLING, ("online",), ToteSubproblem),
    StageFeatures(stage("hold"), hold.N_FEATURES, hold.K_DEFAULT, hold.COUPLING, ("online",)),
    StageFeatures(
        stage("robot"), robot.N_FEATURES, robot.K_DEFAULT, robot.COUPLING, ("static", "online"), RobotSubproblem
    ),
)
#: stage name -> its features spec, in pipeline order (one per stage: tests/test_stage_spec.py)
STAGE_FEATURES: Mapping[str, StageFeatures] = MappingProxyType({s.name: s for s in _ALL})


def features_of(name: str) -> StageFeatures:
    """The features spec of the stage ``name``; ValueError naming the known stages otherwise."""
    if name not in STAGE_FEATURES:
        stage(name)  # raises, naming the stages
    return STAGE_FEATURES[name]


def subproblem_of(name: str) -> type[StaticSubproblem]:
    """The static-input subproblem class of the stage ``name`` (ValueError for the hold stage)."""
    sub = features_of(name).subproblem
    if sub is None:
        raise ValueError(f"the {name} stage has no static input (it learns from online data only)")
    return sub
