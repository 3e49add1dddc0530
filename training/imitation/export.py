"""ONNX export of a policy head, with a dynamic batch and candidate axis, and its inverse."""

from __future__ import annotations

import io
import warnings

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from olsf.training.imitation.network import PolicyHead

INPUTS = ("cont", "kind", "mask")
OUTPUT = "log_probs"
OPSET = 18


def onnx_bytes(model: PolicyHead) -> bytes:
    model = model.eval()
    n = model.config["n_features"]
    example = (torch.zeros(1, 5, n), torch.zeros(1, 5, dtype=torch.long), torch.ones(1, 5, dtype=torch.bool))
    buffer = io.BytesIO()
    axes = {name: {0: "batch", 1: "candidates"} for name in (*INPUTS, OUTPUT)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on the legacy path are not ours to act on
        torch.onnx.export(
            model,
            example,
            buffer,  # type: ignore[arg-type]  # dynamo=False (TorchScript) writes to a file object; torch hints paths only
            input_names=list(INPUTS),
            output_names=[OUTPUT],
            dynamic_axes=axes,
            opset_version=OPSET,
            dynamo=False,
        )
    return buffer.getvalue()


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
