"""The seed ranges (simulator/seeds.py): disjoint, and the numbers the committed results were made with."""

from __future__ import annotations

import itertools

import pytest

from olsf.simulator import seeds


def test_the_ranges_are_pairwise_disjoint():
    for a, b in itertools.combinations(seeds.DISJOINT, 2):
        assert a.stop <= b.start or b.stop <= a.start, (a, b)


def test_the_numbers_are_those_the_committed_results_were_made_with():
    assert (seeds.EVALUATION.start, seeds.TRAINING.start) == (0, 10_000)
    assert (seeds.VALIDATION.start, seeds.COORDINATION.start) == (20_000, 30_000)
    assert seeds.TUNING is seeds.TRAINING  # C-SGH's tuning is its training: never an evaluation seed


def test_take_stays_inside_its_range():
    assert seeds.VALIDATION.take(2) == range(20_000, 20_002)
    assert seeds.TUNING.take(3, offset=2) == range(10_002, 10_005)
    assert 4 in seeds.EVALUATION and 10_000 not in seeds.EVALUATION
    with pytest.raises(ValueError, match="leave the range 0-9999"):
        seeds.EVALUATION.take(2, offset=9_999)
