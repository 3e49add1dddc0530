"""The one feature-and-mask module: remaining stage subproblems, their candidates and masks.

Every caller (the simulator env, the imitation trainer, the ``bq`` policy behind the
service) turns a stage state into an :class:`Observation` here and nowhere else:

* :mod:`olsf.features.order`: fill the current bin (a station's free slots) with orders;
* :mod:`olsf.features.tote`: choose the totes that cover the current (station, SKU) demand;
* :mod:`olsf.features.hold`: keep a leaving tote at its station or send it home (online only);
* :mod:`olsf.features.robot`: build the current robot's route stop by stop.

Each module holds a small mutable *subproblem* (the remaining problem after the actions
so far: BQ-NCO's tail recursion), built either from a static stage input (training,
``olsf solve --method bq-head``) or from a live :class:`~olsf.simulator.draft.DecisionDraft`
(the online policy), an ``observe`` that lists candidates and features, and an ``apply``.
"""

from olsf.features import hold, order, robot, tote
from olsf.features.hold import HoldSubproblem
from olsf.features.observation import NO_ACTION, SCHEMA_VERSION, Observation
from olsf.features.spec import STAGE_FEATURES

#: feature schema a head was trained on -> stage -> how many of today's columns it reads:
#: each schema's rows are a prefix of the next one's (olsf-features/3 added the order
#: stage's scale-free and profile columns), so a head of an older schema is still served
_WIDTH = {name: spec.n_features for name, spec in STAGE_FEATURES.items()}
READ_WIDTH = {SCHEMA_VERSION: _WIDTH, "olsf-features/2": {**_WIDTH, "order": order.V2_FEATURES}}

__all__ = [
    "NO_ACTION",
    "READ_WIDTH",
    "SCHEMA_VERSION",
    "STAGE_FEATURES",
    "HoldSubproblem",
    "Observation",
    "hold",
    "order",
    "robot",
    "tote",
]
