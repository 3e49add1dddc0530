"""The decision stages, once: their names in pipeline order and, for those that have one, the static problem's solvers.

Every layer that needs the stages reads them here or from the spec one layer up that
extends this one (:mod:`olsf.features.spec`: a stage's subproblem, features and bound;
:mod:`olsf.policies.compose`: its choosers), so a new stage is one entry per layer it
touches and nothing else lists the stages.

A stage with a static problem (``olsf solve``, the expert trajectories) has its solvers
in ``<stage>_stage.py``, reached through :mod:`olsf.stages.solve` (they need OR-Tools,
which this module does not: the service reads the stages without the ``solve`` extra).
The hold stage is online only: it decides on live state, with no static problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

StageName = Literal["order", "tote", "hold", "robot"]


@dataclass(frozen=True, slots=True)
class Stage:
    """One decision stage."""

    #: the stage's name, as the pipeline, the model store and the CLI spell it
    name: StageName
    #: what the stage decides
    decides: str
    #: whether the stage has a static problem (module docstring); False: online only
    static: bool = True


#: every stage, in the order the epoch pipeline runs them
STAGES: tuple[Stage, ...] = (
    Stage("order", "which pending orders open at which stations"),
    Stage("tote", "which totes serve the stations' uncovered SKU demand"),
    Stage("hold", "whether a tote no open order needs stays at its station or goes home", static=False),
    Stage("robot", "the idle robots' routes over the tote moves"),
)
#: the stages' names, in pipeline order
STAGE_NAMES: tuple[StageName, ...] = tuple(s.name for s in STAGES)
#: the stages with a static problem (``olsf solve``, expert trajectories), in pipeline order
STATIC_STAGE_NAMES: tuple[StageName, ...] = tuple(s.name for s in STAGES if s.static)


#: how ``olsf solve`` solves a static stage: ``exact`` (CP-SAT), or a static stage rule, the
#: stage's part of the online policy of the same base name run once on the static input
#: (``--method r3-rule`` on the order stage is R³'s order rule alone; ``--policy r3`` is R³
#: online, every stage)
SOLVE_METHODS = ("exact", "r3-rule", "g3-rule", "csgh-rule")
#: the rules' spellings before they were named apart from the online policies: deprecated
#: aliases, still accepted (with a warning by the CLI)
RENAMED_METHODS = {"r3": "r3-rule", "g3": "g3-rule", "csgh": "csgh-rule"}


def stage(name: str) -> Stage:
    """The stage called ``name``; ValueError naming the known ones otherwise."""
    for s in STAGES:
        if s.name == name:
            return s
    raise ValueError(f"unknown stage {name!r}; known: {', '.join(STAGE_NAMES)}")


def static_stage(name: str) -> Stage:
    """The stage ``name`` if it has a static problem; ValueError naming those that do otherwise."""
    found = next((s for s in STAGES if s.name == name and s.static), None)
    if found is None:
        raise ValueError(f"unknown stage {name!r}; known: {', '.join(STATIC_STAGE_NAMES)}")
    return found


def check_subset(stages: tuple[str, ...] | list[str], what: str = "stages") -> tuple[StageName, ...]:
    """``stages`` in pipeline order; ValueError unless they are a non-empty subset of the stages."""
    unknown = set(stages) - set(STAGE_NAMES)
    if unknown or not stages:
        raise ValueError(f"{what} must be a non-empty subset of {', '.join(STAGE_NAMES)}; got {', '.join(stages)}")
    return tuple(s for s in STAGE_NAMES if s in stages)
