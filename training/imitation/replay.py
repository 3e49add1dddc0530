"""Expert records replayed through the feature module into training samples.

A record holds a stage input and the expert's action sequence; replaying it step by step
gives the remaining subproblem before every action, which is exactly BQ-NCO's suffix
augmentation: every suffix of every expert trajectory is a training instance of its own.
Steps with a single valid action teach nothing and are applied without a sample; steps
whose expert action was cut by the top-k bound are counted (the cost of the bound) and
applied too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from olsf.features import order, robot
from olsf.features.spec import features_of, subproblem_of
from olsf.features.tote import ToteSubproblem
from olsf.training.expert import read_records, record_input


@dataclass
class Samples:
    cont: list[np.ndarray] = field(default_factory=list)
    kind: list[np.ndarray] = field(default_factory=list)
    mask: list[np.ndarray] = field(default_factory=list)
    target: list[np.ndarray] = field(default_factory=list)  # bool [n]: the equally good expert actions
    steps: int = 0
    forced: int = 0  # steps with one valid action
    repeated: int = 0  # online: a sample seen before in the same episode, not kept again
    cut: int = 0  # steps whose expert action the top-k bound removed

    def __len__(self) -> int:
        return len(self.cont)


def _expert_action(stage: str, step):
    action, best = step
    if stage == "tote":
        return (action[0], action[1]), [t for t, _ in best]
    if stage == "robot":
        return (action if action == "END" else (action[0], action[1])), [a if a == "END" else tuple(a) for a in best]
    return action, best


def replay_record(stage: str, record: dict, k: int, out: Samples) -> None:
    sub = subproblem_of(stage).from_input(record_input(stage, record))
    steps = record["steps"]
    # (the subproblem's class is the stage's: the checks below are the stage's name)
    if isinstance(sub, robot.RobotSubproblem):  # per-robot routes, rebuilt in the construction's time order
        steps = [[key, [key]] for key in robot.expert_in_time_order(sub, steps)]
    elif isinstance(sub, order.OrderSubproblem):  # the expert's bins, mapped onto stations as the replay goes
        steps = order.expert_in_pairs(sub, steps)
    for step in steps:
        action, best = _expert_action(stage, step)
        obs = sub.observe(k)
        out.steps += 1
        rows = sub.targets(obs, best)
        if obs.mask.sum() <= 1:
            out.forced += 1
        elif not rows:
            out.cut += 1
        else:
            target = np.zeros(len(obs), dtype=bool)
            target[rows] = True
            out.cont.append(obs.cont)
            out.kind.append(obs.kind)
            out.mask.append(obs.mask)
            out.target.append(target)
        if isinstance(sub, ToteSubproblem):
            sub.apply(action[0], action[1])
        else:
            sub.apply(action)


def load_samples(
    path, stage: str, k: int | None = None, limit: int | None = None, *, proven_only: bool = False
) -> Samples:
    """The samples of the first ``limit`` records (of those CP-SAT proved optimal, with ``proven_only``)."""
    out = Samples()
    records = (r for r in read_records(path) if not proven_only or r["status"] == "OPTIMAL")
    for i, record in enumerate(records):
        if limit is not None and i >= limit:
            break
        replay_record(stage, record, k or features_of(stage).k, out)
    return out
