"""The actors: one policy head per stage, warm-started from the imitation-learned models.

The shipped heads are ONNX files (``model_store/``); their weights map back onto the torch
:class:`~olsf.training.imitation.network.PolicyHead` that exported them, so a fresh clone
can warm-start without the training checkpoints. The exporter keeps the names of biases,
buffers and the embedding, and stores each linear layer's weight transposed under a
generated name, in module order; ``olsf.training.imitation.export.head_from_onnx`` checks
every shape on the way, and ``tests/test_mappo.py`` that the logits match onnxruntime's.
"""

from __future__ import annotations

from pathlib import Path

from olsf.policies.learned import model_store
from olsf.stages.spec import STAGE_NAMES
from olsf.training.imitation.export import head_from_onnx
from olsf.training.imitation.network import PolicyHead


def load_actors(
    store: str | Path, system: str, stages: tuple[str, ...] = STAGE_NAMES, version: str | None = None
) -> dict[str, PolicyHead]:
    """stage -> its head, from the store's current (or ``version``) model."""
    actors = {}
    for stage in stages:
        data, manifest = model_store.load(store, system, stage, version)
        actors[stage] = head_from_onnx(data, manifest["model"])
    return actors
