"""The one feature-and-mask module: remaining stage subproblems, their candidates and masks.

Every caller (the simulator env, the imitation trainer, the ``bq`` policy behind the
service) turns a stage state into an :class:`Observation` here and nowhere else:

* :mod:`olsf.features.order`: fill the current bin (a station's free slots) with orders;
* :mod:`olsf.features.tote`: choose the totes that cover the current (station, SKU) demand;
* :mod:`olsf.features.hold`: keep a leaving tote at its station or send it home (online only);
* :mod:`olsf.features.robot`: build the current robot's route stop by stop.

Each module holds a small mutable *subproblem* (the remaining problem after the actions
so far: BQ-NCO's tail recursion), built either from a static stage input (training,
``olsf solve --method bq``) or from a live :class:`~olsf.simulator.draft.DecisionDraft`
(the online policy), an ``observe`` that lists candidates and features, and an ``apply``.
"""

from olsf.features import hold, order, robot, tote
from olsf.features.hold import HoldSubproblem
from olsf.features.observation import NO_ACTION, SCHEMA_VERSION, STAGES, Observation
from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem

#: stage -> its subproblem class (each has ``from_input(static stage input)``); the hold
#: stage has no static input (its heads learn from online data only)
SUBPROBLEMS: dict[str, type[OrderSubproblem | ToteSubproblem | RobotSubproblem]] = {
    "order": OrderSubproblem,
    "tote": ToteSubproblem,
    "robot": RobotSubproblem,
}
#: stage -> continuous features per row, the candidate bound k the shipped heads use, and
#: the feature columns the coupling term of the imitation loss compares
N_FEATURES = {"order": order.N_FEATURES, "tote": tote.N_FEATURES, "hold": hold.N_FEATURES, "robot": robot.N_FEATURES}
K_DEFAULTS = {"order": order.K_DEFAULT, "tote": tote.K_DEFAULT, "hold": hold.K_DEFAULT, "robot": robot.K_DEFAULT}
COUPLING = {"order": order.COUPLING, "tote": tote.COUPLING, "hold": hold.COUPLING, "robot": robot.COUPLING}
#: feature schema a head was trained on -> stage -> how many of today's columns it reads:
#: each schema's rows are a prefix of the next one's (olsf-features/3 added the order
#: stage's scale-free and profile columns), so a head of an older schema is still served
READ_WIDTH = {SCHEMA_VERSION: N_FEATURES, "olsf-features/2": {**N_FEATURES, "order": order.V2_FEATURES}}

__all__ = [
    "COUPLING",
    "K_DEFAULTS",
    "NO_ACTION",
    "N_FEATURES",
    "READ_WIDTH",
    "SCHEMA_VERSION",
    "STAGES",
    "SUBPROBLEMS",
    "HoldSubproblem",
    "Observation",
]
