"""The actors: one policy head per stage, warm-started from the imitation-learned models.

The shipped heads are ONNX files (``model_store/``); their weights map back onto the torch
:class:`~olsf.training.imitation.network.PolicyHead` that exported them, so a fresh clone
can warm-start without the training checkpoints. The exporter keeps the names of biases,
buffers and the embedding, and stores each linear layer's weight transposed under a
generated name, in module order; :func:`head_from_onnx` checks every shape on the way, and
``tests/test_mappo.py`` that the logits match onnxruntime's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from olsf.features import STAGES
from olsf.policies.learned import model_store
from olsf.training.imitation.network import PolicyHead


def head_from_onnx(data: bytes, config: dict) -> PolicyHead:
    """The torch head whose export is ``data`` (``config``: the manifest's ``model``)."""
    head = PolicyHead(**config)
    graph = onnx.load_from_string(data).graph
    named = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    state = head.state_dict()
    linear = [k for k in state if k.endswith(".weight") and k != "kind.weight"]  # module order
    unnamed = [named[i.name] for i in graph.initializer if i.name not in state]
    if len(unnamed) != len(linear):
        raise ValueError(f"expected {len(linear)} unnamed weight matrices in the ONNX graph, found {len(unnamed)}")
    loaded = {}
    for key, value in state.items():
        if key in named:
            array = named[key]
        else:
            array = unnamed[linear.index(key)].T
        if tuple(array.shape) != tuple(value.shape):
            raise ValueError(f"{key}: ONNX shape {array.shape} != torch shape {tuple(value.shape)}")
        loaded[key] = torch.from_numpy(np.array(array, copy=True))
    head.load_state_dict(loaded)
    return head.eval()


def load_actors(store: str | Path, system: str, stages=STAGES, version: str | None = None) -> dict[str, PolicyHead]:
    """stage -> its head, from the store's current (or ``version``) model."""
    actors = {}
    for stage in stages:
        data, manifest = model_store.load(store, system, stage, version)
        actors[stage] = head_from_onnx(data, manifest["model"])
    return actors
