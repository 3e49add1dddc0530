"""ONNX export of a policy head, with a dynamic batch and candidate axis."""

from __future__ import annotations

import io
import warnings

import torch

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
            buffer,
            input_names=list(INPUTS),
            output_names=[OUTPUT],
            dynamic_axes=axes,
            opset_version=OPSET,
            dynamo=False,
        )
    return buffer.getvalue()
