"""C-SGH's robot chooser: with one idle robot it takes the task the matching would give it."""

import numpy as np
from scipy.optimize import linear_sum_assignment

from olsf.policies.csgh import first_best
from olsf.policies.pipeline import ScoredMove
from olsf.simulator.state import ToteState


def test_one_robot_gets_the_task_the_matching_gives_it_ties_included():
    """``first_best`` stands in for ``linear_sum_assignment`` on one row: the same task on
    weights built as the matching builds them, also where several tasks tie (small integer
    coordinates and values make ties common; a last-maximum rule would fail here)."""
    rng = np.random.default_rng(0)
    alpha, beta, v = 1.0, 16.0, 1.5
    tote = ToteState("T0", "A", 1, (0, 0, 0))
    ties = 0
    for _ in range(400):
        n = int(rng.integers(1, 12))
        tasks = [
            ScoredMove(
                tote,
                "W0",
                float(rng.integers(0, 2)),
                (1.2 * int(rng.integers(0, 2)), 1.2 * int(rng.integers(0, 2))),
                (0.0, -3.0),
                30.0,
            )
            for _ in range(n)
        ]
        pos = (1.2 * int(rng.integers(0, 3)), 0.0)
        to_origin_s = (
            np.abs(np.array([pos])[:, None, :] - np.array([t.origin for t in tasks])[None, :, :]).sum(axis=2) / v
        )
        weights = (
            alpha * np.array([t.value for t in tasks])[None, :]
            - beta * (to_origin_s + np.array([t.work_s for t in tasks])[None, :]) / 60.0
        )
        _, cols = linear_sum_assignment(weights, maximize=True)
        assert first_best(pos, tasks, alpha, beta, v) == int(cols[0])
        best = np.flatnonzero(weights[0] == weights[0].max())
        ties += len(best) > 1
    assert ties > 150, ties
