"""What a policy head sees of a stage state: candidate rows, their features and a mask.

Row 0 is always the stage's "no action" (close the bin, end the route, skip): it is in
every observation, so no row set is empty, and it is valid wherever doing nothing is legal
(and always when nothing else is). Behaviourally equal entities are merged into one
candidate with a count (bisimulation quotienting), and at most ``k`` candidates survive
a cheap ranking score, so the action space stays flat as warehouses grow.

Continuous features are raw numbers; the exported model standardises them with the
training set's mean and deviation. ``kind`` is the one categorical feature, embedded in
the model: 0 no action, then a stage's candidate types (see each stage's ``KINDS``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

#: Bumped whenever a feature's meaning, order or count changes; a stored model carries the
#: version it was trained on and will not load against another.
SCHEMA_VERSION = "olsf-features/3"
NO_ACTION = "NO_ACTION"
N_KINDS = 3  # no action + up to two candidate kinds per stage


@dataclass(frozen=True, slots=True)
class Observation:
    cont: np.ndarray  # float32 [n, n_features(stage)]
    kind: np.ndarray  # int64 [n]
    mask: np.ndarray  # bool [n]: True = a valid action
    keys: tuple  # n action keys, keys[0] == NO_ACTION
    cut: int = 0  # candidates dropped by the top-k bound

    def __len__(self) -> int:
        return len(self.keys)

    def index(self, key) -> int:
        return self.keys.index(key)


class Observable(Protocol):
    """A stage subproblem as a head or an agent sees it: its observation for ``k`` candidates."""

    def observe(self, k: int) -> Observation: ...


def build(
    rows: list[tuple[int, list[float]]],
    keys: list,
    valid: list[bool],
    no_action_row: list[float],
    no_action_valid: bool,
    cut: int = 0,
) -> Observation:
    """Row 0 = no action, then ``rows`` as (kind, features) with their keys and validity."""
    no_action_valid = no_action_valid or not any(valid)  # never a fully masked row set
    cont = np.array([no_action_row] + [f for _, f in rows], dtype=np.float32)
    kind = np.array([0] + [k for k, _ in rows], dtype=np.int64)
    mask = np.array([no_action_valid] + list(valid), dtype=bool)
    return Observation(cont, kind, mask, (NO_ACTION, *keys), cut)


def pad_rows(conts: list[np.ndarray], kinds: list[np.ndarray], *flags: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """Row sets of different lengths as one batch: ``(cont, kind, *flags)`` arrays, padding
    rows zero and their flags (the mask, a training target) False."""
    n = max(len(k) for k in kinds)
    cont = np.zeros((len(kinds), n, conts[0].shape[1]), np.float32)
    kind = np.zeros((len(kinds), n), np.int64)
    padded = [np.zeros((len(kinds), n), bool) for _ in flags]
    for r, (c, k) in enumerate(zip(conts, kinds)):
        cont[r, : len(k)], kind[r, : len(k)] = c, k
        for out, rows in zip(padded, flags):
            out[r, : len(k)] = rows[r]
    return (cont, kind, *padded)


Score = TypeVar("Score", bound=tuple[Any, ...])
Item = TypeVar("Item")


def top_k(scored: list[tuple[Score, Item]], k: int) -> tuple[list[Item], int]:
    """The ``k`` items of lowest score (ties by the rest of the score tuple), and how many were cut."""
    scored.sort(key=lambda s: s[0])
    return [item for _, item in scored[:k]], max(0, len(scored) - k)
