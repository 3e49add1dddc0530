"""Each stage's choosers, once, and the one ``compose`` that builds every epoch pipeline from them.

A :class:`StageParts` extends a stage's features spec (:mod:`olsf.features.spec`, itself
on :mod:`olsf.stages.spec`) with the three choosers the stage can have in the pipeline:

* ``csgh``: C-SGH's rule on its parameters (:mod:`olsf.policies.csgh`);
* ``rows``: the stepped chooser whose rows whoever drives the pipeline chooses (the RL
  env's agents, :mod:`olsf.policies.learned.rows`);
* ``head``: those rows chosen by an ONNX head (:mod:`olsf.policies.learned.head_choosers`).

:func:`compose` picks one of them per stage (or a chooser the caller brings) and builds the
:class:`~olsf.policies.pipeline.EpochPipeline`: ``csgh``, ``bq`` and its partial mixes, the
env's pipeline and the trainers' variants are all ``compose`` with other parts. It names
the part it picked for each stage (:func:`part_label`: ``csgh-rule``, ``<policy>-head``,
``<policy>-rows``, or the policy's name for a chooser the caller brings), which the
decision service reports per stage.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Generic, Literal, TypeVar, cast

from olsf.features.spec import STAGE_FEATURES, StageFeatures
from olsf.policies.csgh import RULE_LABEL, CSGHHold, CSGHOrder, CSGHRobot, CSGHTote
from olsf.policies.csgh_params import TUNED, Preset
from olsf.policies.learned.head_choosers import HeadHold, HeadOrder, HeadRobot, HeadTote
from olsf.policies.learned.rows import HoldRows, OrderRows, RobotRows, ToteRows
from olsf.policies.pipeline import (
    Chooser,
    EpochPipeline,
    HoldChooser,
    OrderChooser,
    RobotChooser,
    SteppedChooser,
    ToteChooser,
)
from olsf.stages.spec import check_subset

if TYPE_CHECKING:
    from olsf.policies.learned.bq import Heads


#: the protocol of a stage's own chooser (OrderChooser, ToteChooser, HoldChooser, RobotChooser)
C = TypeVar("C", bound=Chooser)


@dataclass(frozen=True, slots=True)
class StageParts(Generic[C]):
    """One stage's features spec and the choosers it can have in the pipeline (module docstring)."""

    features: StageFeatures
    #: C-SGH's chooser on a parameter setting
    csgh: Callable[[Preset], C]
    #: the stepped chooser: rows for an agent to choose
    rows: Callable[[], SteppedChooser]
    #: the rows chosen by the stage's head, one of the shared heads (C-SGH's rule on the
    #: parameters beside it where the head may run out of time: the order stage)
    head: Callable[[Heads, Preset], C]

    @property
    def name(self) -> str:
        return self.features.name


# (annotated, not subscripted: StageParts[X](...) sets __orig_class__ on the instance, which a
# frozen slotted dataclass refuses with a TypeError)
_ORDER: StageParts[OrderChooser] = StageParts(
    STAGE_FEATURES["order"], CSGHOrder, OrderRows, lambda heads, p: HeadOrder(heads, CSGHOrder(p))
)
_TOTE: StageParts[ToteChooser] = StageParts(
    STAGE_FEATURES["tote"], CSGHTote, ToteRows, lambda heads, _: HeadTote(heads)
)
_HOLD: StageParts[HoldChooser] = StageParts(
    STAGE_FEATURES["hold"], CSGHHold, HoldRows, lambda heads, _: HeadHold(heads)
)
_ROBOT: StageParts[RobotChooser] = StageParts(
    STAGE_FEATURES["robot"], CSGHRobot, RobotRows, lambda heads, _: HeadRobot(heads)
)
_ALL = (_ORDER, _TOTE, _HOLD, _ROBOT)
#: stage name -> its parts, in pipeline order (one per stage: tests/test_stage_spec.py)
STAGE_PARTS: Mapping[str, StageParts[Any]] = MappingProxyType({p.name: p for p in _ALL})


#: the parts compose can give a stage
PartKind = Literal["given", "rows", "head", "csgh"]


def part_label(name: str, kind: PartKind) -> str:
    """What decides a stage of the pipeline ``name`` given the part ``kind``."""
    return {"given": name, "rows": f"{name}-rows", "head": f"{name}-head", "csgh": RULE_LABEL}[kind]


def compose(
    name: str,
    *,
    params: Preset | None = None,
    heads: Heads | None = None,
    rows: Collection[str] = (),
    choosers: Mapping[str, Chooser] | None = None,
    tote_stations: int | None = None,
) -> EpochPipeline:
    """The epoch pipeline ``name``, each stage's chooser the first that applies of: the one
    ``choosers`` gives it, its stepped rows (a stage in ``rows``), its head (a stage of
    ``heads.stages``), C-SGH's on ``params``. The pool and task values are on ``params``
    too (default: C-SGH's tuned setting of the instance's system)."""
    params = params or TUNED
    given = dict(choosers or {})
    head_stages = heads.stages if heads is not None else ()
    for what, stages in (("choosers", tuple(given)), ("rows", tuple(rows)), ("heads", tuple(head_stages))):
        if stages:
            check_subset(stages, what)
    setting: Preset = params  # as narrowed here, for part()
    kinds: dict[str, PartKind] = {}

    def part(spec: StageParts[C]) -> C | SteppedChooser:
        stage = spec.name
        if stage in given:  # the caller's chooser, given by stage name: the stage's kind (or stepped rows)
            kinds[stage] = "given"
            return cast("C | SteppedChooser", given[stage])
        if stage in rows:
            kinds[stage] = "rows"
            return spec.rows()
        if stage in head_stages:
            assert heads is not None
            kinds[stage] = "head"
            return spec.head(heads, setting)
        kinds[stage] = "csgh"
        return spec.csgh(setting)

    # in pipeline order (STAGE_PARTS)
    order, tote, hold, robot = part(_ORDER), part(_TOTE), part(_HOLD), part(_ROBOT)
    return EpochPipeline(
        name,
        order=order,
        tote=tote,
        hold=hold,
        robot=robot,
        params=params,
        tote_stations=tote_stations,
        parts={stage: part_label(name, kind) for stage, kind in kinds.items()},
    )


def csgh(params: Preset | None = None, *, name: str = "csgh") -> EpochPipeline:
    """C-SGH: the pipeline with its four choosers, all on ``params`` (default: the tuned
    setting of the instance's system; ``V1`` for the first one)."""
    return compose(name, params=params)
