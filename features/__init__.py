"""The one feature-and-mask module: remaining stage subproblems, their candidates and masks.

Every caller (the simulator env, the imitation trainer, the ``bq`` policy behind the
service) turns a stage state into an :class:`Observation` here and nowhere else:

* :mod:`olsf.features.order`: fill the current bin (a station's free slots) with orders;
* :mod:`olsf.features.tote`: choose the totes that cover the current (station, SKU) demand;
* :mod:`olsf.features.robot`: build the current robot's route stop by stop.

Each module holds a small mutable *subproblem* (the remaining problem after the actions
so far: BQ-NCO's tail recursion), built either from a static stage input (training,
``olsf solve --method bq``) or from a live :class:`~olsf.simulator.draft.DecisionDraft`
(the online policy), an ``observe`` that lists candidates and features, and an ``apply``.
"""

from olsf.features import order, robot, tote
from olsf.features.observation import NO_ACTION, SCHEMA_VERSION, STAGES, Observation
from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem

#: stage -> its subproblem class (each has ``from_input(static stage input)``)
SUBPROBLEMS = {"order": OrderSubproblem, "tote": ToteSubproblem, "robot": RobotSubproblem}
#: stage -> continuous features per row, and the candidate bound k the shipped heads use
N_FEATURES = {"order": order.N_FEATURES, "tote": tote.N_FEATURES, "robot": robot.N_FEATURES}
K_DEFAULTS = {"order": order.K_DEFAULT, "tote": tote.K_DEFAULT, "robot": robot.K_DEFAULT}

__all__ = ["K_DEFAULTS", "NO_ACTION", "N_FEATURES", "SCHEMA_VERSION", "STAGES", "SUBPROBLEMS", "Observation"]
